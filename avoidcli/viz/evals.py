"""An eval folder (results.jsonl, trajectories.npz, crashes/crashes.json, as `avoid eval` writes them)
as one recording on the ``world`` timeline: world i of results.jsonl at i, every policy's path on its map."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import rerun as rr

from avoidcli.errors import AvoidError
from avoidcli.formats.world import World
from avoidcli.util.fileio import loads_json

from . import rrd

SERIES = ["progress_frac", "min_clearance_m", "success"]


def result_rows(folder: Path) -> list[dict]:
    """The eval's results.jsonl rows (one per world and policy)."""
    results = folder / "results.jsonl"
    rows = []
    for n, line in enumerate(results.read_text().splitlines(), 1):
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError as e:
            raise AvoidError(f"{results}: line {n} is not JSON ({e.msg}); run avoid eval again") from e
    return rows


def read_eval(folder: Path) -> tuple[list[dict], dict, dict]:
    """The eval's rows, trajectories (``policy/world`` -> (N, 2) metres) and crashes by world."""
    rows = result_rows(folder)
    with np.load(folder / "trajectories.npz") as z:
        paths = {k: z[k] for k in z.files}
    crashes_json = folder / "crashes" / "crashes.json"
    crashes = {}
    if crashes_json.is_file():
        crashes = {c["world"]: c for c in loads_json(crashes_json.read_text(), crashes_json)["crashes"]}
    return rows, paths, crashes


def log_eval(rec: rr.RecordingStream, folder: Path, worlds: dict[str, World], prefix: str = "", start: int = 0) -> dict:
    """Every world of the eval at its index (from ``start``) on the ``world`` timeline, its entities
    under ``prefix``: its map (where its file was found), each policy's path, the network's crash
    point and the obstacle it hit, and per policy its progress, clearance and outcome; how many
    worlds and flights were logged."""
    rows, paths, crashes = read_eval(folder)
    names = list(dict.fromkeys(r["world"] for r in rows))
    for i, name in enumerate(names):
        rec.set_time("world", sequence=start + i)
        world_flights(rec, name, worlds.get(name), [r for r in rows if r["world"] == name], paths, crashes, prefix)
    return {"worlds": len(names), "flights": len(rows)}


def world_flights(rec, name: str, world, rows: list[dict], paths: dict, crashes: dict, prefix: str) -> None:
    """One world's entities at the current time: see ``log_eval``."""
    if world is not None:
        rrd.log_world(rec, world, f"{prefix}map", static=False)
    else:
        rec.log(
            f"{prefix}events", rr.TextLog(f"world {name}: its world file was not found; pass --worlds", level="WARN")
        )
    for r in rows:
        policy_flight(rec, r, paths.get(f"{r['policy']}/{name}"), prefix)
    crash_point(rec, crashes.get(name), world, prefix)


def policy_flight(rec, row: dict, xy, prefix: str) -> None:
    """One policy's flight of a world (its results.jsonl row, its path): path, series and outcome."""
    p = row["policy"]
    if xy is not None:
        rrd.log_trajectory(rec, f"{prefix}map/{p}/trajectory", xy, None, rrd.POLICY_RGB.get(p))
    rec.log(f"{prefix}series/progress_frac/{p}", rr.Scalars(float(row["progress_frac"])))
    rec.log(f"{prefix}series/min_clearance_m/{p}", rr.Scalars(float(row["min_clearance_m"])))
    rec.log(f"{prefix}series/success/{p}", rr.Scalars(float(row["success"])))
    level = "INFO" if row["success"] else "ERROR"
    rec.log(
        f"{prefix}events", rr.TextLog(f"{row['world']}: {p} {row['outcome']} at {row['progress_m']} m", level=level)
    )


def crash_point(rec, crash: dict | None, world, prefix: str) -> None:
    """The network's crash point and the obstacle it hit (crashes.json's entry), or both cleared."""
    if crash is None:
        rec.log(f"{prefix}map/crash", rr.Clear(recursive=False))
        rec.log(f"{prefix}map/hit", rr.Clear(recursive=False))
        return
    rec.log(f"{prefix}map/crash", rr.Points2D(rrd.to_map(crash["crash_xy"]), radii=0.3, colors=[rrd.CRASH_RGB]))
    hit = crash.get("hit") or {}
    if hit.get("kind") == "obstacle" and world is not None:
        o = world.obstacles[hit["index"]]
        rec.log(f"{prefix}map/hit", rr.Points2D(rrd.to_map([o.x_m, o.y_m]), radii=0.15, labels=[f"hit {hit['index']}"]))
