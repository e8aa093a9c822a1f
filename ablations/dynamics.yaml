# The levers of issue 45 (a drone with a body): the default's recipe (dagger4: the quick config with 4
# DAgger rounds of 2 epochs) flies the kinematic drone in training, and the realism suite's dynamics
# families (the quadrotor at 2 and 4 m/s, in a steady and a gusting crosswind) fly it with a body whose
# camera tilts. Each lever is a whole quick pipeline, its final network scored on the validation seeds
# of both suites at once (suites/harder.yaml), the dynamics families' crash forensics beside.
# Format avoid.ablation v1 (avoidcli/experiments/ablation.py). Run: make ablation-dynamics.
format: avoid.ablation
version: 1
config: configs/quick.yaml
suite: suites/harder.yaml
split: validation
runs_dir: runs/ablation-dynamics
record: ablations/dynamics.record.json
baseline: dagger4
focus: [dynamics, dynamics_4mps, wind, wind_gusts]
levers:
- name: dagger4
  description: "the shipped default's recipe (models/quick_dagger4.pt): the quick config with 4 DAgger rounds of 2 epochs"
  set: [dagger.rounds=4, dagger.epochs=2]
- name: dagger4_quadrotor_mix
  description: "trained and corrected under dynamics: half the episodes of the demonstrations and of every DAgger round flown by the quadrotor under one of the dynamics families' settings (record.sim_mix over suites/realism.yaml, sim_mix_families), the teacher planning through the closed loop"
  set: [dagger.rounds=4, dagger.epochs=2, record.sim_mix=suites/realism.yaml, "record.sim_mix_families=[dynamics,dynamics_4mps,wind,wind_gusts]", record.sim_mix_share=0.5]
- name: dagger4_quadrotor
  description: "every episode of the demonstrations and of every DAgger round flown by the quadrotor at 2 m/s in still air (sim.dynamics quadrotor for the whole pipeline, so its suite flights fly the quadrotor too)"
  set: [dagger.rounds=4, dagger.epochs=2, sim.dynamics=quadrotor]
