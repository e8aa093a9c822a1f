format: avoid.world
version: 1
name: canonical_000
kind: test
seed: 200
index: 0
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
  x_m: 8.225
  y_m: -2.159
  radius_m: 0.462
  height_m: 2.27
  rgb: [0.071, 0.071, 0.071]
- shape: cylinder
  x_m: 23.456
  y_m: -2.144
  radius_m: 0.373
  height_m: 2.977
  rgb: [0.163, 0.163, 0.163]
- shape: box
  x_m: 34.584
  y_m: 2.375
  size_x_m: 0.89
  size_y_m: 0.686
  height_m: 2.672
  rgb: [0.319, 0.319, 0.319]
- shape: cylinder
  x_m: 34.865
  y_m: -2.488
  radius_m: 0.589
  height_m: 2.593
  rgb: [0.221, 0.221, 0.221]
- shape: cylinder
  x_m: 35.765
  y_m: 0.216
  radius_m: 0.491
  height_m: 2.499
  rgb: [0.232, 0.232, 0.232]
- shape: cylinder
  x_m: 39.083
  y_m: -3.053
  radius_m: 0.353
  height_m: 2.234
  rgb: [0.317, 0.317, 0.317]
- shape: cylinder
  x_m: 42.367
  y_m: 1.146
  radius_m: 0.498
  height_m: 2.326
  rgb: [0.336, 0.336, 0.336]
- shape: cylinder
  x_m: 47.33
  y_m: -0.117
  radius_m: 0.595
  height_m: 2.767
  rgb: [0.175, 0.175, 0.175]
- shape: cylinder
  x_m: 53.381
  y_m: -2.77
  radius_m: 0.329
  height_m: 2.369
  rgb: [0.089, 0.089, 0.089]
- shape: cylinder
  x_m: 58.098
  y_m: 3.734
  radius_m: 0.382
  height_m: 2.737
  rgb: [0.184, 0.184, 0.184]
- shape: box
  x_m: 62.508
  y_m: -1.624
  size_x_m: 0.994
  size_y_m: 0.744
  height_m: 2.453
  rgb: [0.275, 0.275, 0.275]
- shape: cylinder
  x_m: 63.4
  y_m: 2.137
  radius_m: 0.323
  height_m: 2.288
  rgb: [0.132, 0.132, 0.132]
- shape: cylinder
  x_m: 69.141
  y_m: 1.943
  radius_m: 0.398
  height_m: 2.899
  rgb: [0.22, 0.22, 0.22]
- shape: box
  x_m: 82.573
  y_m: -3.038
  size_x_m: 0.889
  size_y_m: 1.106
  height_m: 2.952
  rgb: [0.345, 0.345, 0.345]
- shape: cylinder
  x_m: 86.28
  y_m: -0.708
  radius_m: 0.542
  height_m: 2.24
  rgb: [0.133, 0.133, 0.133]
- shape: cylinder
  x_m: 91.825
  y_m: 1.229
  radius_m: 0.499
  height_m: 2.373
  rgb: [0.076, 0.076, 0.076]
- shape: box
  x_m: 92.611
  y_m: -1.889
  size_x_m: 0.624
  size_y_m: 0.868
  height_m: 2.71
  rgb: [0.197, 0.197, 0.197]
- shape: box
  x_m: 96.424
  y_m: 2.122
  size_x_m: 0.777
  size_y_m: 1.046
  height_m: 2.358
  rgb: [0.244, 0.244, 0.244]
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
