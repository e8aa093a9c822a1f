# The shipped default's recipe (models/quick_dagger4.pt): the quick config with 4 DAgger rounds of
# 2 epochs, chosen on the suites' validation seeds (docs/ablation-realism.md; its baseline row in
# docs/ablation-motion.md). make default-model runs it and ships its final network.
base: quick.yaml
dagger:
  rounds: 4
  epochs: 2
run_dir: runs/default-model
