"""Render cost against map length, and recording with two workers against one."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np
from common import make_row
from fixtures import bench_config

from avoidcli.formats.world import load_world
from avoidcli.sim.env import Pose
from avoidcli.sim.render import Renderer
from avoidcli.stages import gen_world, record


def frame_cost_ms(world, cfg, n: int = 600) -> float:
    r = Renderer(world, cfg.sim)
    # poses spread over the whole map (never past its end), weaving as a pilot does
    span = world.goal_x_m - 5.0
    poses = [Pose(5.0 + span * i / n, 0.5 * np.sin(i / 20), 0.2 * np.sin(i / 15)) for i in range(n)]
    r.render(poses[0])
    t = time.perf_counter()
    for p in poses:
        r.render(p)
    dt = (time.perf_counter() - t) / n * 1e3
    r.close()
    return dt


def run(quick: bool = False) -> list:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # ---- a 50 m map and a 1 km map (20 times longer), the same obstacle density
        cfg = bench_config(tmp, "gen_world.test.length_m=50", "gen_world.max_attempts=50")
        gen_world.run(cfg, tmp / "short", kinds=("test",), count=1, seed=5, prefix="m", progress=False)
        cfg_long = bench_config(tmp, "gen_world.test.length_m=1000", "gen_world.max_attempts=50")
        gen_world.run(cfg_long, tmp / "long", kinds=("test",), count=1, seed=5, prefix="m", progress=False)
        short, long_ = load_world(tmp / "short/m_000.yaml"), load_world(tmp / "long/m_000.yaml")
        # interleaved rounds, medians: this machine's speed drifts between seconds
        shorts, longs = [], []
        for _ in range(3):
            shorts.append(frame_cost_ms(short, cfg, 300))
            longs.append(frame_cost_ms(long_, cfg, 300))
        c_short, c_long = float(np.median(shorts)), float(np.median(longs))
        rows.append(
            make_row(
                f"frame cost on a 1 km map ({len(long_.obstacles)} obstacles), ms (median of 3 rounds)",
                c_long,
                f"50 m map ({len(short.obstacles)} obstacles)",
                c_short,
                "ms",
                "<= 1.2",
                "the same cost as on the short map: with culling a frame draws what is in view, not the map",
                1.0,
            )
        )
        cfg_nocull = bench_config(tmp, "sim.camera.cull=false")
        c_long_all = frame_cost_ms(long_, cfg_nocull, 200)
        rows.append(
            make_row(
                "frame cost on the 1 km map with culling, ms", c_long, "the same without culling", c_long_all, "ms", ""
            )
        )
        # ---- workers
        # interleaved rounds of 1 worker then 2 on the same episodes, the median of the rounds' ratios:
        # one round each way straddled the bar by this machine's drift alone (1.48 and 1.8 on one commit)
        rc = bench_config(tmp, f"record.episodes={8 if quick else 32}")  # 32: the quick pipeline's own
        gen_world.run(rc, tmp / "worlds", kinds=("train",), count=2, progress=False)
        fps: dict[int, list[float]] = {1: [], 2: []}
        for k in range(3):
            for workers in (1, 2):
                rc.record.workers = workers
                fps[workers].append(record.run(rc, tmp / "worlds", tmp / f"d{workers}-{k}", progress=False)["fps"])
        pick = int(np.argsort(np.array(fps[2]) / np.array(fps[1]))[1])  # the round of the median ratio
        one, two = {"fps": fps[1][pick]}, {"fps": fps[2][pick]}
        rc.record.workers = 2
        rows.append(
            make_row(
                "record, 2 workers, frames/s (the median of 3 interleaved rounds)",
                two["fps"],
                "1 worker",
                one["fps"],
                "frames/s",
                ">= 1.8",
                f"a linear speed-up: {rc.record.workers} workers on {os.cpu_count()} cores",
                float(min(rc.record.workers, os.cpu_count() or 1)),
            )
        )
        # gym-pybullet-drones' camera env: ~160 frames/s at 64x64 on this machine (the issue's
        # figure, not measured here: that project is not installed)
        rows.append(
            make_row(
                "record, 1 worker, frames/s",
                one["fps"],
                "gym-pybullet-drones camera env (reference, not measured)",
                160.0,
                "frames/s",
                "",
            )
        )
    return rows


if __name__ == "__main__":
    from common import print_table

    print_table(run())
