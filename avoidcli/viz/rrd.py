"""The recording itself: where it goes (a file, a spawned viewer, a served web viewer), the blueprint
that lays out its views, and the top-down map of a world, shared by every kind of input."""

from __future__ import annotations

import math
import urllib.parse
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from avoidcli import LEFT, RIGHT, STRAIGHT
from avoidcli.errors import AvoidError
from avoidcli.formats.world import World

APP_ID = "avoid"
# the command flown, coloured the same in every view: left blue, right orange, straight grey
COMMAND_RGB = {LEFT: (40, 110, 230), RIGHT: (240, 140, 20), STRAIGHT: (150, 150, 150)}
COMMAND_NAMES = {LEFT: "left", RIGHT: "right", STRAIGHT: "straight"}
WALL_RGB, GOAL_RGB, CRASH_RGB = (90, 90, 90), (40, 170, 60), (220, 30, 30)
POLICY_RGB = {"network": (40, 90, 220), "straight": (220, 40, 40), "scripted": (40, 160, 60)}


def open_recording(name: str, save: Path | None, spawn: bool, serve: bool, port: int) -> rr.RecordingStream:
    """A recording named ``name`` going to ``save`` (an .rrd file), a spawned native viewer, or a web
    viewer served on ``port`` and its data on ``port + 1`` (for a machine reached over SSH: forward
    both ports, open the URL printed)."""
    if sum([save is not None, spawn, serve]) != 1:
        raise AvoidError("avoid view: give one of --save FILE, --spawn or --serve")
    rec = rr.RecordingStream(APP_ID, recording_id=name)
    if save is not None:
        save.parent.mkdir(parents=True, exist_ok=True)
        rec.save(str(save))
    elif spawn:
        rec.spawn()
    else:  # the page on ``port``, the recording's gRPC stream on the next port: the browser reaches both
        origins = [f"http://{host}:{port}" for host in ("127.0.0.1", "localhost")]
        uri = rec.serve_relay(grpc_port=port + 1, cors_allow_origin=origins)
        rr.serve_web_viewer(web_port=port, open_browser=False, connect_to=uri)
    return rec


def viewer_url(port: int, host: str = "127.0.0.1") -> str:
    """The page to open for ``--serve --port PORT``: the web viewer, told where the recording's data is
    (its bare address shows Rerun's welcome page instead). An address, not ``localhost``: a browser
    may take that for IPv6, where the servers do not listen."""
    return f"http://{host}:{port}/?url=" + urllib.parse.quote(f"rerun+http://{host}:{port + 1}/relay", safe=":/")


def blueprint(series: list[str], eval_folder: bool = False, motion: bool = False) -> rrb.Blueprint:
    """What a recording shows, laid out: the camera and the network's input beside the map (with
    ``motion``, the frame differences it reads too), the time series under them, the events last (an
    eval folder: the map, the per-world series and the events)."""
    return rrb.Blueprint(layout(series, eval_folder, motion=motion), collapse_panels=True)


def layout(
    series: list[str], eval_folder: bool = False, prefix: str = "", name: str | None = None, motion: bool = False
) -> rrb.Container:
    """``blueprint``'s views of the entities under ``prefix`` (an episode of a demos folder: its tab)."""
    plots = rrb.Grid(*[rrb.TimeSeriesView(origin=f"{prefix}series/{s}", name=s) for s in series], grid_columns=2)
    top = [rrb.Spatial2DView(origin=f"{prefix}map", name="map (top-down, metres)")]
    if not eval_folder:
        seen = [
            rrb.Spatial2DView(origin=f"{prefix}camera", name="camera"),
            rrb.Spatial2DView(origin=f"{prefix}network_input", name="what the network saw"),
        ]
        if motion:
            seen.append(rrb.Spatial2DView(origin=f"{prefix}network_motion", name="the frame differences it read"))
        top = [rrb.Vertical(*seen), *top]
    events = rrb.TextLogView(origin=f"{prefix}events", name="events")
    bottom = rrb.Horizontal(plots, events, column_shares=[3, 1])
    return rrb.Vertical(rrb.Horizontal(*top), bottom, row_shares=[1, 1], name=name)


def tabs(layouts: list[rrb.Container]) -> rrb.Blueprint:
    """One tab per layout (the episodes of a demos folder, or of a recording or DAgger run as it goes)."""
    return rrb.Blueprint(rrb.Tabs(*layouts), collapse_panels=True)


def to_map(xy: np.ndarray) -> np.ndarray:
    """World metres (x along the corridor, y to the left) as the map's 2D points: x right, y up
    (Rerun's 2D views put y down, so y is negated)."""
    xy = np.asarray(xy, dtype=np.float32).reshape(-1, 2)
    return np.stack([xy[:, 0], -xy[:, 1]], axis=1)


def _outline(o, y: float) -> np.ndarray:
    if o.shape == "cylinder":
        a = np.linspace(0.0, 2 * math.pi, 25)
        return np.stack([o.x_m + o.radius_m * np.cos(a), y + o.radius_m * np.sin(a)], axis=1)
    hx, hy = o.size_x_m / 2, o.size_y_m / 2
    return np.array([[o.x_m - hx, y - hy], [o.x_m + hx, y - hy], [o.x_m + hx, y + hy], [o.x_m - hx, y + hy]])


def log_world(rec: rr.RecordingStream, world: World, prefix: str = "map", static: bool = True) -> None:
    """The world's walls, goal line and obstacles (each outline in its own grey; a moving one where it
    stands at time 0, with its path across the corridor) as static map entities under ``prefix``."""
    half = world.width_m / 2
    walls = [to_map([[0, -half], [world.length_m, -half]]), to_map([[0, half], [world.length_m, half]])]
    walls.append(to_map([[0, -half], [0, half]]))
    walls.append(to_map([[world.length_m, -half], [world.length_m, half]]))
    rec.log(f"{prefix}/walls", rr.LineStrips2D(walls, colors=[WALL_RGB]), static=static)
    goal = to_map([[world.goal_x_m, -half], [world.goal_x_m, half]])
    rec.log(f"{prefix}/goal", rr.LineStrips2D([goal], colors=[GOAL_RGB]), static=static)
    outlines, greys, paths = [], [], []
    for o in world.obstacles:
        ring = _outline(o, o.y_m)
        outlines.append(to_map(np.vstack([ring, ring[:1]])))
        greys.append(tuple(int(255 * c) for c in o.rgb))
        if o.motion is not None:
            paths.append(to_map([[o.x_m, o.motion.y_lo_m], [o.x_m, o.motion.y_hi_m]]))
    if outlines:
        labels = [f"obstacle {i}" for i in range(len(outlines))]
        rec.log(f"{prefix}/obstacles", rr.LineStrips2D(outlines, colors=greys, labels=labels), static=static)
    if paths:
        rec.log(f"{prefix}/obstacle_paths", rr.LineStrips2D(paths, colors=[(200, 60, 200)]), static=static)


def log_trajectory(
    rec: rr.RecordingStream, entity: str, xy: np.ndarray, commands: np.ndarray | None, rgb=None, static=False
) -> None:
    """A flight's path: one segment per tick, coloured by the command flown there (or one colour)."""
    pts = to_map(xy)
    if len(pts) < 2:
        return
    segments = np.stack([pts[:-1], pts[1:]], axis=1)
    if commands is not None:
        colors = [COMMAND_RGB.get(int(c), COMMAND_RGB[STRAIGHT]) for c in commands[: len(segments)]]
    else:
        colors = [rgb or POLICY_RGB["network"]]
    rec.log(entity, rr.LineStrips2D(segments, colors=colors), static=static)
