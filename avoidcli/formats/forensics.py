"""Crash forensics as records: ``crashes/crashes.json`` (format ``avoid.crashes`` v1), the only
module that writes or reads it, and ``CrashShares``, the shares over many crashes that eval's
summary, the suite report and every page show (the analysis itself: avoidcli/flights/forensics.py).

``crashes.json``::

    format, version    avoid.crashes, 1
    ks                 [5, 10, 20]: ticks before the crash the teacher is put in charge
    frames             the network's last frames kept per crash
    shares             CrashShares over the crashes below
    crashes            one entry per crash, in the run's world order: world, world_sha256, steps,
                       hit {kind, index}, out_of_view, in_view [bool per frame], avoidable {k: bool|null},
                       commands, teacher, disagreements
"""

from __future__ import annotations

from pathlib import Path
from typing import TypedDict

import numpy as np

from avoidcli.formats.header import read_json
from avoidcli.util.fileio import write_json
from avoidcli.util.paths import CRASHES

CRASHES_FORMAT, CRASHES_VERSION = "avoid.crashes", 1
KS = (5, 10, 20)  # ticks before the crash the teacher is put in charge


class CrashShares(TypedDict):
    """Over crashes: how many; per k in ``KS`` (as a string key) the share still avoidable k ticks
    before (over crashes with k ticks of history; None without any); the share with the obstacle hit
    never in view; the share that hit a wall; the mean share of the last frames the teacher disagreed on."""

    crashes: int
    avoidable_share: dict[str, float | None]
    out_of_view_share: float | None
    wall_share: float | None
    mean_disagreement_share: float | None


def share_summary(entries: list[dict]) -> CrashShares:
    """The shares over crash entries (``crashes`` of crashes.json)."""
    out: CrashShares = {
        "crashes": len(entries),
        "avoidable_share": {},
        "out_of_view_share": None,
        "wall_share": None,
        "mean_disagreement_share": None,
    }
    for k in KS:
        known = [e["avoidable"][str(k)] for e in entries if e["avoidable"][str(k)] is not None]
        out["avoidable_share"][str(k)] = sum(known) / len(known) if known else None
    if entries:
        out["out_of_view_share"] = sum(e["out_of_view"] for e in entries) / len(entries)
        out["wall_share"] = sum(e["hit"]["kind"] == "wall" for e in entries) / len(entries)
        out["mean_disagreement_share"] = float(
            np.mean([e["disagreements"] / max(len(e["commands"]), 1) for e in entries])
        )
    return out


def write_crashes(out: Path, crashes: list[dict], frames: int) -> CrashShares:
    """``<out>/crashes/crashes.json`` of ``crashes`` (in the run's world order, ``frames`` kept each); their shares."""
    shares = share_summary(crashes)
    (Path(out) / "crashes").mkdir(exist_ok=True)
    header = {"format": CRASHES_FORMAT, "version": CRASHES_VERSION}
    write_json(Path(out) / CRASHES, {**header, "ks": list(KS), "frames": frames, "shares": shares, "crashes": crashes})
    return shares


def load_crashes(eval_dir: Path) -> list[dict]:
    """The crash entries of an eval folder's crashes/crashes.json, checked for format and version."""
    path = Path(eval_dir) / CRASHES
    return read_json(path, CRASHES_FORMAT, CRASHES_VERSION, f"run 'avoid eval --out {eval_dir}' again")["crashes"]
