# Issue 23, a step toward unseen objects (not shipped; the shipped checkpoint is unchanged): the shipped
# checkpoint's image encoder and head, a fresh MiniLM text pathway (vla/text_minilm.py), fine-tuned on
# scenes whose objects are drawn at random (vla/random_objects.py) and a quarter of lab scenes.
#   dronevla vla dataset --episodes 640 --seed 11 --random-objects 0.75 --out data/random11
#   dronevla vla train --data data/random11 --config config/vla/train_unseen_minilm.yaml --out runs/minilm
#   dronevla vla eval --data data/unseen40 --checkpoint runs/minilm/tinyvla.safetensors --json
# Sized for one shared core of the 2-core AMD EPYC (no AMX: float32): about 3.5 s a step of 32 (480 steps: about 28 min).
seed: 0
epochs: 2
batch_size: 32
lr: 0.0002
weight_decay: 0.05
warmup_frac: 0.05
val_fraction: 0.1
threads: 1
log_every: 10
max_steps: 480
precision: fp32
aux_margin_weight: 0.25
aux_identity_weight: 0.25
prompt_swap: 0.3
init: shipped
model:
  patch_stem: conv
  text_encoder: minilm
