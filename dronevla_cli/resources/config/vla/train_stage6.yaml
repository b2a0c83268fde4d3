# TinyVLA training, sixth stage: a CANDIDATE, NOT SHIPPED (the shipped checkpoint is stage 5's,
# train_stage5.yaml). On the frozen test split (band kept) stage 5 answers Open until about 1 cm inside
# the zone: every training set had left the frames 0-1 cm inside out (--boundary-band 0.01). So: new
# rendered episodes with the band kept (--boundary-band 0), half of their frames at the zone's far face
# and more near misses (--kinds), mixed with 480 episodes of stage 1-3's seed 0 re-rendered with the
# band kept. One epoch from stage 5's shipped fp16 checkpoint (1,328 s, bf16, one thread).
# dronevla vla dataset --episodes 1280 --seed 8 --boundary-band 0 --edge-share 0.5 --kinds approach=0.5,offset=0.25,other=0.15,occluded=0.1 --out data/grasp_band
# dronevla vla dataset --episodes 480 --seed 0 --boundary-band 0 --out data/grasp_480_band
# dronevla vla train --data data/grasp_band --data data/grasp_480_band --out runs/stage6 --config config/vla/train_stage6.yaml
# Chosen on dataset seed 7 (`--episodes 160 --seed 7 --boundary-band 0`, never trained on): 96.25%
# (86.52% within 2 cm) against stage 5's 95.74% (84.43%). Frozen split, measured once: 96.89% (88.02%
# within 2 cm) against stage 5's 96.19% (85.15%). Not shipped: on the old held-out seed 2 set
# (`--episodes 320 --seed 2`) it is 98.61% against stage 5's 98.91%, 0.3 points down, more than the
# 0.2 that issue 23 allows (README, "Tried and not shipped").
seed: 0
epochs: 1
batch_size: 32
lr: 0.0001
weight_decay: 0.05
warmup_frac: 0.03
val_fraction: 0.1
threads: 1   # the 2 cores were shared: 2 threads on about one core stalled each other
log_every: 10
precision: bf16
aux_margin_weight: 0.25
aux_identity_weight: 0.25
prompt_swap: 0.5
init: runs/stage5/tinyvla.safetensors   # stage 5's shipped fp16 checkpoint
model:
  patch_stem: conv
