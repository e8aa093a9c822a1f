"""A run's final network flown on its eval worlds (the unseen ones and the canonical maps) in
lockstep with each eval.workers count, shared out (each process with its own copy of the network)
and pipelined (the network in this process): seconds, decisions per second and successes, the
figures in eval.workers' comment (not part of make bench).

Run: .venv/bin/python benchmarks/probe_eval_workers.py [RUN_DIR] (default runs/quick; after make demo)
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from avoidcli.config import load_config
from avoidcli.learn.policies import load_policy
from avoidcli.sim.lockstep import fly_lockstep
from avoidcli.stages import eval as evaluate


def main() -> int:
    run = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/quick")
    cfg = load_config(run / "config.yaml")
    final = sorted(run.glob("dagger*/train/checkpoint.pt")) or [run / "bc" / "train" / "checkpoint.pt"]
    policy = load_policy(final[-1])
    worlds, canonical = evaluate.gather_worlds(cfg, run)
    print(f"{final[-1]}: {len(worlds)} worlds")
    for mode, workers in (("together", 1), ("shares", 2), ("shares", 3), ("shares", 4), ("pipelined", 3)):
        t = time.perf_counter()
        recs, st = fly_lockstep(
            policy,
            worlds,
            cfg.sim,
            canonical=canonical,
            batch_size=cfg.eval.batch_size,
            progress=False,
            workers=workers,
            backend=mode,
        )
        dt = time.perf_counter() - t
        print(
            f"{mode:10s} workers {workers}: {dt:5.1f} s, {st['decisions'] / dt:6.0f} decisions/s, "
            f"{sum(r.outcome == 'success' for r in recs)}/{len(recs)} crossed"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
