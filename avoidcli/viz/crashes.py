"""An eval's crashes folder (crashes/crashes.json and a picture per crash, as forensics writes them)
as one recording on the ``crash`` timeline: crash i of crashes.json at i, with its world's map, the
network's path (from the eval's trajectories.npz beside the folder), the crash point and the
obstacle hit, the picture, the last commands against the teacher's, and what forensics found."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from avoidcli.errors import AvoidError
from avoidcli.formats.world import World
from avoidcli.util.fileio import loads_json

from . import evals, rrd

SERIES = ["command", "teacher"]


def read_crashes(folder: Path) -> list[dict]:
    """crashes.json's entries (one per crashed world, in the eval's world order)."""
    path = folder / "crashes.json"
    entries = loads_json(path.read_text(), path).get("crashes")
    if not isinstance(entries, list):
        raise AvoidError(f"{path}: no 'crashes' list; not an avoid.crashes file (eval writes it)")
    return entries


def blueprint() -> rrb.Blueprint:
    """The map and the crash picture above, the last commands against the teacher's and the events under them."""
    plots = rrb.Vertical(*[rrb.TimeSeriesView(origin=f"series/{s}", name=s) for s in SERIES])
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Spatial2DView(origin="map", name="map (top-down, metres)"),
                rrb.Spatial2DView(origin="picture", name="forensics picture"),
            ),
            rrb.Horizontal(plots, rrb.TextLogView(origin="events", name="events")),
        ),
        collapse_panels=True,
    )


def log_crashes(rec: rr.RecordingStream, folder: Path, worlds: dict[str, World]) -> dict:
    """Every crash of ``folder`` at its index on the ``crash`` timeline (see the module's docstring);
    the last commands and the teacher's on the ``frame`` timeline (0 the first frame forensics kept)."""
    entries = read_crashes(folder)
    trajectories = folder.parent / "trajectories.npz"
    paths = {}
    if trajectories.is_file():
        with np.load(trajectories) as z:
            paths = {k: z[k] for k in z.files if k.startswith("network/")}
    for i, c in enumerate(entries):
        rec.set_time("crash", sequence=i)
        world = worlds.get(c["world"])
        if world is not None:
            rrd.log_world(rec, world, "map", static=False)
        xy = paths.get(f"network/{c['world']}")
        if xy is not None:
            rrd.log_trajectory(rec, "map/network/trajectory", xy, None, rrd.POLICY_RGB["network"])
        evals.crash_point(rec, c, world, "")
        picture = folder / f"{c['world']}.png"
        if picture.is_file():
            rec.log("picture", rr.Image(cv2.cvtColor(cv2.imread(str(picture)), cv2.COLOR_BGR2RGB)))
        rec.log("events", rr.TextLog(_finding(c), level="ERROR"))
        for t, (flown, taught) in enumerate(zip(c.get("commands", []), c.get("teacher", []))):
            rec.set_time("frame", sequence=t)
            rec.log("series/command", rr.Scalars(float(flown)))
            rec.log("series/teacher", rr.Scalars(float(taught)))
        rec.reset_time()
    return {"crashes": len(entries)}


def _finding(c: dict) -> str:
    """What forensics found about one crash, in a line."""
    hit = c.get("hit") or {}
    what = f"{hit.get('kind', '?')} {hit.get('index')}" if hit.get("index") is not None else hit.get("kind", "?")
    avoidable = [k for k, ok in (c.get("avoidable") or {}).items() if ok]
    return (
        f"{c['world']}: crashed after {c.get('steps', '?')} ticks into {what}; "
        f"{'out of view throughout' if c.get('out_of_view') else 'in view'}; "
        f"{c.get('disagreements', 0)} of the last commands differ from the teacher's; "
        f"avoidable from {', '.join(avoidable) + ' ticks before' if avoidable else 'none of the ks'}"
    )
