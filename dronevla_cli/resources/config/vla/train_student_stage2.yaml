# The student's second stage (issue 22): one more epoch over the same frames from the first stage's
# float32 best, at half its learning rate. After the first epoch the student was 0.16 points below its
# teacher at P(close) 0.5 on held-out seeds 1 and 2 but 0.43 below at the threshold its validation split
# calibrated (0.785: its probabilities near the zone's far face were not yet sharp enough for the
# early-Close bound); this stage sharpens them. The shipped student (weights/tinyvla-student.safetensors).
# dronevla vla train --data data/grasp_1920 --data data/grasp_edge --out runs/student --config config/vla/train_student.yaml
# dronevla vla train --data data/grasp_1920 --data data/grasp_edge --out runs/student2 --config config/vla/train_student_stage2.yaml
seed: 0                # the same validation episodes as the first stage: held out from both
epochs: 1
batch_size: 32
lr: 0.0001
weight_decay: 0.05
warmup_frac: 0.03
val_fraction: 0.1
threads: 2
log_every: 50
precision: fp32
aux_margin_weight: 0.25
aux_identity_weight: 0.25
prompt_swap: 0.5
init: runs/student/best.safetensors   # the first stage's float32 best
teacher: shipped
distill_weight: 0.0
freeze_text: true
model:
  patch_stem: conv
  input_pool: 2
