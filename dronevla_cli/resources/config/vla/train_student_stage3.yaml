# The student's third stage (issue 22): one more epoch from the second stage's float32 best, now also
# distilled: half the loss is the KL divergence to the teacher's {Open, Close} probabilities at
# temperature 2 (distill.py; the teacher's vision latents computed once, on OpenVINO). After two
# label-only stages the student matched its teacher at P(close) 0.5 on held-out seeds 1 and 2, but its
# validation split calibrated a threshold of 0.785 (the teacher's: 0.465): near the zone's far face its
# probabilities were less sure than the teacher's, so the early-Close bound pushed the threshold up.
# dronevla vla train --data data/grasp_1920 --data data/grasp_edge --out runs/student3 --config config/vla/train_student_stage3.yaml
seed: 0                # the same validation episodes as stages 1 and 2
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
init: runs/student2/best.safetensors   # the second stage's float32 best
teacher: shipped
distill_weight: 0.5
distill_temperature: 2.0
freeze_text: true
model:
  patch_stem: conv
  input_pool: 2
