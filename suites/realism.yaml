# The realism suite of avoid: the test corridors of training flown under a harder simulator, one
# change per family (a camera that is not perfect, a drone that reacts late or flies faster, fog,
# obstacles that move).
# Format avoid.suite v1 (avoidcli/stages/suite_file.py, docs/formats.md); each family's sim:
# mapping sets SimConfig fields (docs/config.md) over the run's config, for every checkpoint and
# both baselines alike.
# Run it: avoid suite --suite suites/realism.yaml --checkpoint models/<name>.pt   (--split validation
# for choosing anything). Seeds: test 75100 + 100 i, validation 85100 + 100 i for family i, apart
# from suites/standard.yaml's 70100.. and 80100.. A world is drawn from its seed and index, so a
# family's first worlds stay the same when its count grows: speed_4mps, fog and moving_fast (the
# families a student is furthest behind its teacher on) have 50 test and 30 validation worlds,
# enough to tell 90% from 80%, since issue 44; their first 20 and 10 are the worlds they had. The
# dynamics families (issue 45) fly the quadrotor of sim.dynamics (docs/simulator.md) under a network
# trained on the kinematic drone unless its config says otherwise.
format: avoid.suite
version: 1
name: realism
description: >-
  The quick and paper configs' test corridors (100 m, 10 m wide, 2 obstacles per 100 m^2), each
  family flown under one harder simulator setting: sensor noise, motion blur, dropped frames,
  1-3 ticks of latency, 3 and 4 m/s at the paper's turn rate, fog, obstacles moving slow and fast,
  and a quadrotor with a body instead of the paper's kinematic drone, at 2 and 4 m/s, in wind and gusts.
base:
  length_m: 100.0
max_attempts: 50
families:
- name: noise
  description: read noise of std 6 grey levels and shot noise of 0.25 grey levels per electron (std 5.7 at mid-grey)
  sim: {sensor: {read_noise_std: 6.0, shot_noise: 0.25}}
  test: {seed: 75100, count: 20}
  validation: {seed: 85100, count: 10}
- name: blur
  description: motion blur, 3 renders along the tick's motion over a shutter of the whole tick
  sim: {sensor: {motion_blur_samples: 3, motion_blur_exposure: 1.0}}
  test: {seed: 75200, count: 20}
  validation: {seed: 85200, count: 10}
- name: drops
  description: a tenth of the frames dropped (the last frame delivered again)
  sim: {sensor: {drop_prob: 0.1}}
  test: {seed: 75300, count: 20}
  validation: {seed: 85300, count: 10}
- name: latency_1
  description: the command decided on a frame steers one tick later
  sim: {latency_ticks: 1}
  test: {seed: 75400, count: 20}
  validation: {seed: 85400, count: 10}
- name: latency_2
  description: the command decided on a frame steers two ticks later
  sim: {latency_ticks: 2}
  test: {seed: 75500, count: 20}
  validation: {seed: 85500, count: 10}
- name: latency_3
  description: the command decided on a frame steers three ticks later
  sim: {latency_ticks: 3}
  test: {seed: 75600, count: 20}
  validation: {seed: 85600, count: 10}
- name: speed_3mps
  description: 3 m/s (training 2 m/s) at the paper's turn rate of 45 degrees per second
  sim: {speed_mps: 3.0, turn_rate_dps: 45.0}
  test: {seed: 75700, count: 20}
  validation: {seed: 85700, count: 10}
- name: speed_4mps
  description: 4 m/s (training 2 m/s) at the paper's turn rate of 45 degrees per second
  sim: {speed_mps: 4.0, turn_rate_dps: 45.0}
  test: {seed: 75800, count: 50}
  validation: {seed: 85800, count: 30}
- name: fog
  description: fog of visibility 25 m (contrast e^-3 of clear air at 25 m), grey 0.7
  sim: {fog_visibility_m: 25.0, fog_grey: 0.7}
  test: {seed: 75900, count: 50}
  validation: {seed: 85900, count: 30}
- name: moving_slow
  description: three tenths of the obstacles moving across the corridor, back and forth, at 0.3-0.6 m/s
  arena: {moving_share: 0.3, moving_speed_mps: [0.3, 0.6]}
  test: {seed: 76000, count: 20}
  validation: {seed: 86000, count: 10}
- name: moving_fast
  description: three tenths of the obstacles moving across the corridor, back and forth, at 1.0-1.5 m/s
  arena: {moving_share: 0.3, moving_speed_mps: [1.0, 1.5]}
  test: {seed: 76100, count: 50}
  validation: {seed: 86100, count: 30}
- name: dynamics
  description: the quadrotor (sim.dynamics quadrotor; training flew the kinematic drone) at 2 m/s, in still air, its camera on the body
  sim: {dynamics: quadrotor}
  test: {seed: 76200, count: 20}
  validation: {seed: 86200, count: 10}
- name: dynamics_4mps
  description: the quadrotor at 4 m/s at the paper's turn rate of 45 degrees per second
  sim: {dynamics: quadrotor, speed_mps: 4.0, turn_rate_dps: 45.0}
  test: {seed: 76300, count: 20}
  validation: {seed: 86300, count: 10}
- name: wind
  description: the quadrotor in a steady crosswind of 3 m/s (towards the corridor's left), banked into it
  sim: {dynamics: quadrotor, wind: {mean_mps: [0.0, 3.0]}}
  test: {seed: 76400, count: 20}
  validation: {seed: 86400, count: 10}
- name: wind_gusts
  description: the quadrotor in a crosswind of 2 m/s gusting 1.5 m/s (standard deviation per axis, Dryden's first-order filter, 1 s)
  sim: {dynamics: quadrotor, wind: {mean_mps: [0.0, 2.0], gust_std_mps: 1.5, gust_time_s: 1.0}}
  test: {seed: 76500, count: 20}
  validation: {seed: 86500, count: 10}
