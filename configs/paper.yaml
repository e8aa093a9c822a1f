# The paper's scale (Park & Oh): two hours of demonstrations at 15 fps, i.e. 108,000
# frames, split 7:3 into train and test by episode. Fields not set here keep the
# built-in defaults (see configs/quick.yaml or `avoid config`).
# Run: avoid pipeline --config configs/paper.yaml   (hours on 2 CPU cores; use --device cuda where there is one)
run_dir: runs/paper
gen_world:
  train_count: 20
  test_count: 100
record:
  episodes: 250          # ~430 frames each in the 60 m train arenas: ~108,000 frames
  workers: 2
preprocess:
  test_fraction: 0.3
train:
  epochs: 20
  batch_size: 128
dagger:
  rounds: 4
  episodes: 100
  epochs: 4
