"""Small real inputs for the benchmarks: worlds, demonstrations, clips and a checkpoint."""

from __future__ import annotations

from pathlib import Path

from avoidcli.config import Config, apply_overrides, from_dict
from avoidcli.stages import gen_world, preprocess, record, train


def bench_config(run_dir: Path, *overrides: str) -> Config:
    return from_dict(Config, apply_overrides({}, [f"run_dir={run_dir}", *overrides]), "bench config")


def demos(tmp: Path, episodes: int) -> Config:
    """``episodes`` scripted episodes of two default train arenas in ``tmp/demos``; returns the config."""
    cfg = bench_config(tmp, f"record.episodes={episodes}")
    gen_world.run(cfg, tmp / "worlds", kinds=("train",), count=2, progress=False)
    record.run(cfg, tmp / "worlds", tmp / "demos", progress=False)
    return cfg


def clip_data(tmp: Path, episodes: int) -> tuple[Config, Path]:
    """``demos`` preprocessed into ``tmp/clips``; returns the config and the clips folder."""
    cfg = demos(tmp, episodes)
    preprocess.run(cfg, [tmp / "demos"], tmp / "clips", progress=False)
    return cfg, tmp / "clips"


def checkpoint(tmp: Path, steps: int = 20) -> Path:
    """A briefly trained default-size network (default clip length and image size)."""
    cfg = bench_config(
        tmp,
        "record.episodes=4",
        "gen_world.train_count=2",
        "gen_world.test_count=0",
        "train.epochs=1",
        "train.eval_every=1000",
    )
    gen_world.run(cfg, tmp / "worlds", kinds=("train",), progress=False)
    record.run(cfg, tmp / "worlds", tmp / "demos", progress=False)
    preprocess.run(cfg, [tmp / "demos"], tmp / "clips", progress=False)
    train.run(cfg, tmp / "clips", tmp / "train", progress=False, max_steps=steps)
    return tmp / "train" / "checkpoint.pt"
