# The paper's scale (Park & Oh): two hours of demonstrations at 15 fps, i.e. 108,000
# frames, split 7:3 into train and test by episode, the paper's 3D-CNN, then closed loop on
# the three canonical maps and 100 freshly generated unseen test maps (report.md states each
# stage's time; docs/getting-started.md has the last run's). Sized for the 15 minutes of issue 46:
# every stage but training runs near its bound, so the epochs are what is left to cut.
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
  epochs: 2              # offline test accuracy is flat after about 1.6 epochs of 75,000 clips; the
                         # quick scale's speed ablation (validation seeds) scored fewer epochs no worse
  batch_size: 128
  precision: auto        # bf16 where it trains right and fast (AMX, CUDA), fp32 elsewhere (train.precision)
  keep_checkpoints: true # offline accuracy against closed-loop success, per checkpoint (docs/RESULTS.md)
dagger:
  rounds: 2              # each round warm-starts from the last and adds 80 episodes
  episodes: 80
  epochs: 1
