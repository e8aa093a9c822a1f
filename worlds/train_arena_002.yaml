format: avoid.world
version: 1
name: train_arena_002
kind: train
seed: 100
index: 2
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
- shape: box
  x_m: 11.398
  y_m: 0.787
  size_x_m: 1.16
  size_y_m: 0.893
  height_m: 2.201
  rgb: [0.19, 0.19, 0.19]
- shape: cylinder
  x_m: 21.695
  y_m: -3.211
  radius_m: 0.456
  height_m: 2.976
  rgb: [0.183, 0.183, 0.183]
- shape: box
  x_m: 24.009
  y_m: -0.915
  size_x_m: 1.013
  size_y_m: 0.866
  height_m: 2.244
  rgb: [0.132, 0.132, 0.132]
- shape: cylinder
  x_m: 27.382
  y_m: -0.095
  radius_m: 0.325
  height_m: 2.704
  rgb: [0.134, 0.134, 0.134]
- shape: cylinder
  x_m: 27.711
  y_m: 2.848
  radius_m: 0.588
  height_m: 2.419
  rgb: [0.286, 0.286, 0.286]
- shape: cylinder
  x_m: 33.38
  y_m: 0.417
  radius_m: 0.379
  height_m: 2.919
  rgb: [0.142, 0.142, 0.142]
- shape: cylinder
  x_m: 35.958
  y_m: 3.943
  radius_m: 0.316
  height_m: 2.468
  rgb: [0.29, 0.29, 0.29]
- shape: cylinder
  x_m: 42.527
  y_m: -0.993
  radius_m: 0.308
  height_m: 2.953
  rgb: [0.212, 0.212, 0.212]
- shape: cylinder
  x_m: 52.84
  y_m: 2.181
  radius_m: 0.38
  height_m: 2.977
  rgb: [0.324, 0.324, 0.324]
- shape: cylinder
  x_m: 56.192
  y_m: -1.241
  radius_m: 0.47
  height_m: 2.528
  rgb: [0.18, 0.18, 0.18]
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
