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

from avoidcli import record
from avoidcli.config import Config
from avoidcli.paths import REPO_WORLDS, episode_file
from avoidcli.sim import Renderer, Pose, pb
from avoidcli.world import load_world
from common import make_row, timer


def raw_render_fps(world, cfg: Config, poses: np.ndarray) -> float:
    r = Renderer(world, cfg.sim)
    cam = cfg.sim.camera
    total = 0.0
    for x, y, h in poses:
        pose = Pose(float(x), float(y), float(h))
        r.cull(pose)  # the same visible bodies as the recorder draws (not timed)
        t = timer()
        view = r.view_matrix(pose)
        pb.getCameraImage(cam.width, cam.height, view, r.projection, renderer=pb.ER_TINY_RENDERER,
                          flags=pb.ER_NO_SEGMENTATION_MASK, physicsClientId=r.client)
        total += timer() - t
    r.close()
    return len(poses) / total


def run(quick: bool = False) -> list:
    cfg = Config()
    cfg.record.episodes = 4 if quick else 8
    world_file = REPO_WORLDS / "train_arena_000.yaml"
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "demos"
        cfg.record.workers = 1
        summary = record.run(cfg, world_file, out, progress=False)
        rec_fps = summary["fps"]
        poses = np.concatenate([np.load(out / episode_file(i))["poses"] for i in range(cfg.record.episodes)])
    raw = raw_render_fps(load_world(world_file), cfg, poses)
    size = f"{cfg.sim.camera.width}x{cfg.sim.camera.height}"
    return [make_row(f"record, 1 worker, frames/s ({size})", rec_fps, "raw TinyRenderer", raw, "frames/s", ">= 0.70")]


if __name__ == "__main__":
    from common import print_table

    print_table(run())
