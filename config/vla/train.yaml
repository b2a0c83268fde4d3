# TinyVLA training: the run that produced the shipped checkpoint (dronevla_cli/vla/weights/).
# dronevla vla train --data data/grasp --out runs/tinyvla --config config/vla/train.yaml
seed: 0
epochs: 3
batch_size: 32
lr: 0.0005
weight_decay: 0.05
warmup_frac: 0.05
val_fraction: 0.1      # episodes held back for validation (by episode, never by frame)
threads: 2             # torch CPU threads
model: {}              # TinyVLAConfig overrides; empty: the paper's sizes
