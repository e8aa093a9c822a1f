format: avoid.world
version: 1
name: canonical_001
kind: test
seed: 200
index: 1
attempt: 0
arena:
  length_m: 100.0
  width_m: 10.0
  wall_height_m: 3.0
  ground_rgb: [0.55, 0.55, 0.55]
  wall_rgb: [0.8, 0.8, 0.8]
start: {x_m: 2.0, y_m: 0.0, heading_deg: 0.0}
goal_x_m: 97.0
obstacles:
- shape: cylinder
  x_m: 10.086
  y_m: -1.819
  radius_m: 0.493
  height_m: 2.971
  rgb: [0.122, 0.122, 0.122]
- shape: cylinder
  x_m: 16.037
  y_m: 4.271
  radius_m: 0.3
  height_m: 2.891
  rgb: [0.314, 0.314, 0.314]
- shape: box
  x_m: 29.758
  y_m: 3.553
  size_x_m: 0.779
  size_y_m: 0.657
  height_m: 2.837
  rgb: [0.231, 0.231, 0.231]
- shape: cylinder
  x_m: 33.472
  y_m: 2.708
  radius_m: 0.527
  height_m: 2.256
  rgb: [0.088, 0.088, 0.088]
- shape: cylinder
  x_m: 41.481
  y_m: -0.712
  radius_m: 0.596
  height_m: 2.595
  rgb: [0.307, 0.307, 0.307]
- shape: box
  x_m: 43.649
  y_m: 0.918
  size_x_m: 1.138
  size_y_m: 0.794
  height_m: 2.501
  rgb: [0.069, 0.069, 0.069]
- shape: cylinder
  x_m: 50.795
  y_m: 0.2
  radius_m: 0.503
  height_m: 2.377
  rgb: [0.13, 0.13, 0.13]
- shape: box
  x_m: 51.331
  y_m: 3.439
  size_x_m: 0.825
  size_y_m: 0.697
  height_m: 2.791
  rgb: [0.315, 0.315, 0.315]
- shape: box
  x_m: 54.41
  y_m: 0.991
  size_x_m: 1.004
  size_y_m: 0.679
  height_m: 2.863
  rgb: [0.156, 0.156, 0.156]
- shape: box
  x_m: 58.08
  y_m: -1.179
  size_x_m: 1.133
  size_y_m: 0.774
  height_m: 2.444
  rgb: [0.224, 0.224, 0.224]
- shape: cylinder
  x_m: 60.316
  y_m: 0.805
  radius_m: 0.457
  height_m: 2.971
  rgb: [0.102, 0.102, 0.102]
- shape: cylinder
  x_m: 65.144
  y_m: -2.844
  radius_m: 0.344
  height_m: 2.44
  rgb: [0.311, 0.311, 0.311]
- shape: cylinder
  x_m: 65.711
  y_m: 4.119
  radius_m: 0.432
  height_m: 2.914
  rgb: [0.208, 0.208, 0.208]
- shape: cylinder
  x_m: 75.592
  y_m: -0.386
  radius_m: 0.356
  height_m: 2.966
  rgb: [0.132, 0.132, 0.132]
- shape: cylinder
  x_m: 77.124
  y_m: -2.103
  radius_m: 0.42
  height_m: 2.771
  rgb: [0.249, 0.249, 0.249]
- shape: cylinder
  x_m: 83.16
  y_m: 4.015
  radius_m: 0.384
  height_m: 2.545
  rgb: [0.118, 0.118, 0.118]
- shape: cylinder
  x_m: 87.802
  y_m: -1.695
  radius_m: 0.368
  height_m: 2.495
  rgb: [0.202, 0.202, 0.202]
- shape: cylinder
  x_m: 89.571
  y_m: 3.004
  radius_m: 0.487
  height_m: 2.652
  rgb: [0.058, 0.058, 0.058]
generator:
  length_m: 100.0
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
