format: avoid.world
version: 1
name: canonical_002
kind: test
seed: 200
index: 2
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
  x_m: 14.906
  y_m: 3.09
  radius_m: 0.384
  height_m: 2.828
  rgb: [0.153, 0.153, 0.153]
- shape: cylinder
  x_m: 17.592
  y_m: 2.174
  radius_m: 0.471
  height_m: 2.243
  rgb: [0.264, 0.264, 0.264]
- shape: cylinder
  x_m: 19.973
  y_m: -1.334
  radius_m: 0.531
  height_m: 2.562
  rgb: [0.1, 0.1, 0.1]
- shape: cylinder
  x_m: 25.147
  y_m: -3.836
  radius_m: 0.56
  height_m: 2.905
  rgb: [0.142, 0.142, 0.142]
- shape: cylinder
  x_m: 29.046
  y_m: 1.144
  radius_m: 0.536
  height_m: 2.973
  rgb: [0.128, 0.128, 0.128]
- shape: box
  x_m: 39.023
  y_m: -2.828
  size_x_m: 0.745
  size_y_m: 0.716
  height_m: 2.229
  rgb: [0.31, 0.31, 0.31]
- shape: cylinder
  x_m: 47.377
  y_m: -0.879
  radius_m: 0.471
  height_m: 2.274
  rgb: [0.343, 0.343, 0.343]
- shape: cylinder
  x_m: 48.888
  y_m: 0.74
  radius_m: 0.333
  height_m: 2.392
  rgb: [0.283, 0.283, 0.283]
- shape: box
  x_m: 54.476
  y_m: 2.98
  size_x_m: 1.169
  size_y_m: 1.033
  height_m: 2.733
  rgb: [0.231, 0.231, 0.231]
- shape: cylinder
  x_m: 56.91
  y_m: -4.056
  radius_m: 0.408
  height_m: 2.256
  rgb: [0.235, 0.235, 0.235]
- shape: cylinder
  x_m: 59.324
  y_m: -1.482
  radius_m: 0.447
  height_m: 2.264
  rgb: [0.281, 0.281, 0.281]
- shape: box
  x_m: 67.478
  y_m: -2.926
  size_x_m: 1.198
  size_y_m: 1.039
  height_m: 2.391
  rgb: [0.151, 0.151, 0.151]
- shape: box
  x_m: 72.325
  y_m: -0.136
  size_x_m: 1.027
  size_y_m: 0.786
  height_m: 2.781
  rgb: [0.214, 0.214, 0.214]
- shape: box
  x_m: 75.966
  y_m: 1.485
  size_x_m: 0.929
  size_y_m: 0.729
  height_m: 2.712
  rgb: [0.308, 0.308, 0.308]
- shape: box
  x_m: 81.417
  y_m: 0.058
  size_x_m: 0.621
  size_y_m: 0.895
  height_m: 2.709
  rgb: [0.346, 0.346, 0.346]
- shape: box
  x_m: 86.071
  y_m: 1.554
  size_x_m: 1.015
  size_y_m: 0.848
  height_m: 2.885
  rgb: [0.141, 0.141, 0.141]
- shape: box
  x_m: 90.057
  y_m: 2.097
  size_x_m: 1.145
  size_y_m: 1.03
  height_m: 2.612
  rgb: [0.246, 0.246, 0.246]
- shape: box
  x_m: 95.365
  y_m: 2.798
  size_x_m: 0.725
  size_y_m: 0.846
  height_m: 2.45
  rgb: [0.296, 0.296, 0.296]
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
