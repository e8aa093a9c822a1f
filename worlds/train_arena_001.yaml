format: avoid.world
version: 1
name: train_arena_001
kind: train
seed: 100
index: 1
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
  x_m: 9.903
  y_m: 2.855
  radius_m: 0.502
  height_m: 2.699
  rgb: [0.122, 0.122, 0.122]
- shape: box
  x_m: 16.658
  y_m: 2.824
  size_x_m: 0.637
  size_y_m: 0.988
  height_m: 2.794
  rgb: [0.203, 0.203, 0.203]
- shape: cylinder
  x_m: 17.496
  y_m: -0.92
  radius_m: 0.351
  height_m: 2.725
  rgb: [0.133, 0.133, 0.133]
- shape: box
  x_m: 19.997
  y_m: -0.187
  size_x_m: 1.115
  size_y_m: 0.755
  height_m: 2.296
  rgb: [0.226, 0.226, 0.226]
- shape: cylinder
  x_m: 20.525
  y_m: 3.824
  radius_m: 0.485
  height_m: 2.906
  rgb: [0.337, 0.337, 0.337]
- shape: cylinder
  x_m: 22.2
  y_m: -3.619
  radius_m: 0.554
  height_m: 2.327
  rgb: [0.07, 0.07, 0.07]
- shape: box
  x_m: 25.253
  y_m: 0.085
  size_x_m: 1.106
  size_y_m: 0.941
  height_m: 2.35
  rgb: [0.092, 0.092, 0.092]
- shape: cylinder
  x_m: 30.419
  y_m: -3.33
  radius_m: 0.495
  height_m: 2.84
  rgb: [0.152, 0.152, 0.152]
- shape: box
  x_m: 35.931
  y_m: -3.478
  size_x_m: 0.815
  size_y_m: 1.146
  height_m: 2.453
  rgb: [0.311, 0.311, 0.311]
- shape: cylinder
  x_m: 41.276
  y_m: 0.875
  radius_m: 0.556
  height_m: 2.732
  rgb: [0.062, 0.062, 0.062]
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
