format: avoid.world
version: 1
name: train_arena_002
kind: train
seed: 100
index: 2
attempt: 0
arena:
  length_m: 40.0
  width_m: 12.0
  wall_height_m: 3.0
  ground_rgb: [0.55, 0.55, 0.55]
  wall_rgb: [0.8, 0.8, 0.8]
start: {x_m: 2.0, y_m: 0.0, heading_deg: 0.0}
goal_x_m: 37.0
obstacles:
- shape: box
  x_m: 9.997
  y_m: 0.972
  size_x_m: 1.16
  size_y_m: 0.893
  height_m: 2.201
  rgb: [0.19, 0.19, 0.19]
- shape: cylinder
  x_m: 16.047
  y_m: -3.968
  radius_m: 0.456
  height_m: 2.976
  rgb: [0.183, 0.183, 0.183]
- shape: box
  x_m: 17.407
  y_m: -1.13
  size_x_m: 1.013
  size_y_m: 0.866
  height_m: 2.244
  rgb: [0.132, 0.132, 0.132]
- shape: cylinder
  x_m: 19.583
  y_m: 3.54
  radius_m: 0.588
  height_m: 2.419
  rgb: [0.286, 0.286, 0.286]
- shape: cylinder
  x_m: 22.35
  y_m: 2.638
  radius_m: 0.342
  height_m: 2.873
  rgb: [0.242, 0.242, 0.242]
- shape: cylinder
  x_m: 22.914
  y_m: 0.514
  radius_m: 0.379
  height_m: 2.919
  rgb: [0.142, 0.142, 0.142]
- shape: cylinder
  x_m: 24.429
  y_m: 4.842
  radius_m: 0.316
  height_m: 2.468
  rgb: [0.29, 0.29, 0.29]
- shape: cylinder
  x_m: 28.289
  y_m: -1.219
  radius_m: 0.308
  height_m: 2.953
  rgb: [0.212, 0.212, 0.212]
- shape: cylinder
  x_m: 34.349
  y_m: 2.685
  radius_m: 0.38
  height_m: 2.977
  rgb: [0.324, 0.324, 0.324]
- shape: cylinder
  x_m: 36.319
  y_m: -1.534
  radius_m: 0.47
  height_m: 2.528
  rgb: [0.18, 0.18, 0.18]
generator:
  length_m: 40.0
  width_m: 12.0
  wall_height_m: 3.0
  obstacle_density: 3.0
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
