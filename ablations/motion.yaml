# The levers of issue 44 (see the motion): the student crosses 2/20 of moving_fast and 15/20 of
# speed_4mps and fog where its teacher crosses 20/20, its crashes in view and avoidable 20 ticks
# before, not 5: late decisions, from 8 frames of 32x32 that move a few tenths of a pixel a frame.
# Each lever is a whole quick pipeline against the shipped default's recipe (dagger4: the quick
# config with 4 DAgger rounds of 2 epochs), each final network scored on the validation seeds of
# both suites at once (suites/harder.yaml). Format avoid.ablation v1
# (avoidcli/experiments/ablation.py). Run: make ablation-motion.
format: avoid.ablation
version: 1
config: configs/quick.yaml
suite: suites/harder.yaml
split: validation
runs_dir: runs/ablation-motion
record: ablations/motion.record.json
baseline: dagger4
# the families the student is furthest behind its teacher on: pooled in a column of their own, and
# each lever's crash forensics on each in docs/ablation-motion-families.md
focus: [moving_fast, speed_4mps, fog]
levers:
- name: dagger4
  description: "the shipped default's recipe (models/quick_dagger4.pt): the quick config with 4 DAgger rounds of 2 epochs"
  set: [dagger.rounds=4, dagger.epochs=2]
- name: motion_lags
  description: "frame differences: the 3D-CNN also reads each frame minus the one 2 and 4 frames before (model.motion_lags), so an obstacle crossing at 1-1.5 m/s moves whole pixels, not tenths"
  set: [dagger.rounds=4, dagger.epochs=2, "model.motion_lags=[2,4]"]
- name: stride3
  description: "a longer time span: clips of 22 frames read every third (model.frame_stride 3), 8 frames over 1.4 s where today's cover 0.5 s, the decision still at 15 Hz"
  set: [dagger.rounds=4, dagger.epochs=2, preprocess.clip_length=22, model.frame_stride=3]
- name: stride3_motion
  description: "both: the differences at lags 1 and 3 taken at the full rate, then the 22-frame clip read every third frame"
  set: [dagger.rounds=4, dagger.epochs=2, preprocess.clip_length=22, model.frame_stride=3, "model.motion_lags=[1,3]"]
- name: keyframes
  description: "key frames: the frames within 4 ticks of a change of the teacher's command weigh 3 in the loss (preprocess.switch_weight), so a network with history learns when to turn rather than to copy its last command"
  set: [dagger.rounds=4, dagger.epochs=2, preprocess.switch_weight=3.0]
- name: privileged_flow
  description: "the diagnostic, never shipped: beside each frame the true sideways image motion of every pixel from the simulator's state (sim.privileged_flow), 32x64 inputs: the bound of what a network that perceived motion perfectly could fly"
  set: [dagger.rounds=4, dagger.epochs=2, sim.privileged_flow=true, "preprocess.image_size=[32,64]"]
- name: privileged_moving
  description: "the diagnostic among moving obstacles: the privileged flow beside each frame, and three tenths of the training arenas' obstacles moving across the corridor at 0.3-1.5 m/s (the teacher plans against where they will be): with static arenas a network never meets a moving obstacle in training, whatever it sees"
  set: [dagger.rounds=4, dagger.epochs=2, sim.privileged_flow=true, "preprocess.image_size=[32,64]", gen_world.train.moving_share=0.3, "gen_world.train.moving_speed_mps=[0.3,1.5]"]
- name: motion_lags_moving
  description: "frame differences at lags 2 and 4, and three tenths of the training arenas' obstacles moving across the corridor at 0.3-1.5 m/s: motion to see, and motion to learn from"
  set: [dagger.rounds=4, dagger.epochs=2, "model.motion_lags=[2,4]", gen_world.train.moving_share=0.3, "gen_world.train.moving_speed_mps=[0.3,1.5]"]
- name: dagger4_moving
  description: "the default's recipe with three tenths of the training arenas' obstacles moving across the corridor at 0.3-1.5 m/s, its images as today's: what training among moving obstacles gives without a motion input"
  set: [dagger.rounds=4, dagger.epochs=2, gen_world.train.moving_share=0.3, "gen_world.train.moving_speed_mps=[0.3,1.5]"]
- name: motion_head
  description: "a motion head: the network also predicts, per 16 image regions, how fast the nearest surface there moves sideways in the image (the simulator's flow scan of each clip's last frame, record.flow_scan, train.flow_weight 1), the cue of a crossing obstacle, and flies from frames alone"
  set: [dagger.rounds=4, dagger.epochs=2, record.flow_scan=true, preprocess.flow_bins=16, train.flow_weight=1.0]
- name: gru_long
  description: "a recurrent policy: a 2D-CNN encodes each of 22 frames (1.4 s at 15 Hz, model.kind cnn_gru), a GRU runs over them, the command from its last state"
  set: [dagger.rounds=4, dagger.epochs=2, model.kind=cnn_gru, preprocess.clip_length=22]
- name: gru_harder
  description: "gru_long trained and corrected under the harder simulators: half the episodes of the demonstrations and the DAgger rounds each flown under one of the realism suite's sim families (latency 1-3 ticks, 3 and 4 m/s, fog, noise, blur, drops; record.sim_mix), and since issue 45 also its quadrotor families (the body at 2 and 4 m/s, in wind and gusts)"
  set: [dagger.rounds=4, dagger.epochs=2, model.kind=cnn_gru, preprocess.clip_length=22, record.sim_mix=suites/realism.yaml, record.sim_mix_share=0.5]
- name: keyframes_motion_lags
  description: "the two nearest the default combined: key frames weighing 3 (preprocess.switch_weight) and frame differences at lags 2 and 4 (model.motion_lags)"
  set: [dagger.rounds=4, dagger.epochs=2, preprocess.switch_weight=3.0, "model.motion_lags=[2,4]"]
- name: image64
  description: "more pixels: 64x64 frames instead of 32x32, an obstacle 20 ticks away spans 2-4 pixels instead of 1-2"
  set: [dagger.rounds=4, dagger.epochs=2, "preprocess.image_size=[64,64]"]
