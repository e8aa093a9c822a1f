"""Where closed-loop evaluation spends its time: cProfile of the eval benchmark's 32 worlds,
flown in lockstep and then one at a time (the bound noted in the README's benchmark section;
not part of make bench).

Run: .venv/bin/python benchmarks/probe_lockstep.py
"""

from __future__ import annotations

import cProfile
import pstats
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from fixtures import bench_config, checkpoint  # noqa: E402

from avoidcli.formats.world import load_worlds  # noqa: E402
from avoidcli.learn.policies import NetworkPolicy  # noqa: E402
from avoidcli.sim.lockstep import fly_lockstep  # noqa: E402
from avoidcli.stages import gen_world  # noqa: E402


def profiled(label: str, fly) -> None:
    prof = cProfile.Profile()
    t = time.perf_counter()
    prof.enable()
    decisions = fly()
    prof.disable()
    print(f"== {label}: {decisions} decisions in {time.perf_counter() - t:.2f} s")
    pstats.Stats(prof).sort_stats("tottime").print_stats(12)


if __name__ == "__main__":  # a main guard: record's worker processes re-import this file
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ck = checkpoint(tmp)
        cfg = bench_config(tmp, "gen_world.test.length_m=30")
        gen_world.run(cfg, tmp / "eval_worlds", kinds=("test",), count=32, seed=77, progress=False)
        worlds = load_worlds(tmp / "eval_worlds")
        policy = NetworkPolicy(ck)
        profiled(
            "32 worlds in lockstep",
            lambda: fly_lockstep(policy, worlds, cfg.sim, batch_size=64, progress=False)[1]["decisions"],
        )
        profiled(
            "the same 32, one at a time",
            lambda: sum(
                fly_lockstep(policy, [w], cfg.sim, batch_size=1, progress=False)[1]["decisions"] for w in worlds
            ),
        )
