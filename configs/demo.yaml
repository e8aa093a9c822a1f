# make demo's recipe: the quick config (quick.yaml, the built-in defaults) with the lever chosen for
# time on the standard suite's validation seeds, ablations/speed.yaml's 'leaner' (its tables:
# docs/ablation-speed.md with AVX-512 kernels, docs/ablation-speed-avx2.md with AVX2 kernels). bc and
# noise train 2 epochs instead of 4 on 24 demonstration episodes instead of 32, and each DAgger round
# records 16 episodes instead of 24. The rule: the fastest lever whose validation success lies inside
# the noise of the best lever's on both tables (training's bits follow the kernels, so a lever must hold
# on either kind of processor). tests/test_config.py keeps this file equal to that lever's overrides.
# The shipped default (models/quick_dagger4.pt, default.yaml) and the ablation files keep quick.yaml's
# recipe: their rows were scored under it.
base: quick.yaml
record:
  episodes: 24
train:
  epochs: 2
dagger:
  episodes: 16
