# TinyVLA training, second stage: two more epochs from the first stage's checkpoint, a fresh cosine
# from a lower peak; then config/vla/train_stage3.yaml (which lists the whole chain):
# dronevla vla train --data data/grasp --out runs/stage1
# dronevla vla train --data data/grasp --out runs/stage2 --config config/vla/train_stage2.yaml
seed: 0               # the same validation episodes as stage 1
epochs: 2
batch_size: 16
lr: 0.0001
weight_decay: 0.05
warmup_frac: 0.02
val_fraction: 0.1
threads: 2
log_every: 50
init: runs/stage1/best.safetensors
model:
  patch_stem: conv
