# ablations/speed.yaml's levers, each flown with the AVX2 kernels (oneDNN capped at AVX2, ATen's AVX2
# dispatch: what an AVX2-only processor such as AMD Zen 2 or Zen 3 runs; on such a processor training's bits
# are the same as here). Training's bits follow the instruction set its kernels use, so a recipe chosen on one
# kind can fly worse on the other; make demo's recipe must hold on both. Run: make ablation-speed-avx2
# (it sets ONEDNN_MAX_CPU_ISA=AVX2 ATEN_CPU_CAPABILITY=avx2; 'kernels' refuses to score a lever with any other).
# The rule (configs/demo.yaml): the fastest lever inside the noise of the best on both files' tables.
# Format avoid.ablation v1 (avoidcli/experiments/ablation.py).
format: avoid.ablation
version: 1
config: configs/quick.yaml
suite: suites/standard.yaml
split: validation
runs_dir: runs/ablation-speed-avx2
record: ablations/speed-avx2.record.json
baseline: quick
kernels: AVX2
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
