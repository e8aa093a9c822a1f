# The quick config: the whole pipeline (avoid pipeline / make demo), sized for 2 CPU cores (how long
# it takes: docs/getting-started.md, "How long things take"). These are the built-in defaults (tests/test_config.py keeps them equal); print them with
# `avoid config`. Every field is documented in avoidcli/config/ (`avoid config --explain`, docs/config.md).
run_dir: runs/quick
gen_world:
  seed: 0
  train_count: 24
  test_count: 20
  max_attempts: 20
  train:
    length_m: 60.0
    width_m: 10.0
    wall_height_m: 3.0
    obstacle_density: 2.0
    box_fraction: 0.3
    cylinder_radius_m:
    - 0.3
    - 0.6
    box_side_m:
    - 0.6
    - 1.2
    obstacle_height_m:
    - 2.2
    - 3.0
    obstacle_grey:
    - 0.05
    - 0.35
    min_gap_m: 1.4
    wall_gap_m: 0.3
    start_x_m: 2.0
    start_clear_m: 6.0
    goal_margin_m: 3.0
    ground_grey: 0.55
    wall_grey: 0.8
    obstacle_density_max: 4.0
  test:
    length_m: 100.0
    width_m: 10.0
    wall_height_m: 3.0
    obstacle_density: 2.0
    box_fraction: 0.3
    cylinder_radius_m:
    - 0.3
    - 0.6
    box_side_m:
    - 0.6
    - 1.2
    obstacle_height_m:
    - 2.2
    - 3.0
    obstacle_grey:
    - 0.05
    - 0.35
    min_gap_m: 1.4
    wall_gap_m: 0.3
    start_x_m: 2.0
    start_clear_m: 6.0
    goal_margin_m: 3.0
    ground_grey: 0.55
    wall_grey: 0.8
sim:
  speed_mps: 2.0
  altitude_m: 1.0
  control_hz: 15.0
  heading_step_deg: 3.0
  heading_limit_deg: 45.0
  drone_radius_m: 0.25
  time_limit_factor: 2.5
  camera:
    width: 64
    height: 64
    fov_deg: 90.0
    near_m: 0.05
    far_m: 40.0
    pitch_deg: 0.0
    panel_m: 4.0
    cull: true
pilot:
  horizon_s: 4.0
  hold_ticks:
  - 2
  - 4
  - 7
  - 10
  - 14
  - 19
  - 25
  - 32
  safe_clearance_m: 1.0
  weight_clearance: 4.0
  weight_center: 0.6
  center_band: 0.3
  weight_heading: 0.3
  weight_turn: 0.05
  weight_switch: 0.0
  switch_from: own
record:
  seed: 0
  episodes: 32
  workers: 2
  pilot: scripted
  checkpoint: ''
  beta: 0.0
  world_kind: train
  start_jitter_y_m: 2.0
  start_jitter_heading_deg: 30.0
  noise:
    burst_prob: 0.0
    burst_ticks:
    - 3
    - 8
preprocess:
  seed: 0
  clip_length: 8
  image_size:
  - 32
  - 32
  test_fraction: 0.3
  label_lag_ms: 0.0
  split: episode
  include_crashed: false
model:
  kind: cnn3d
  channels:
  - 8
  - 16
  - 32
  - 32
  hidden: 128
  dropout: 0.0
  init_std: 0.0
train:
  seed: 0
  epochs: 4
  batch_size: 64
  lr: 0.001
  lr_schedule: cosine
  weight_decay: 0.0
  class_weights: balanced
  flip_augment: true
  eval_every: 0
  eval_clips: 1000
  device: auto
  threads: 0
  precision: fp32
  channels_last: true
  first_conv_fp32: true
  init_from: ''
  keep_checkpoints: false
eval:
  worlds:
  - '{run_dir}/worlds'
  world_kind: test
  canonical: true
  fresh_count: 0
  fresh_seed: 1000
  batch_size: 64
  workers: 3
  baselines: true
  offline: true
  offline_train_clips: 4096
  device: auto
  threads: 0
  video_worlds: []
dagger:
  rounds: 2
  episodes: 24
  beta: 0.5
  beta_decay: 0.5
  epochs: 1
pipeline:
  noise:
    burst_prob: 0.04
    burst_ticks:
    - 3
    - 8
  dagger: true
study:
  worlds_per_point: 20
  seed: 5000
  densities:
  - 1.0
  - 2.0
  - 3.0
  - 4.0
  - 5.0
  checkpoints_variant: bc
  model_kinds:
  - mlp_frame
  - cnn2d_frame
  - cnn2d_stack
  - cnn3d
  - cnn_gru
  model_epochs: 2
  data_minutes:
  - 5.0
  - 15.0
  - 30.0
  - 60.0
