"""The baselines' flights in eval: flown again (as every variant's eval once did) against
reused from the run's baselines/ folder, on the quick config's test corridors and the
canonical maps (23 worlds, always-straight and the scripted pilot)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from common import make_row

from avoidcli.config import load_config
from avoidcli.flights import baselines
from avoidcli.formats.world import load_worlds
from avoidcli.stages import gen_world

REPO = Path(__file__).resolve().parent.parent


def run(quick: bool = False) -> list:
    cfg = load_config(REPO / "configs" / "quick.yaml")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        gen_world.run(cfg, tmp / "worlds", kinds=("test",), progress=False)
        worlds = load_worlds(tmp / "worlds") + [
            w for w in load_worlds(REPO / "worlds", kind="test") if w.name.startswith("canonical")
        ]
        jobs = [(name, w) for name in ("straight", "scripted") for w in worlds]
        cache = tmp / "baselines"
        for name, w in jobs:  # the first eval flies and stores them
            baselines.cached_baseline(name, w, False, cfg, cache)
        flown, reused = [], []
        for _ in range(1 if quick else 3):  # alternated, best of each
            t = time.perf_counter()
            a = [baselines.fly_baseline(name, w, False, cfg) for name, w in jobs]
            flown.append(time.perf_counter() - t)
            t = time.perf_counter()
            b = [baselines.cached_baseline(name, w, False, cfg, cache) for name, w in jobs]
            reused.append(time.perf_counter() - t)
            assert [r.row(0.1) for r in a] == [r.row(0.1) for r in b]
    return [
        make_row(
            f"eval: the baselines' flights on {len(worlds)} worlds, reused",
            1000 * min(reused),
            "flown again",
            1000 * min(flown),
            "ms",
            "<= 0.5",
            "reading the flights' files, near nothing beside flying them",
            0.0,
        )
    ]
