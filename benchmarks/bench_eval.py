"""Closed-loop evaluation: 32 worlds in lockstep (in-process, and shared out over three
processes, eval.workers' default, each flying its worlds with its own copy of the network) against
the environment-only rate of the same flights (each world's environment stepped
through the commands the network chose,
one process, no network: what the renderer and the physics allow); and the latency of a single
decision (one clip through the network on one CPU thread); and the same 32 worlds in lockstep under
the quadrotor's dynamics (sim.dynamics) against the kinematic drone's."""

from __future__ import annotations

import copy
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from common import make_row
from fixtures import bench_config, checkpoint

from avoidcli.formats.world import load_worlds
from avoidcli.learn.hardware import keep_freed_buffers
from avoidcli.learn.policies import NetworkPolicy
from avoidcli.sim.env import AvoidEnv
from avoidcli.sim.lockstep import fly_lockstep
from avoidcli.stages import gen_world


def render_only(worlds, records, cfg) -> tuple[int, float]:
    """Ticks and seconds to step each world's environment through its network flight's commands."""
    ticks, t = 0, time.perf_counter()
    for w, rec in zip(worlds, records):
        env = AvoidEnv(w, cfg.sim)
        env.reset(seed=0)
        for a in rec.actions:
            env.step(a)
        ticks += len(rec.actions)
        env.close()
    return ticks, time.perf_counter() - t


def run(quick: bool = False) -> list:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ck = checkpoint(tmp)
        n = 32
        cfg = bench_config(tmp, "gen_world.test.length_m=30")
        gen_world.run(cfg, tmp / "eval_worlds", kinds=("test",), count=n, seed=77, progress=False)
        worlds = load_worlds(tmp / "eval_worlds")
        threads = torch.get_num_threads()  # both sides get all the cores
        keep_freed_buffers()  # as avoid eval sets it (a NetworkPolicy leaves the process as it is)
        policy = NetworkPolicy(ck)
        locks = {}
        for workers in (1, 3):  # in-process, and eval.workers' default
            t = time.perf_counter()
            locks[workers] = fly_lockstep(policy, worlds, cfg.sim, batch_size=64, progress=False, workers=workers) + (
                time.perf_counter() - t,
            )
        # the backend for a network that workers cannot rebuild (a GPU's, a policy object without a
        # file): environments in 3 processes, the network here; set against the shared-out backend
        t = time.perf_counter()
        piped = fly_lockstep(policy, worlds, cfg.sim, batch_size=64, progress=False, workers=3, backend="pipelined")
        t_piped = time.perf_counter() - t
        ticks, t_render = render_only(worlds, locks[1][0], cfg)
        cores = os.cpu_count() or 1
        for workers, (_lock, stats, t_lock) in locks.items():
            where = "in-process" if workers == 1 else f"shared out over {workers} processes"
            # one process: the environment alone is the limit; shared out, that limit on every core used
            n_cores = min(workers, cores)
            bound = "the environment alone, the network free" + ("" if n_cores == 1 else f", on {n_cores} cores")
            rows.append(
                make_row(
                    f"eval, {n} worlds in lockstep ({where}), decisions/s against the environment-only rate",
                    stats["decisions"] / t_lock,
                    "the same flights, environment only, one process",
                    ticks / t_render,
                    "ticks/s",
                    ">= 0.8" if n_cores == 1 else f">= {0.6 * n_cores:.1f}",
                    bound,
                    float(n_cores),
                )
            )
        # the same worlds under the quadrotor (sim.dynamics): the body's 16 steps a tick against the kinematic step
        quad = copy.deepcopy(cfg.sim)
        quad.dynamics = "quadrotor"
        t = time.perf_counter()
        _, quad_stats = fly_lockstep(policy, worlds, quad, batch_size=64, progress=False, workers=1)
        t_quad = time.perf_counter() - t
        rows.append(
            make_row(
                f"eval, {n} worlds in lockstep (in-process) under sim.dynamics quadrotor, decisions/s",
                quad_stats["decisions"] / t_quad,
                "the same under kinematic",
                locks[1][1]["decisions"] / locks[1][2],
                "decisions/s",
                ">= 0.7",
                "the kinematic drone's rate: the same flights with the body's physics added",
                1.0,
            )
        )
        same = all(a.xy == b.xy for a, b in zip(piped[0], locks[3][0]))
        rows.append(
            make_row(
                f"eval, {n} worlds, 3 processes pipelined (the network here), decisions/s (same flights: {same})",
                piped[1]["decisions"] / t_piped,
                "shared out over 3 processes",
                locks[3][1]["decisions"] / locks[3][2],
                "decisions/s",
                ">= 0.5",
                "reference (another backend, for a network workers cannot rebuild), not a limit",
            )
        )
        # ---- one decision, one thread
        torch.set_num_threads(1)  # the 15 Hz budget is per drone: one thread
        clip = np.random.default_rng(0).integers(0, 255, (1, policy.clip_length, *policy.image_size), dtype=np.uint8)
        for _ in range(20):
            policy.act(clip)
        times = []
        for _ in range(300 if quick else 1000):
            t = time.perf_counter()
            policy.act(clip)
            times.append((time.perf_counter() - t) * 1e3)
        med, p95 = float(np.median(times)), float(np.percentile(times, 95))
        rows.append(
            make_row(
                f"single decision, 1 thread, median ms (p95 {p95:.2f} ms)",
                med,
                "15 Hz budget",
                1000 / 15,
                "ms",
                "<= 0.25",
                "no time at all; the budget is 1/15 s, a quarter of it leaves the rest to camera and controller",
                0.0,
            )
        )
        torch.set_num_threads(threads)
    return rows


if __name__ == "__main__":
    from common import print_table

    print_table(run())
