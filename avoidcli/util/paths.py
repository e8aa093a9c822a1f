"""Every file and folder name of a run, in one place.

A run folder (``run_dir`` in the config) holds one sub-folder per stage::

    runs/quick/
      worlds/        gen-world: <name>.yaml + <name>.png, manifest.json
      demos/         record:    episode_00000.npz ..., manifest.json
      clips/         preprocess: frames.npy, index.npz, meta.json
      train/         train:     checkpoint.pt, metrics.jsonl, curves.png, manifest.json
      eval/          eval:      summary.json, results.jsonl, trajectories.npz, trajectories*.png
      baselines/     pipeline:  the baselines' flights, one JSON each, reused by every eval
      run-manifest.json         the content hash of every file above (avoid manifest)
"""

from pathlib import Path

WORLDS_DIR = "worlds"
DEMOS_DIR = "demos"
CLIPS_DIR = "clips"
TRAIN_DIR = "train"
EVAL_DIR = "eval"
BASELINES_DIR = "baselines"  # pipeline: the baselines' flights, reused by every variant's eval

STUDIES_DIR = "studies"  # avoid study: <run_dir>/studies/<name>/
KEPT_DIR = "checkpoints"  # train.keep_checkpoints: a copy of each evaluation's checkpoint

MANIFEST = "manifest.json"
CHECKPOINT = "checkpoint.pt"  # train
METRICS = "metrics.jsonl"
CURVES = "curves.png"
TENSORBOARD_DIR = "tensorboard"  # train.tensorboard: the metrics lines as TensorBoard event files
SUMMARY = "summary.json"  # eval
RESULTS = "results.jsonl"
TRAJECTORIES = "trajectories.npz"
TRAJECTORIES_PNG = "trajectories.png"
REPORT_JSON = "report.json"  # pipeline
REPORT_MD = "report.md"
STUDY_JSON = "study.json"  # avoid study
STUDY_PNG = "study.png"
RESOLVED_CONFIG = "config.yaml"
CRASHES = "crashes/crashes.json"  # eval: crash forensics (avoidcli/flights/forensics.py)
SUITE_JSON = "suite.json"  # avoid suite: the leaderboard
SUITE_MD = "suite.md"
SUITE_WORLDS_CACHE = "runs/suite-worlds"  # avoid suite: generated families, by recipe hash, and their baselines

CLIP_FRAMES = "frames.npy"
CLIP_INDEX = "index.npz"
CLIP_META = "meta.json"

#: The worlds shipped in the repository (train arenas and the three canonical test maps).
REPO_WORLDS = Path(__file__).resolve().parents[2] / "worlds"  # avoidcli/util/paths.py -> the repository


def episode_file(index: int) -> str:
    return f"episode_{index:05d}.npz"


def stage_dir(run_dir: str | Path, stage: str) -> Path:
    return Path(run_dir) / stage
