# TinyVLA training, third stage: four epochs from stage 2's checkpoint on a dataset three times larger
# (1920 episodes), with the training probes (dronevla_cli/vla/probes.py) and bf16 autocast. Stages 1 to 3:
# dronevla vla dataset --episodes 640 --seed 0 --out data/grasp
# dronevla vla train --data data/grasp --out runs/stage1
# dronevla vla train --data data/grasp --out runs/stage2 --config config/vla/train_stage2.yaml
# dronevla vla dataset --episodes 1920 --seed 0 --out data/grasp_1920
# dronevla vla train --data data/grasp_1920 --out runs/tinyvla --config config/vla/train_stage3.yaml
seed: 0
epochs: 4
batch_size: 32
lr: 0.0002
weight_decay: 0.05
warmup_frac: 0.03
val_fraction: 0.1
threads: 2
log_every: 50
precision: bf16          # CPU autocast: about 1.4x faster here (AMX); weights stay float32
aux_margin_weight: 0.25    # probes regressing the capture-zone margin (training only)
aux_identity_weight: 0.25  # probes naming the object prompted and the object approached
init: runs/stage2/best.safetensors
model:
  patch_stem: conv
