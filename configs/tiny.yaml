# The tiny config: the whole pipeline (bc, noise, one DAgger round) at the smallest useful size,
# for reproducibility runs (make repro runs it twice and compares the run manifests) and
# smoke tests. The numbers it gives mean nothing; only that two runs give the same bytes.
# Fields not set here keep the built-in defaults (see configs/quick.yaml or `avoid config`).
run_dir: runs/tiny
gen_world:
  train_count: 2
  test_count: 2
  train: {length_m: 20.0, width_m: 8.0}
  test: {length_m: 30.0, width_m: 8.0}
sim:
  camera: {width: 32, height: 32}
record:
  episodes: 3
preprocess:
  clip_length: 4
  image_size: [16, 16]
train:
  epochs: 1
  batch_size: 32
  eval_every: 5
  threads: 1             # the same thread count on every machine: the same floating-point sums
  keep_checkpoints: true
eval:
  canonical: true
  batch_size: 4
  threads: 1
dagger:
  rounds: 1
  episodes: 2
  epochs: 1
