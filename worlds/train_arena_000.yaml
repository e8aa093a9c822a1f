format: avoid.world
version: 1
name: train_arena_000
kind: train
seed: 100
index: 0
attempt: 0
arena:
  length_m: 60.0
  width_m: 10.0
  wall_height_m: 3.0
  ground_rgb: [0.55, 0.55, 0.55]
  wall_rgb: [0.8, 0.8, 0.8]
start: {x_m: 2.0, y_m: 0.0, heading_deg: 0.0}
goal_x_m: 57.0
obstacles:
- shape: cylinder
  x_m: 10.454
  y_m: -3.654
  radius_m: 0.327
  height_m: 2.833
  rgb: [0.219, 0.219, 0.219]
- shape: box
  x_m: 12.557
  y_m: 2.683
  size_x_m: 1.175
  size_y_m: 0.828
  height_m: 2.841
  rgb: [0.185, 0.185, 0.185]
- shape: box
  x_m: 23.47
  y_m: -2.941
  size_x_m: 0.732
  size_y_m: 0.785
  height_m: 2.647
  rgb: [0.331, 0.331, 0.331]
- shape: box
  x_m: 28.548
  y_m: -2.333
  size_x_m: 0.614
  size_y_m: 0.886
  height_m: 2.585
  rgb: [0.077, 0.077, 0.077]
- shape: box
  x_m: 31.306
  y_m: 3.683
  size_x_m: 1.124
  size_y_m: 1.185
  height_m: 2.665
  rgb: [0.288, 0.288, 0.288]
- shape: cylinder
  x_m: 31.807
  y_m: -0.502
  radius_m: 0.315
  height_m: 2.976
  rgb: [0.164, 0.164, 0.164]
- shape: cylinder
  x_m: 38.685
  y_m: 2.339
  radius_m: 0.423
  height_m: 2.799
  rgb: [0.217, 0.217, 0.217]
- shape: cylinder
  x_m: 41.623
  y_m: -2.352
  radius_m: 0.417
  height_m: 2.72
  rgb: [0.163, 0.163, 0.163]
- shape: box
  x_m: 47.305
  y_m: 3.246
  size_x_m: 0.755
  size_y_m: 0.917
  height_m: 2.327
  rgb: [0.079, 0.079, 0.079]
- shape: box
  x_m: 47.967
  y_m: -3.169
  size_x_m: 0.979
  size_y_m: 0.666
  height_m: 2.712
  rgb: [0.064, 0.064, 0.064]
generator:
  length_m: 60.0
  width_m: 10.0
  wall_height_m: 3.0
  obstacle_density: 2.0
  box_fraction: 0.3
  cylinder_radius_m: [0.3, 0.6]
  box_side_m: [0.6, 1.2]
  obstacle_height_m: [2.2, 3.0]
  obstacle_grey: [0.05, 0.35]
  min_gap_m: 1.4
  wall_gap_m: 0.3
  start_x_m: 2.0
  start_clear_m: 6.0
  goal_margin_m: 3.0
  ground_grey: 0.55
  wall_grey: 0.8
