# The levers of the realism issue (a camera that is not perfect, a drone that reacts late or flies
# faster, obstacles that move), each a whole quick pipeline against today's recipe (configs/quick.yaml
# as it stands), each final network scored on the validation seeds of both suites at once
# (suites/harder.yaml: every family of suites/standard.yaml and of suites/realism.yaml).
# Format avoid.ablation v1 (avoidcli/experiments/ablation.py). Run: make ablation-realism.
format: avoid.ablation
version: 1
config: configs/quick.yaml
suite: suites/harder.yaml
split: validation
runs_dir: runs/ablation-realism
record: ablations/realism.record.json
baseline: today
levers:
- name: today
  description: "today's recipe, the quick config as it stands (its final network: models/quick_cosine_dagger2.pt's recipe)"
  set: []
- name: harder_dagger4
  description: "training and DAgger under the harder simulator: half the episodes (record.sim_mix_share 0.5) each flown under one of the realism suite's sim families (noise, blur, drops, latency 1-3, 3 and 4 m/s, fog), three tenths of the training arenas' obstacles moving at 0.3-1.5 m/s, with obstacle greys drawn over 0-0.6 (density_obstacle_grey's range, its lighter_obstacles 9/10 on the quick ablation's validation seeds) and 4 DAgger rounds of 2 epochs (models/quick_density_dagger4.pt's schedule) instead of today's 2 of 1"
  set: [record.sim_mix=suites/realism.yaml, record.sim_mix_share=0.5, gen_world.train.moving_share=0.3, "gen_world.train.moving_speed_mps=[0.3,1.5]", "gen_world.train.obstacle_grey=[0.0,0.6]", dagger.rounds=4, dagger.epochs=2]
- name: dagger4
  description: "today's recipe with 4 DAgger rounds of 2 epochs (models/quick_density_dagger4.pt's schedule) instead of 2 of 1: the reference harder_dagger4 is read against"
  set: [dagger.rounds=4, dagger.epochs=2]
- name: dagger4_moving
  description: "dagger4 with three tenths of the training arenas' obstacles moving across the corridor at 0.3-1.5 m/s (the teacher plans against their future positions), the simulator as today's: dagger4 crossed none of the moving_fast validation worlds, its crashes in view and avoidable 20 ticks before"
  set: [dagger.rounds=4, dagger.epochs=2, gen_world.train.moving_share=0.3, "gen_world.train.moving_speed_mps=[0.3,1.5]"]
- name: ensemble_dagger
  description: "EnsembleDAgger: each DAgger round also trains a second network (another seed, warm-started from its own), and round 2 flies the pair with a gate: the teacher flies every tick where they disagree by more than 0.15 (the largest std of their softmax probabilities), besides DAgger's beta"
  set: [dagger.members=2, dagger.gate_std=0.15]
- name: label_shift
  description: "what the forensics point to, and a latency-aware label: today's crashes on the validation seeds were in view and avoidable 20 ticks before, mostly not 5 (late decisions); frame t takes the teacher's command of two ticks later (preprocess.label_lag_ms 133), so the student decides early by the latency it may meet"
  set: [preprocess.label_lag_ms=133.3]
- name: grey_wide
  description: "obstacle greys drawn over 0-0.75 instead of 0.05-0.35, each obstacle its own (the lighter_obstacles family's greys 0.45-0.7 inside the range): an obstacle told by its shape and edges, not by being dark"
  set: ["gen_world.train.obstacle_grey=[0.0,0.75]"]
- name: depth
  description: "the auxiliary depth head: the network also predicts the renderer's depth scan (16 bins) of each clip's last frame (train.depth_weight 1), and flies from frames alone"
  set: [preprocess.depth_bins=16, train.depth_weight=1.0]
- name: photometric_sensor
  description: "photometric augmentation of half the training clips matched to the realism suite's sensor: noise up to 8 grey levels, gain and tone within the sensor's drift, a 3x3 blur on 3 clips in 10"
  set: [train.photometric.prob=0.5, train.photometric.noise_std=8.0, train.photometric.brightness=0.1, "train.photometric.contrast=[0.8,1.25]", "train.photometric.gamma=[0.8,1.25]", train.photometric.blur_prob=0.3]
- name: dagger4_photometric
  description: "the two best single levers together: dagger4's 4 DAgger rounds of 2 epochs with photometric_sensor's augmentation of half the training clips (noise up to 8 grey levels, gain and tone within the sensor's drift, a 3x3 blur on 3 clips in 10)"
  set: [dagger.rounds=4, dagger.epochs=2, train.photometric.prob=0.5, train.photometric.noise_std=8.0, train.photometric.brightness=0.1, "train.photometric.contrast=[0.8,1.25]", "train.photometric.gamma=[0.8,1.25]", train.photometric.blur_prob=0.3]
