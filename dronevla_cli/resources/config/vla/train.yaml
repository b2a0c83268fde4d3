# TinyVLA training, first stage of five (the shipped checkpoint is stage 5's; the whole chain, with
# the seeds and counts of its header: `dronevla vla reproduce --workdir rebuild --dry-run`).
# dronevla vla dataset --episodes 640 --seed 0 --out data/grasp
# dronevla vla train --data data/grasp --out runs/stage1 --config config/vla/train.yaml
seed: 0
epochs: 2
batch_size: 16
lr: 0.0002
weight_decay: 0.05
warmup_frac: 0.05
val_fraction: 0.1      # episodes held back for validation (by episode, never by frame)
threads: 2             # torch CPU threads
log_every: 50
model:                 # TinyVLAConfig overrides; the rest are the paper's sizes
  patch_stem: conv     # 16 x 16 patches through a convolutional stem: converges in far fewer steps
