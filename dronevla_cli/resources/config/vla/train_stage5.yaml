# TinyVLA training, fifth stage. Stage 4 still missed about one Close in eight 1-2 cm inside the zone
# and closed on a few frames whose prompt names another object. So: add rendered frames drawn around
# the zone's far face, where the label flips (--edge-share), and train each Close frame of the
# approached object a second time under another object's name, labelled Open (prompt_swap): the same
# image, so only the name tells them apart. One epoch from stage 4 (stage 4's chain: train_stage4.yaml).
# dronevla vla dataset --episodes 1280 --seed 3 --edge-share 0.5 --out data/grasp_edge
# dronevla vla train --data data/grasp_1920 --data data/flight --data data/grasp_edge --out runs/stage5 --config config/vla/train_stage5.yaml
# This is the shipped checkpoint (dronevla_cli/vla/weights/tinyvla.safetensors). Dataset seeds 1, 2 and 6
# are earlier held-out sets (stages 4 and 5 were chosen watching 1 and 2); the frozen test split is
# dataset seeds 5000-5099 and missions 5000-5999 (vla/splits.py). All 13 steps: `dronevla vla reproduce`.
seed: 0
epochs: 1
batch_size: 32
lr: 0.0001
weight_decay: 0.05
warmup_frac: 0.03
val_fraction: 0.1
threads: 2
log_every: 50
precision: bf16
aux_margin_weight: 0.25
aux_identity_weight: 0.25
prompt_swap: 0.5
init: runs/stage4/best.safetensors   # stage 4's float32 best
model:
  patch_stem: conv
