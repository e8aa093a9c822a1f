"""Preprocess against just reading the demonstration files from disk."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from common import make_row
from fixtures import demos

from avoidcli.formats.episode import read_manifest
from avoidcli.stages import preprocess


def drop_caches_not_possible() -> None:
    """Both sides read from the page cache (warm): the comparison is CPU work against I/O."""


def run(quick: bool = False) -> list:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cfg = demos(tmp, 8 if quick else 16)
        m = read_manifest(tmp / "demos")
        frames = sum(e["length"] for e in m["episodes"])
        t = time.perf_counter()
        for e in m["episodes"]:
            with np.load(tmp / "demos" / e["file"]) as z:
                z["frames"].sum(dtype=np.uint64)  # touch every byte
        t_read = time.perf_counter() - t
        t = time.perf_counter()
        preprocess.run(cfg, [tmp / "demos"], tmp / "clips", progress=False)
        t_pre = time.perf_counter() - t
    return [
        make_row(
            f"preprocess, frames/s ({frames} frames; 108,000 would take {108000 / (frames / t_pre):.0f} s)",
            frames / t_pre,
            "reading the episode files",
            frames / t_read,
            "frames/s",
            "",  # no target: preprocess is under 2% of make demo's time (issue 46: its bound, no bar)
            "reading the same bytes (preprocess reads every frame, then resizes and writes them)",
            1.0,
        )
    ]


if __name__ == "__main__":
    from common import print_table

    print_table(run())
