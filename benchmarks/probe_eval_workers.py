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
from avoidcli.learn.models import load_policy
from avoidcli.stages import eval as evaluate


def main() -> int:
    run = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/quick")
    cfg = load_config(run / "config.yaml")
    final = sorted(run.glob("dagger*/train/checkpoint.pt")) or [run / "bc" / "train" / "checkpoint.pt"]
    policy = load_policy(final[-1])
    worlds, canonical = evaluate.gather_worlds(cfg, run)
    print(f"{final[-1]}: {len(worlds)} worlds")
    shared = evaluate._rebuilt_in_workers
    for mode, workers in (("in-process", 1), ("shared", 2), ("shared", 3), ("shared", 4), ("pipelined", 3)):
        evaluate._rebuilt_in_workers = shared if mode != "pipelined" else (lambda p: False)
        t = time.perf_counter()
        recs, st = evaluate.fly_network_lockstep(policy, worlds, canonical, cfg, cfg.eval.batch_size, progress=False,
                                                 workers=workers)
        dt = time.perf_counter() - t
        print(f"{mode:10s} workers {workers}: {dt:5.1f} s, {st['decisions'] / dt:6.0f} decisions/s, "
              f"{sum(r.outcome == 'success' for r in recs)}/{len(recs)} crossed")
    evaluate._rebuilt_in_workers = shared
    return 0


if __name__ == "__main__":
    sys.exit(main())
