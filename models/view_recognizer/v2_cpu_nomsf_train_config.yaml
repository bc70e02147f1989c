model:
  arch: small
  input: 75
  msf: false
  width: 16
  grid: 4
epochs: 16
batch: 32
lr: 0.001
optimizer: adam
background_cap: 400
gain_jitter: 0.3
shift_jitter: 8.0
zoom_jitter: 0.1
weight_decay: 0.0001
seed: 0
holdout_subjects:
- 11
- 12
- 13
keep_best: true
patience: 4
hard_negatives: 10
