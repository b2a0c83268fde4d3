# TinyVLA training, fourth stage: a DAgger round. Rendered approaches teleport a level gripper; in
# flight the drone creeps in pitched and moving, and the stage-3 model said Close a few mm early
# there. So: fly simulated missions, label every frame the grasp policy decided on by the sim's
# truth, and fine-tune on those and the rendered frames together (stage 3's chain: train_stage3.yaml).
# dronevla eval --trials 124 --seed 300 --policy geometric --workers 2 --keep-logs logs/flights
# dronevla vla dataset --from-logs logs/flights --out data/flight
# dronevla vla train --data data/grasp_1920 --data data/flight --out runs/stage4 --config config/vla/train_stage4.yaml
# (124 flights, missions 300-423: the checkpoint's header lists them; mission evaluations use 0-199 and
# the frozen test missions 5000-5999, vla/splits.py)
seed: 0
epochs: 2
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
init: runs/tinyvla/best.safetensors   # stage 3's float32 best
model:
  patch_stem: conv
