# The paper's scale (Park & Oh): two hours of demonstrations at 15 fps, i.e. 108,000
# frames, split 7:3 into train and test by episode, the paper's 3D-CNN, then closed loop on
# the three canonical maps and 100 freshly generated unseen test maps (report.md states each
# stage's time; docs/getting-started.md has the last run's).
# Fields not set here keep the built-in defaults (see configs/quick.yaml or `avoid config`).
# Run: make paper   (or: avoid pipeline --config configs/paper.yaml; --set train.device=cuda on a GPU)
run_dir: runs/paper
gen_world:
  train_count: 20
  test_count: 100
record:
  episodes: 250          # ~430 frames each in the 60 m train arenas: ~108,000 frames
  workers: 2
preprocess:
  test_fraction: 0.3     # the paper's 7:3
train:
  epochs: 8
  lr_schedule: constant # the paper's Adam at a fixed lr (the quick default became cosine)
  batch_size: 128
  keep_checkpoints: true # offline accuracy against closed-loop success, per checkpoint (docs/RESULTS.md)
dagger:
  rounds: 3
  episodes: 80
  epochs: 3
