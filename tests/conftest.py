"""Shared fixtures: tiny configs and worlds built in tmp_path."""

from __future__ import annotations

from pathlib import Path

import pytest

from avoidcli.config import Config, apply_overrides, from_dict

REPO = Path(__file__).resolve().parent.parent


def tiny_config(tmp_path: Path, *overrides: str) -> Config:
    """A config sized for tests: short worlds, small camera, few episodes."""
    base = [
        f"run_dir={tmp_path / 'run'}",
        "gen_world.train_count=2", "gen_world.test_count=2",
        "gen_world.train.length_m=20", "gen_world.train.width_m=8",
        "gen_world.test.length_m=30", "gen_world.test.width_m=8",
        "sim.camera.width=32", "sim.camera.height=32",
        "record.episodes=4",
        "preprocess.clip_length=4", "preprocess.image_size=[16,16]",
    ]
    return from_dict(Config, apply_overrides({}, base + list(overrides)), "tiny test config")


def set_args(cfg_overrides: list[str]) -> list[str]:
    out = []
    for o in cfg_overrides:
        out += ["--set", o]
    return out


@pytest.fixture
def tiny(tmp_path):
    return tiny_config(tmp_path)
