# The distilled student (vla/distill.py; issue 22): TinyVLA's sizes over a 112 x 112 view of the same
# 224 x 224 input (model.input_pool 2: 49 patches instead of 196), started from the shipped checkpoint
# (positions resized), its text encoder kept, trained on the labels (with the teacher's probes and prompt
# swaps of stage 5) for one epoch. distill_weight 0: matching the teacher's softened answers as well
# (distill.py, tested) costs a teacher forward a frame, which on these 2 cores doubled the run; the
# student learns from the labels as its teacher did, and `teacher` records whom it stands in for.
# dronevla vla train --data data/grasp_1920 --data data/grasp_edge --out runs/student --config config/vla/train_student.yaml
seed: 0
epochs: 1
batch_size: 32
lr: 0.0002
weight_decay: 0.05
warmup_frac: 0.03
val_fraction: 0.1
threads: 2
log_every: 50
precision: fp32
aux_margin_weight: 0.25
aux_identity_weight: 0.25
prompt_swap: 0.5
init: shipped       # the package's checkpoint: the teacher it stands in for
teacher: shipped
distill_weight: 0.0
distill_temperature: 2.0
freeze_text: true
model:
  patch_stem: conv
  input_pool: 2
