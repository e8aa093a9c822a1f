# The quick recipe's levers of issue 46 (the quick pipeline near its limit): make demo's recipe as it is
# against recipes that do less work, each a whole quick pipeline, its final network scored on the
# validation seeds of the standard suite. Training is about half of the pipeline's time (the pipeline
# report's stage times), so the levers cut training first. Each lever's pipeline time is in its
# runs/ablation-speed/<lever>/report.json (elapsed_s), on the processor that ran it.
# The rule: make demo takes the fastest lever whose validation success lies inside the noise of the best
# lever's, here and in ablations/speed-avx2.yaml's table (the same levers with AVX2 kernels; configs/demo.yaml:
# leaner). Format avoid.ablation v1 (avoidcli/experiments/ablation.py). Run: make ablation-speed.
format: avoid.ablation
version: 1
config: configs/quick.yaml
suite: suites/standard.yaml
split: validation
runs_dir: runs/ablation-speed
record: ablations/speed.record.json
baseline: quick
levers:
- name: quick
  description: "configs/quick.yaml's recipe (make demo's until lean was chosen): bc and noise train 4 epochs, 2 DAgger rounds of 24 episodes and 1 epoch"
  set: []
- name: epochs2
  description: bc and noise train 2 epochs instead of 4 (the DAgger rounds as they are, each warm-started from the one before)
  set: [train.epochs=2]
- name: lean
  description: "epochs2, and DAgger rounds of 16 episodes instead of 24"
  set: [train.epochs=2, dagger.episodes=16]
- name: epochs3
  description: bc and noise train 3 epochs instead of 4 (between the recipe and epochs2)
  set: [train.epochs=3]
- name: leaner
  description: "lean, and 24 demonstration episodes for bc and noise instead of 32"
  set: [train.epochs=2, dagger.episodes=16, record.episodes=24]
