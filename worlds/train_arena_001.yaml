format: avoid.world
version: 1
name: train_arena_001
kind: train
seed: 100
index: 1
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
- shape: cylinder
  x_m: 9.118
  y_m: 3.535
  radius_m: 0.502
  height_m: 2.699
  rgb: [0.122, 0.122, 0.122]
- shape: box
  x_m: 13.088
  y_m: 3.495
  size_x_m: 0.637
  size_y_m: 0.988
  height_m: 2.794
  rgb: [0.203, 0.203, 0.203]
- shape: cylinder
  x_m: 13.58
  y_m: -1.132
  radius_m: 0.351
  height_m: 2.725
  rgb: [0.133, 0.133, 0.133]
- shape: cylinder
  x_m: 15.36
  y_m: 4.732
  radius_m: 0.485
  height_m: 2.906
  rgb: [0.337, 0.337, 0.337]
- shape: cylinder
  x_m: 16.344
  y_m: -4.492
  radius_m: 0.554
  height_m: 2.327
  rgb: [0.07, 0.07, 0.07]
- shape: box
  x_m: 18.138
  y_m: 0.105
  size_x_m: 1.106
  size_y_m: 0.941
  height_m: 2.35
  rgb: [0.092, 0.092, 0.092]
- shape: cylinder
  x_m: 21.174
  y_m: -4.122
  radius_m: 0.495
  height_m: 2.84
  rgb: [0.152, 0.152, 0.152]
- shape: box
  x_m: 24.413
  y_m: -4.321
  size_x_m: 0.815
  size_y_m: 1.146
  height_m: 2.453
  rgb: [0.311, 0.311, 0.311]
- shape: cylinder
  x_m: 26.447
  y_m: -1.293
  radius_m: 0.425
  height_m: 2.818
  rgb: [0.177, 0.177, 0.177]
- shape: cylinder
  x_m: 27.554
  y_m: 1.086
  radius_m: 0.556
  height_m: 2.732
  rgb: [0.062, 0.062, 0.062]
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
