# The standard robustness suite of avoid: closed-loop success on world families like and
# unlike training. Format avoid.suite v1 (avoidcli/stages/suite.py, docs/formats.md).
# Run it: avoid suite --checkpoint models/<name>.pt   (--split validation for choosing anything)
# Test seeds report; validation seeds (other seeds, fewer worlds) choose levers and checkpoints.
format: avoid.suite
version: 1
name: standard
description: >-
  The quick and paper configs' test corridors (100 m, 10 m wide, 2 obstacles per 100 m^2,
  obstacle greys 0.05-0.35, ground 0.55, walls 0.8), and families that change one thing.
base:
  length_m: 100.0
max_attempts: 50
families:
- name: in_distribution
  description: the test corridors of the training recipe
  arena: {}
  test: {seed: 70100, count: 100}
  validation: {seed: 80100, count: 50}
- name: denser_1.5x
  description: 1.5 times the training density (3 obstacles per 100 m^2)
  arena: {obstacle_density: 3.0}
  test: {seed: 70200, count: 20}
  validation: {seed: 80200, count: 10}
- name: denser_2x
  description: twice the training density (4 obstacles per 100 m^2)
  arena: {obstacle_density: 4.0}
  test: {seed: 70300, count: 20}
  validation: {seed: 80300, count: 10}
- name: lighter_obstacles
  description: obstacle greys 0.45-0.70, lighter than any training obstacle (0.05-0.35)
  arena: {obstacle_grey: [0.45, 0.7]}
  test: {seed: 70400, count: 20}
  validation: {seed: 80400, count: 10}
- name: other_shades
  description: walls 0.5-1.0 and ground 0.3-0.8, drawn per world (training 0.8 and 0.55)
  arena: {wall_grey: [0.5, 1.0], ground_grey: [0.3, 0.8]}
  test: {seed: 70500, count: 20}
  validation: {seed: 80500, count: 10}
- name: textured
  description: every obstacle, wall and ground textured (checker, stripes or noise)
  arena: {texture_prob: 1.0, wall_texture_prob: 1.0}
  test: {seed: 70600, count: 20}
  validation: {seed: 80600, count: 10}
- name: other_light
  description: the light from another direction, drawn per world (elevation 20-80 degrees)
  arena: {light_random: true}
  test: {seed: 70700, count: 20}
  validation: {seed: 80700, count: 10}
- name: cylinders_only
  description: no boxes
  arena: {box_fraction: 0.0}
  test: {seed: 70800, count: 20}
  validation: {seed: 80800, count: 10}
- name: boxes_only
  description: no cylinders
  arena: {box_fraction: 1.0}
  test: {seed: 70900, count: 20}
  validation: {seed: 80900, count: 10}
- name: larger_obstacles
  description: cylinder radii 0.6-0.9 m and box sides 1.2-1.8 m (training 0.3-0.6 and 0.6-1.2)
  arena: {cylinder_radius_m: [0.6, 0.9], box_side_m: [1.2, 1.8]}
  test: {seed: 71000, count: 20}
  validation: {seed: 81000, count: 10}
- name: narrower_corridor
  description: a corridor 7 m wide (training 10 m)
  arena: {width_m: 7.0}
  test: {seed: 71100, count: 20}
  validation: {seed: 81100, count: 10}
- name: long_500m
  description: corridors 500 m long (training arenas 60 m, test corridors 100 m)
  arena: {length_m: 500.0}
  test: {seed: 71200, count: 20}
  validation: {seed: 81200, count: 5}
