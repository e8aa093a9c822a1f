"""Recording speed against PyBullet's camera render alone, at the default image size.

Baseline ('raw render'): the same world and camera, the same poses as the recorded
flights, and the same visible bodies, timed around ``computeViewMatrix`` +
``getCameraImage`` only: what PyBullet's TinyRenderer costs for exactly these frames.
Measured: ``avoid record`` (scripted pilot, environment, episode files on disk), one
worker, frames per second.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from common import check, make_row, timer

from avoidcli.config import Config
from avoidcli.formats.world import load_world
from avoidcli.sim.env import Pose
from avoidcli.sim.render import Renderer, pb
from avoidcli.stages import record
from avoidcli.util.paths import REPO_WORLDS, episode_file

TARGET = ">= 0.85"  # issue 46: record within 15% of its renderer


def raw_render_fps(world, cfg: Config, poses: np.ndarray) -> float:
    r = Renderer(world, cfg.sim)
    cam = cfg.sim.camera
    total = 0.0
    for x, y, h in poses:
        pose = Pose(float(x), float(y), float(h))
        r.cull(pose)  # the same visible bodies as the recorder draws (not timed)
        t = timer()
        view = r.view_matrix(pose)
        pb.getCameraImage(
            cam.width,
            cam.height,
            view,
            r.projection,
            renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_NO_SEGMENTATION_MASK,
            physicsClientId=r.client,
        )
        total += timer() - t
    r.close()
    return len(poses) / total


def run(quick: bool = False) -> list:
    """Rounds of (record a few episodes, render their frames raw), interleaved so that both
    sides see the same machine state; the medians of the rounds are reported."""
    cfg = Config()
    cfg.record.workers = 1
    world_file = REPO_WORLDS / "train_arena_000.yaml"
    world = load_world(world_file)
    rec, raw = [], []
    for r in range(3 if quick else 5):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "demos"
            cfg.record.episodes = 3
            cfg.record.seed = r
            summary = record.run(cfg, world_file, out, progress=False)
            poses = np.concatenate([np.load(out / episode_file(i))["poses"] for i in range(cfg.record.episodes)])
        rec.append(summary["fps"])
        raw.append(raw_render_fps(world, cfg, poses))
    ratio = float(np.median(np.array(rec) / np.array(raw)))
    size = f"{cfg.sim.camera.width}x{cfg.sim.camera.height}"
    row = make_row(
        f"record, 1 worker, frames/s ({size}; median of {len(rec)} interleaved rounds)",
        float(np.median(rec)),
        "raw TinyRenderer",
        float(np.median(raw)),
        "frames/s",
        TARGET,
        "the raw renderer's rate for the same frames (record draws each of them, then plans and writes)",
        1.0,
    )
    row.passed = check(ratio, TARGET)  # the median of the rounds' ratios, not the ratio of the medians
    return [row]


if __name__ == "__main__":
    from common import print_table

    print_table(run())
