"""Shared fixtures: tiny configs and worlds built in tmp_path."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

from avoidcli.config import Config, apply_overrides, from_dict

REPO = Path(__file__).resolve().parent.parent


def tiny_config(tmp_path: Path, *overrides: str) -> Config:
    """A config sized for tests: short worlds, small camera, few episodes."""
    base = [
        f"run_dir={tmp_path / 'run'}",
        "gen_world.train_count=2",
        "gen_world.test_count=2",
        "gen_world.train.length_m=20",
        "gen_world.train.width_m=8",
        "gen_world.test.length_m=30",
        "gen_world.test.width_m=8",
        "sim.camera.width=32",
        "sim.camera.height=32",
        "record.episodes=4",
        "preprocess.clip_length=4",
        "preprocess.image_size=[16,16]",
        # in-process: two tiny worlds gain nothing from env processes (tests name workers where they test them)
        "eval.workers=1",
    ]
    return from_dict(Config, apply_overrides({}, base + list(overrides)), "tiny test config")


def set_args(cfg_overrides: list[str]) -> list[str]:
    out = []
    for o in cfg_overrides:
        out += ["--set", o]
    return out


TINY_TRAIN = [
    "train.epochs=1",
    "train.batch_size=32",
    "train.eval_every=5",
    "train.threads=1",
    "eval.canonical=false",
    "eval.batch_size=4",
]


@pytest.fixture(scope="session")
def data(tmp_path_factory):
    """A tiny trained run, shared by the train, eval and dagger tests (none of them changes it):
    worlds, demos, clips and a checkpoint under one folder."""
    from avoidcli.stages import gen_world, preprocess, record, train

    tmp = tmp_path_factory.mktemp("tiny")
    cfg = tiny_config(tmp, *TINY_TRAIN)
    gen_world.run(cfg, tmp / "worlds", progress=False)
    record.run(cfg, tmp / "worlds", tmp / "demos", progress=False)
    preprocess.run(cfg, [tmp / "demos"], tmp / "clips", progress=False)
    train.run(cfg, tmp / "clips", tmp / "train", progress=False)
    return cfg, tmp


@pytest.fixture(scope="session")
def tiny_pipeline(tmp_path_factory):
    """The whole quick pipeline (bc, noise, one DAgger round) on a tiny config, shared by the
    pipeline, studies and results tests: (config, run folder, report)."""
    from avoidcli.experiments import pipeline

    tmp = tmp_path_factory.mktemp("pipeline")
    cfg = tiny_config(
        tmp,
        *TINY_TRAIN,
        "record.episodes=3",
        "dagger.rounds=1",
        "dagger.episodes=2",
        "dagger.epochs=1",
        "gen_world.test_count=2",
        "train.keep_checkpoints=true",
    )
    report = pipeline.run(cfg, progress=False, log=lambda m: None)
    return cfg, tmp / "run", report


@pytest.fixture
def tiny(tmp_path):
    return tiny_config(tmp_path)


# ---------------------------------------------------------------- fuzzing (tests/test_fuzz.py)
# 'ci' (make test): a bounded, derandomised run, the same inputs every time; 'fuzz' (make fuzz):
# many more inputs from a fresh random seed. No example database: nothing is written to the repo.
settings.register_profile("ci", max_examples=150, derandomize=True, deadline=None, database=None, print_blob=True)
settings.register_profile(
    "fuzz",
    max_examples=int(os.environ.get("AVOID_FUZZ_EXAMPLES", "3000")),
    deadline=None,
    database=None,
    print_blob=True,
)
settings.load_profile(os.environ.get("AVOID_FUZZ_PROFILE", "ci"))
FUZZ_STATS: dict[str, dict[str, int]] = {}  # loader -> tried, loaded, refused, failed


def pytest_terminal_summary(terminalreporter):
    if not FUZZ_STATS:
        return
    tr = terminalreporter
    profile = os.environ.get("AVOID_FUZZ_PROFILE", "ci")
    tr.section(f"fuzzing (hypothesis profile '{profile}')")
    tr.write_line(f"{'loader':<22}{'inputs tried':>14}{'loaded':>10}{'refused':>10}{'failures':>10}")
    total = {"tried": 0, "loaded": 0, "refused": 0, "failed": 0}
    for name, s in FUZZ_STATS.items():
        tr.write_line(f"{name:<22}{s['tried']:>14}{s['loaded']:>10}{s['refused']:>10}{s['failed']:>10}")
        total = {k: total[k] + s[k] for k in total}
    tr.write_line(f"{'all':<22}{total['tried']:>14}{total['loaded']:>10}{total['refused']:>10}{total['failed']:>10}")
    tr.write_line("failures count every failing input, hypothesis's shrinking steps included; 0 means none found")
