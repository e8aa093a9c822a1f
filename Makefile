# avoid: the README's two commands are `make demo` and `make test`.
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
AVOID   := $(BIN)/avoid
CONFIG  ?= configs/quick.yaml
RUN_DIR ?= runs/quick

.PHONY: lint docs-check compat-gym029 compat-imitation compat-lerobot setup demo demo-docs paper paper-studies human stages test fuzz repro bench bench-docs worlds example-keys clean suite ablation robustness-docs machines

# Everything from nothing: a virtual environment with the exact versions CI uses.
$(VENV)/.installed: pyproject.toml constraints.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade "pip>=24"
	$(BIN)/pip install --quiet -c constraints.txt -e ".[test]"
	touch $@

setup: $(VENV)/.installed

# The main job on the quick config: gen-world, then plain behaviour cloning and each remedy
# (noise injection, DAgger rounds), every stage reading and writing files under $(RUN_DIR),
# ending with the eval table. Progress bars go to stderr.
demo: setup
	$(AVOID) pipeline --config $(CONFIG) --set run_dir=$(RUN_DIR)

# Targets that write generated docs refuse a tree with uncommitted changes: a block names the commit of
# the code that wrote it. ALLOW_DIRTY=1 make ... writes anyway, and the block says it came from a modified tree.
CLEAN_TREE = @[ -n "$(ALLOW_DIRTY)" ] || git diff --quiet HEAD -- . ':(exclude)*.md' || { echo "make $@: the tree has uncommitted \
changes (git status); commit them first, or ALLOW_DIRTY=1 make $@ to write blocks marked as from a modified tree" >&2; exit 1; }

# The README's demo block (between its markers) from the run's report, and its picture of the final
# network's flights: nothing typed by hand.
demo-docs: setup
	$(CLEAN_TREE)
	$(AVOID) results report $(RUN_DIR) --block demo --into README.md
	cp "$$(dirname $(call FINAL,$(RUN_DIR)))/../eval/trajectories.png" docs/images/quick_trajectories.png

# Every generated block of the docs against git: a block whose run predates a change to the code its
# numbers depend on must carry the mark 'From an older commit' (avoid docs-check --mark writes it).
DOCS := README.md $(wildcard docs/*.md)
docs-check: setup
	$(AVOID) docs-check $(DOCS)

# The paper's experiment at its own scale (108,000 frames; about an hour on 2 cores), then its final
# network shipped to models/ (avoid ship) and docs/RESULTS.md from its outputs (see docs/RESULTS.md for
# each table's command).
PAPER_DIR ?= runs/paper
paper: setup
	$(AVOID) pipeline --config configs/paper.yaml --set run_dir=$(PAPER_DIR)
	$(MAKE) paper-studies

paper-studies: setup
	$(CLEAN_TREE)
	for s in density appearance checkpoints split models data; do \
	  $(AVOID) study $$s --config configs/paper.yaml --run $(PAPER_DIR) --no-progress || exit 1; done
	$(AVOID) suite --from-run $(PAPER_DIR) --checkpoint $(SUITE_CHECKPOINT) --label quick_noswitch --out $(PAPER_DIR)/suite-test --no-progress
	$(AVOID) ship $$($(BIN)/python -c "import pathlib, avoidcli.experiments.studies as s; print(s.final_checkpoint(pathlib.Path('$(PAPER_DIR)'))[1])") --to models/paper_3dcnn.pt
	$(AVOID) results page --run $(PAPER_DIR) --out docs/RESULTS.md

# The human path (configs/human.yaml): the person's stand-in, the gated human-like pilot, flies
# every demonstration in real time as keystroke files that record replays (each file marked
# synthetic): plain behaviour cloning from its flights, then DART noise while it flies, then
# HG-DAgger rounds where the network flies and it takes over. report.md gives each round's
# success beside what it cost the person (minutes watched, ticks at the keys, takeovers).
HUMAN_DIR ?= runs/human
human: setup
	$(CLEAN_TREE)
	$(AVOID) pipeline --config configs/human.yaml --set run_dir=$(HUMAN_DIR)
	$(AVOID) results report $(HUMAN_DIR) --block human --into docs/HUMAN.md

# How much a run moves with the kernels: make demo's run (A) beside the same config run with the
# kernels limited to another instruction set (B: SSE4.1, as another processor gives other kernels),
# compared stage by stage (avoid manifest), and both final networks flown on the same MAPS fresh maps
# (gen-world seed MAPS_SEED: reporting seeds, never chosen on); then the README's machines block.
# Run make demo first. About 15 minutes on 2 cores.
OTHER_KERNELS ?= ONEDNN_MAX_CPU_ISA=SSE41 ATEN_CPU_CAPABILITY=default
MAPS ?= 100
MAPS_SEED ?= 7000
FINAL = $$($(BIN)/python -c "import pathlib, avoidcli.experiments.studies as s; print(s.final_checkpoint(pathlib.Path('$(1)'))[1])")
machines: setup
	$(CLEAN_TREE)
	env $(OTHER_KERNELS) $(AVOID) pipeline --config $(CONFIG) --set run_dir=$(RUN_DIR)-kernels --no-progress
	$(AVOID) gen-world --kind test --count $(MAPS) --seed $(MAPS_SEED) --prefix maps --out $(RUN_DIR)-maps/worlds --no-progress
	$(AVOID) eval --checkpoint $(call FINAL,$(RUN_DIR)) --worlds $(RUN_DIR)-maps/worlds --no-canonical --set eval.world_kind=any \
	  --set eval.baselines=false --set eval.offline=false --set run_dir=$(RUN_DIR)-maps/a --no-progress
	env $(OTHER_KERNELS) $(AVOID) eval --checkpoint $(call FINAL,$(RUN_DIR)-kernels) --worlds $(RUN_DIR)-maps/worlds --no-canonical \
	  --set eval.world_kind=any --set eval.baselines=false --set eval.offline=false \
	  --set run_dir=$(RUN_DIR)-maps/b --no-progress
	$(AVOID) results machines $(RUN_DIR) $(RUN_DIR)-kernels --flights $(RUN_DIR)-maps/a/eval \
	  --flights $(RUN_DIR)-maps/b/eval --into README.md

# The same stages one at a time (plain behaviour cloning), as the README shows them.
stages: setup
	$(AVOID) gen-world  --config $(CONFIG) --set run_dir=$(RUN_DIR)
	$(AVOID) record     --config $(CONFIG) --set run_dir=$(RUN_DIR)
	$(AVOID) preprocess --config $(CONFIG) --set run_dir=$(RUN_DIR)
	$(AVOID) train      --config $(CONFIG) --set run_dir=$(RUN_DIR)
	$(AVOID) eval       --config $(CONFIG) --set run_dir=$(RUN_DIR)

# The habits of a maintained project: lint and format checked (ruff, configured in pyproject.toml), then the tests.
lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/python -m pytest

# The environment on the gymnasium that imitation 1.0 pins (0.29.1), beside the 1.x that CI installs:
# that gymnasium goes into its own folder, put first on the path; then the environment's tests.
GYM_COMPAT ?= 0.29.1
compat-gym029: setup
	$(BIN)/pip install --quiet --no-deps --target $(VENV)/gymnasium-$(GYM_COMPAT) gymnasium==$(GYM_COMPAT)
	PYTHONPATH=$(VENV)/gymnasium-$(GYM_COMPAT) $(BIN)/python -c "import gymnasium as g; assert g.__version__ == '$(GYM_COMPAT)', g.__version__"
	PYTHONPATH=$(VENV)/gymnasium-$(GYM_COMPAT) $(BIN)/python -m pytest -q -rs tests/test_sim.py

# imitation 1.0.1 (BC and DAgger) on avoid's environment, with the scripted pilot as the expert, in the
# environment imitation needs (gymnasium 0.29.1, Stable-Baselines3 2.2.1: examples/imitation-constraints.txt),
# beside avoid's own; then examples/imitation_bc_dagger.py flies both networks on the quick run's unseen maps.
IMITATION_VENV ?= .venv-imitation
IMITATION_ARGS ?= --arenas 16 --dagger-steps 6000 --maps 20
$(IMITATION_VENV)/.installed: pyproject.toml examples/imitation-constraints.txt
	$(PY) -m venv $(IMITATION_VENV)
	$(IMITATION_VENV)/bin/pip install --quiet --upgrade "pip>=24"
	$(IMITATION_VENV)/bin/pip install --quiet -c examples/imitation-constraints.txt torch gymnasium imitation \
	  stable-baselines3 typer pybullet opencv-python-headless pyyaml rich tqdm matplotlib
	$(IMITATION_VENV)/bin/pip install --quiet --no-deps -e .
	touch $@

compat-imitation: $(IMITATION_VENV)/.installed
	$(IMITATION_VENV)/bin/python examples/imitation_bc_dagger.py $(IMITATION_ARGS)

# LeRobot's dataset writer and reader (avoid export --format lerobot) in the environment LeRobot needs:
# lerobot 0.4.4, the last release for Python 3.11, pins torch < 2.11, whose only Linux build on PyPI
# is CUDA's (about 4 GB of downloads with its nvidia libraries; it runs on CPU). Then the export's test.
LEROBOT_VENV ?= .venv-lerobot
$(LEROBOT_VENV)/.installed: pyproject.toml examples/lerobot-constraints.txt
	$(PY) -m venv $(LEROBOT_VENV)
	$(LEROBOT_VENV)/bin/pip install --quiet --upgrade "pip>=24"
	$(LEROBOT_VENV)/bin/pip install --quiet -c examples/lerobot-constraints.txt lerobot torch torchvision \
	  gymnasium typer pybullet opencv-python-headless pyyaml rich tqdm matplotlib pytest hypothesis
	$(LEROBOT_VENV)/bin/pip install --quiet --no-deps -e .
	touch $@

compat-lerobot: $(LEROBOT_VENV)/.installed
	$(LEROBOT_VENV)/bin/python -m pytest -q -rs -W "ignore:Conversion of an array with ndim:DeprecationWarning" tests/test_lerobot.py

# The robustness benchmark (suites/standard.yaml) on the shipped checkpoint, beside the scripted
# pilot and always-straight: the leaderboard in runs/suite/standard-test/suite.md. Test seeds:
# reporting only. SPLIT=validation for choosing anything.
SUITE_CHECKPOINT ?= models/quick_density_dagger4.pt
SPLIT ?= test
suite: setup
	$(AVOID) suite --checkpoint $(SUITE_CHECKPOINT) --split $(SPLIT)

# Every training lever of ablations/quick.yaml as a whole quick pipeline (about 9 minutes
# each on 2 cores; finished runs are kept and not run again), each scored on the suite's
# validation seeds; then docs/ABLATION.md from those runs' files.
ablation: setup
	$(CLEAN_TREE)
	$(AVOID) ablation ablations/quick.yaml --out docs/ABLATION.md
	$(AVOID) results ablation docs/ABLATION.md --into README.md --into docs/RESULTS.md

# The robustness block of README.md and docs/RESULTS.md (between their markers), from the test
# suite's report in runs/suite/standard-test (the README names the command that made it) and
# docs/ABLATION.md; nothing in it is typed by hand.
robustness-docs: setup
	$(CLEAN_TREE)
	$(AVOID) results robustness runs/suite/standard-test --into README.md --into docs/RESULTS.md

# The fuzz tests of make test with many more inputs (FUZZ_EXAMPLES per loader) from a fresh
# random seed; prints per loader the inputs tried, loaded, refused and failures found.
FUZZ_EXAMPLES ?= 3000
fuzz: setup
	AVOID_FUZZ_PROFILE=fuzz AVOID_FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) $(BIN)/python -m pytest -m fuzz -q -p no:cacheprovider

# Reproducibility: the tiny pipeline twice (1 and then 2 workers, two folders), compared artifact
# by artifact with 'avoid manifest --compare'; then one flipped byte per artifact kind must be
# caught and named (tests/repro.py). About a minute; .ci/run runs it after make test.
repro: setup
	$(BIN)/python tests/repro.py

bench: setup
	$(BIN)/python benchmarks/run_all.py

# The README's benchmark table (between its bench markers) from the last make bench's JSON file.
bench-docs: setup
	$(CLEAN_TREE)
	$(BIN)/python benchmarks/bench_docs.py bench-results/bench.json README.md

# The worlds shipped in worlds/: three training arenas and the three canonical test maps.
# The shipped arenas keep the plain recipe of the paper (fixed greys, density 2; the keystroke
# examples were flown in them), not the randomised arenas the pipeline now trains in.
PLAIN_ARENA := --set gen_world.train.obstacle_grey=[0.05,0.35] --set gen_world.train.wall_grey=0.8 \
  --set gen_world.train.ground_grey=0.55 --set gen_world.train.texture_prob=0 --set gen_world.train.wall_texture_prob=0 \
  --set gen_world.train.light_random=false --set gen_world.train.obstacle_density=2 --set gen_world.train.obstacle_density_max=0
worlds: setup
	$(AVOID) gen-world --kind train --count 3 --seed 100 --prefix train_arena --out worlds --no-progress $(PLAIN_ARENA)
	$(AVOID) gen-world --kind test  --count 3 --seed 200 --prefix canonical   --out worlds --no-progress

# The example keystroke file: a scripted flight (no start jitter) of worlds/train_arena_000,
# turned into key presses and releases.
example-keys: setup
	$(AVOID) record --worlds worlds/train_arena_000.yaml --out runs/example-keys --no-progress \
	  --set record.episodes=1 --set record.start_jitter_y_m=0 --set record.start_jitter_heading_deg=0
	$(AVOID) keys-from-episode runs/example-keys/episode_00000.npz --out examples/keys/train_arena_000.keys

clean:
	rm -rf runs bench-results
