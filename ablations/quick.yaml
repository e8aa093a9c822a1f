# The training levers of the robustness issue, each a whole quick pipeline, each final network
# scored on the validation seeds of the standard suite. Format avoid.ablation v1
# (avoidcli/experiments/ablation.py). Run: make ablation (or avoid ablation ablations/quick.yaml).
# The levers before no_switch were run with the teacher's hysteresis of then (pilot.weight_switch
# 0.15, the default until no_switch was chosen): each names it, so each row reruns as it was run.
format: avoid.ablation
version: 1
config: ablations/quick-base.yaml   # the quick config the levers were run on (before no_switch_density became the default)
suite: suites/standard.yaml
split: validation
runs_dir: runs/ablation
record: ablations/quick.record.json
baseline: today
levers:
- name: today
  description: the quick recipe before the levers (6 arenas, fixed looks, density 2)
  set: [pilot.weight_switch=0.15]
- name: arenas
  description: 24 training arenas instead of 6, nothing else
  set: [pilot.weight_switch=0.15, gen_world.train_count=24]
- name: appearance
  description: 24 arenas, each with its own greys (obstacles 0-0.85, walls 0.3-1, ground 0.2-0.85), textures (30%) and light direction
  set: [pilot.weight_switch=0.15, gen_world.train_count=24, "gen_world.train.obstacle_grey=[0.0,0.85]", "gen_world.train.wall_grey=[0.3,1.0]",
        "gen_world.train.ground_grey=[0.2,0.85]", gen_world.train.texture_prob=0.3,
        gen_world.train.wall_texture_prob=0.3, gen_world.train.light_random=true]
- name: density
  description: 24 arenas, each with its own density, 1.5-3.5 obstacles per 100 m^2
  set: [pilot.weight_switch=0.15, gen_world.train_count=24, gen_world.train.obstacle_density=1.5, gen_world.train.obstacle_density_max=3.5]
- name: photometric
  description: photometric augmentation of half the training clips
  set: [pilot.weight_switch=0.15, train.photometric.prob=0.5]
- name: all
  description: appearance, density and photometric together
  set: [pilot.weight_switch=0.15, gen_world.train_count=24, "gen_world.train.obstacle_grey=[0.0,0.85]", "gen_world.train.wall_grey=[0.3,1.0]",
        "gen_world.train.ground_grey=[0.2,0.85]", gen_world.train.texture_prob=0.3,
        gen_world.train.wall_texture_prob=0.3, gen_world.train.light_random=true,
        gen_world.train.obstacle_density=1.5, gen_world.train.obstacle_density_max=3.5, train.photometric.prob=0.5]
- name: dagger_validation
  description: 6 DAgger rounds, each flown on 20 validation corridors; the best round is kept, 2 rounds without gain stop
  set: [pilot.weight_switch=0.15, dagger.rounds=6, dagger.validation_worlds=20, dagger.patience=2]
- name: vote_today_all
  description: today's and the 'all' lever's final networks flying as one (softmax averaged each tick)
  ensemble: [today, all]
- name: depth
  description: an auxiliary head predicts the renderer's depth scan (16 bins) of each clip's last frame (loss weight 1); flies from frames alone
  set: [pilot.weight_switch=0.15, preprocess.depth_bins=16, train.depth_weight=1.0]
- name: depth_appearance
  description: the depth head on the appearance lever's 24 randomised arenas (geometry as the target where the looks vary)
  set: [pilot.weight_switch=0.15, preprocess.depth_bins=16, train.depth_weight=1.0, gen_world.train_count=24, "gen_world.train.obstacle_grey=[0.0,0.85]",
        "gen_world.train.wall_grey=[0.3,1.0]", "gen_world.train.ground_grey=[0.2,0.85]", gen_world.train.texture_prob=0.3,
        gen_world.train.wall_texture_prob=0.3, gen_world.train.light_random=true]
- name: heading
  description: the network also reads the drone's heading (a real drone knows its yaw; the paper's network did not)
  set: [pilot.weight_switch=0.15, preprocess.heading=true, model.heading_input=true]
- name: wide
  description: "twice the widths (convolutions 16-32-64-64, hidden layer 256), capacity as a lever"
  set: [pilot.weight_switch=0.15, "model.channels=[16,32,64,64]", model.hidden=256]
- name: vote_today_all_depth
  description: today's, the 'all' lever's and the depth lever's final networks flying as one
  ensemble: [today, all, depth]
- name: teacher_margin
  description: "a teacher that keeps wider margins (pilot.safe_clearance_m 1.5, weight_clearance 8: mean closest approach 0.56 m against 0.41 m, 19% of ticks at the heading limit against 27%, on 80 validation corridors), so a student a few ticks late still clears"
  set: [pilot.weight_switch=0.15, pilot.safe_clearance_m=1.5, pilot.weight_clearance=8.0]
- name: switch_flown
  description: "the teacher's hysteresis reckoned from the command flown, not its own last label (pilot.switch_from=flown): on the baseline's last DAgger data 28% of labels change, labels the network could not read off its clips"
  set: [pilot.weight_switch=0.15, pilot.switch_from=flown]
- name: no_switch
  description: "a teacher without the switch cost (pilot.weight_switch 0): its label is a function of the state alone, and it flies nearer the axis (3% of ticks at the heading limit against 27%, mean closest approach 0.58 m against 0.41 m, on the validation corridors)"
  set: [pilot.weight_switch=0.0]
- name: seed1
  description: "today's recipe with other seeds for recording, splitting and training (the same arenas and test maps): how far one run's luck moves the result"
  set: [pilot.weight_switch=0.15, record.seed=1, preprocess.seed=1, train.seed=1]
- name: vote_today_seed1
  description: today's recipe and its seed1 run flying as one (a vote of seeds)
  ensemble: [today, seed1]
- name: vote_today_seed1_all
  description: today's, its seed1 run's and the 'all' lever's final networks flying as one
  ensemble: [today, seed1, all]
- name: dropout
  description: "dropout 0.3 on the hidden layer: the final DAgger network fits its training clips to 95% and held-out episodes to 79%"
  set: [pilot.weight_switch=0.15, model.dropout=0.3]
- name: split_90
  description: "train on 90% of the episodes instead of the paper's 70% (preprocess.test_fraction 0.1): the held-out 30% is data the flying network never learns from"
  set: [pilot.weight_switch=0.15, preprocess.test_fraction=0.1]
- name: no_switch_seed1
  description: "the no_switch recipe with other seeds for recording, splitting and training (the same arenas and test maps)"
  set: [pilot.weight_switch=0.0, record.seed=1, preprocess.seed=1, train.seed=1]
- name: vote_no_switch_seeds
  description: the no_switch recipe's two seeds flying as one (a vote of seeds)
  ensemble: [no_switch, no_switch_seed1]
- name: no_switch_dagger_validation
  description: "the no_switch recipe with up to 6 DAgger rounds, each flown on 20 validation corridors; the best round is kept, 2 rounds without gain stop (the forensics: the teacher put 20 ticks before a crash crosses every time, 5 ticks before a quarter of the time: late decisions)"
  set: [pilot.weight_switch=0.0, dagger.rounds=6, dagger.validation_worlds=20, dagger.patience=2]
- name: vote_no_switch_three
  description: the no_switch recipe's two seeds and its longer DAgger flying as one
  ensemble: [no_switch, no_switch_seed1, no_switch_dagger_validation]
- name: no_switch_density
  description: "the no_switch recipe on 24 arenas, each with its own density, 2-4 obstacles per 100 m^2 (never sparser than the test maps, up to the denser_2x family): DAgger rounds fly those arenas too, so the student is corrected where obstacles crowd"
  set: [pilot.weight_switch=0.0, gen_world.train_count=24, gen_world.train.obstacle_density=2.0, gen_world.train.obstacle_density_max=4.0]
- name: no_switch_more_data
  description: "the no_switch recipe with twice the demonstrations (record.episodes 64) and twice the DAgger flights per round (dagger.episodes 48): whether the student's late decisions are a matter of data"
  set: [pilot.weight_switch=0.0, record.episodes=64, dagger.episodes=48]
- name: no_switch_heading
  description: "the no_switch recipe with the drone's heading as an input (the heading lever was run with the old teacher, whose hysteresis the heading could not explain)"
  set: [pilot.weight_switch=0.0, preprocess.heading=true, model.heading_input=true]
- name: no_switch_image48_clip4
  description: "the no_switch recipe on 48x48 frames in clips of 4 (about the same compute as 32x32 in clips of 8): a 0.3 m cylinder 6 m ahead is 2 pixels wide at 32x32 and 3 at 48x48, so the student may see it sooner (the forensics: late decisions)"
  set: [pilot.weight_switch=0.0, "preprocess.image_size=[48,48]", preprocess.clip_length=4]
- name: density_obstacle_grey
  description: "the no_switch_density recipe with obstacle greys drawn over 0-0.6 instead of 0.05-0.35 (its weakest family on the validation seeds: lighter_obstacles, greys 0.45-0.7, 7/10; this range covers 0.45-0.6 of that family's), so that an obstacle is told by its shape and edges, not by being dark"
  set: [pilot.weight_switch=0.0, gen_world.train_count=24, gen_world.train.obstacle_density=2.0, gen_world.train.obstacle_density_max=4.0, "gen_world.train.obstacle_grey=[0.0,0.6]"]
- name: density_dagger_epochs2
  description: "the no_switch_density recipe (the quick default) with 2 training epochs per warm-started DAgger round instead of 3: a third less of the DAgger rounds' training (issue 17's time budget), if the closed loop holds"
  set: [pilot.weight_switch=0.0, gen_world.train_count=24, gen_world.train.obstacle_density=2.0, gen_world.train.obstacle_density_max=4.0, dagger.epochs=2]
- name: density_dagger_epochs1
  description: "the quick default (the no_switch_density recipe with 2 epochs per DAgger round) with 1 training epoch per warm-started DAgger round: half the rounds' training again (issue 17's five minutes), if the closed loop holds; run on the code of issue 17's faster training step and eval"
  set: [pilot.weight_switch=0.0, gen_world.train_count=24, gen_world.train.obstacle_density=2.0, gen_world.train.obstacle_density_max=4.0, dagger.epochs=1]
- name: density_first_conv_fp32
  description: "the quick default (the no_switch_density recipe with 2 epochs per DAgger round) with the first convolution trained in fp32 under bf16 autocast (train.first_conv_fp32): a faster CPU step (issue 17), if the closed loop holds; eval.workers 3 only flies faster"
  set: [pilot.weight_switch=0.0, gen_world.train_count=24, gen_world.train.obstacle_density=2.0, gen_world.train.obstacle_density_max=4.0, dagger.epochs=2, train.first_conv_fp32=true, eval.workers=3]
- name: density_dagger_epochs2_rerun
  description: "the quick default (density_dagger_epochs2) run again on the code of issue 17's faster step and eval, the baseline of density_first_conv_fp32 on the same code (its one-clip DAgger decisions run oneDNN's kernel, so its DAgger data are not byte for byte the earlier run's)"
  set: [pilot.weight_switch=0.0, gen_world.train_count=24, gen_world.train.obstacle_density=2.0, gen_world.train.obstacle_density_max=4.0, dagger.epochs=2, eval.workers=3]
- name: density_first_conv_fp32_rounds3
  description: "density_first_conv_fp32 with 3 DAgger rounds instead of 4 (its network is that run's dagger3, round for round the same: each round's seeds follow from its number): on the validation seeds its dagger3 scored 149/155 and the default's dagger3 139/155 (runs/suite/validation-dagger3), so the faster recipe is run here as a lever of its own"
  set: [pilot.weight_switch=0.0, gen_world.train_count=24, gen_world.train.obstacle_density=2.0, gen_world.train.obstacle_density_max=4.0, dagger.epochs=2, train.first_conv_fp32=true, dagger.rounds=3, eval.workers=3]
