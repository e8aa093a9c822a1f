# make demo's recipe: the quick config (quick.yaml, the built-in defaults) with the lever chosen for
# time on the standard suite's validation seeds, ablations/speed.yaml's 'lean' (its table:
# docs/ablation-speed.md). bc and noise train 2 epochs instead of 4, and each DAgger round records 16
# episodes instead of 24. The rule: the fastest lever whose validation success lies inside the noise
# of the best lever's. tests/test_config.py keeps this file equal to that lever's overrides.
# The shipped default (models/quick_dagger4.pt, default.yaml) and the ablation files keep quick.yaml's
# recipe: their rows were scored under it.
base: quick.yaml
train:
  epochs: 2
dagger:
  episodes: 16
