net:
  input: 75
  width: 8
  heading: true
env:
  asr: true
  roi: null
  max_steps: 120
  start_step_mm: 5.0
  start_step_deg: 5.0
  history: 30
  close_pairs: 3
  close: 0.01
  goal_mm: 1.0
  goal_deg: 1.0
  min_nonzero: 0.3
  stop_at_goal: true
  obs_size: 75
  confidence_downsample: 2
  heading: true
  compact: true
replay: 30000
batch: 32
update_every: 4
target_every: 500
gamma: 0.9
supervised_updates: 6000
supervised_lr: 0.001
updates: 50000
eps_start: 0.3
eps_end: 0.05
eps_steps: 40000
lr_schedule:
- - 0
  - 0.001
- - 20000
  - 0.0005
- - 40000
  - 0.0001
margin_weight: 2.0
margin: 0.8
aggregate: 20000
aggregate_weight: 1.0
dagger: 0.5
dagger_from: 2000
volumes: 25
extra_subjects: 49
seed: 0
log_every: 500
