"""Crash forensics: for every crash of the network in closed loop, what it saw, what its teacher
would have done, and whether the crash could still have been avoided.

For a crash after ``T`` commands (poses 0..T, the crash at pose T):

- ``frames``: the last ``FRAMES`` frames the network saw (its own grayscale view) and the
  commands it chose on them; ``teacher``: the scripted pilot's command at each of those ticks
  (planned from the drone's true state, its last command set to the network's);
- ``hit``: what the drone hit (``obstacle`` with its index, or ``wall``), and ``in_view``: per
  frame, whether the hit obstacle's bounding circle lay inside the camera's horizontal field of
  view and range; ``out_of_view`` is true when it was in none of them (the camera could not
  have shown it: walls are always in view);
- ``avoidable``: for each k in ``KS``, whether the scripted pilot, put at the drone's state k
  ticks before the crash (pose, last command, the tick and, under latency, the commands still
  queued; moving obstacles where they were then), still crosses the map (null when the flight
  was shorter than k ticks). Under latency the teacher's commands are planned, as it flies,
  from the state after the queued commands; moving obstacles are hit and seen where they were.

A crash avoidable at k = 20 but not at k = 5 was a late decision; one with a teacher that
disagreed on the last frames while the obstacle was in view is a perception error; one out
of view is what the camera cannot see. ``formats.forensics.share_summary`` gives these shares over many
crashes, and ``formats.forensics`` writes and reads the file.

Files, written by eval into ``<out>/crashes/``::

    crashes.json         format avoid.crashes v1: ks, frames, and one entry per crash (world,
                         world_sha256, steps, hit, out_of_view, in_view, avoidable {k: bool|null},
                         commands, teacher, disagreements); the shares (avoidcli/formats/forensics.py)
    <world>.png          the last frames (network's command above, the teacher's below, red where
                         they differ) beside the map around the crash, with the network's path
                         (blue) and the teacher's rescue paths from k ticks before (green)
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from avoidcli import STRAIGHT
from avoidcli.config import Config
from avoidcli.formats.forensics import KS
from avoidcli.formats.world import World
from avoidcli.sim.env import SUCCESS, Pose
from avoidcli.sim.lockstep import FRAMES_KEPT, FlightRecord
from avoidcli.sim.pilots import ScriptedPilot, fly_scripted
from avoidcli.util.plots import draw_trajectory, topdown, write_png

FRAMES = FRAMES_KEPT  # frames kept before each crash (the lockstep flight keeps them)
LETTERS = {0: "L", 1: "R", 2: "S"}


def hit_object(world: World, x: float, y: float, t_s: float = 0.0) -> tuple[str, int | None]:
    """The nearest surface at (x, y) at time ``t_s`` (moving obstacles where they are then):
    ('obstacle', index) or ('wall', None)."""
    walls = min(y + world.width_m / 2, world.width_m / 2 - y, x, world.length_m - x)
    best, which = walls, None
    for i, o in enumerate(world.obstacles):
        oy = o.y_at(t_s)
        if o.shape == "cylinder":
            d = math.hypot(x - o.x_m, y - oy) - o.radius_m
        else:
            qx, qy = abs(x - o.x_m) - o.size_x_m / 2, abs(y - oy) - o.size_y_m / 2
            d = math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)
        if d < best:
            best, which = d, i
    return ("wall", None) if which is None else ("obstacle", which)


def in_camera_view(world: World, index: int, pose: tuple[float, float, float], cfg: Config, t_s: float = 0.0) -> bool:
    """Whether obstacle ``index``'s bounding circle lies (partly) inside the camera's horizontal
    field of view and range at ``pose`` (x_m, y_m, heading_deg) at time ``t_s`` (where it is then)."""
    o = world.obstacles[index]
    cam = cfg.sim.camera
    x, y, h = pose[0], pose[1], math.radians(pose[2])
    dx, dy = o.x_m - x, o.y_at(t_s) - y
    ahead = dx * math.cos(h) + dy * math.sin(h)
    side = abs(-dx * math.sin(h) + dy * math.cos(h))
    r = o.bounding_radius_m
    tan_half = cam.width / cam.height * math.tan(math.radians(cam.fov_deg) / 2)
    if ahead + r <= cam.near_m or ahead - r >= cam.far_m:
        return False
    # the circle touches the view wedge when its centre is within r of the wedge's edge line
    return side * math.cos(math.atan(tan_half)) - max(ahead, 0.0) * math.sin(math.atan(tan_half)) <= r


def teacher_from(world: World, cfg: Config, last: int) -> ScriptedPilot:
    """The scripted pilot as it would be mid-flight, its last command ``last`` (the switch cost's reference)."""
    pilot = ScriptedPilot(world, cfg.sim, cfg.pilot)
    pilot.last = last
    return pilot


def pending_at(actions: list, t: int, latency: int) -> tuple[int, ...] | None:
    """The commands queued at tick ``t`` of a flight under ``latency`` ticks (given at t - k .. t - 1,
    straights before the first), as ``Flight`` held them; None without latency."""
    if not latency:
        return None
    return tuple(int(actions[j]) if j >= 0 else STRAIGHT for j in range(t - latency, t))


def rescue_flight(
    world: World, cfg: Config, pose: tuple[float, float, float], last: int, step: int = 0, pending=None
) -> tuple[bool, np.ndarray]:
    """The scripted pilot flying on from ``pose`` at tick ``step`` (its last command ``last``, the
    drone's queued commands ``pending`` under latency; moving obstacles where they are then): crossed?, path."""
    start = Pose(pose[0], pose[1], math.radians(pose[2]))
    flown = fly_scripted(world, cfg.sim, teacher_from(world, cfg, last), start, step, pending)
    return flown.outcome == SUCCESS, np.array(flown.xy)


def analyse(rec: FlightRecord, cfg: Config) -> tuple[dict, dict]:
    """The forensics entry of one crashed flight, and the rescue paths (k -> xy) for its picture."""
    world, poses, actions = rec.world, rec.poses, rec.actions
    crash_t, dt, latency = len(actions), 1.0 / cfg.sim.control_hz, cfg.sim.latency_ticks
    first = max(0, crash_t - FRAMES)
    teacher = []
    for t in range(first, crash_t):
        last = actions[t - 1] if t > 0 else STRAIGHT
        pilot = teacher_from(world, cfg, last)
        state = {"x_m": poses[t][0], "y_m": poses[t][1], "heading_deg": poses[t][2], "step": t}
        if latency:  # planned as the teacher flying the drone would: after the commands still queued
            state["pending"] = pending_at(actions, t, latency)
        teacher.append(pilot.act(None, state))
    kind, index = hit_object(world, *poses[crash_t][:2], crash_t * dt)
    in_view = [
        True if kind == "wall" else in_camera_view(world, index, poses[t], cfg, t * dt) for t in range(first, crash_t)
    ]
    avoidable, rescues = {}, {}
    for k in KS:
        if crash_t - k < 0:
            avoidable[str(k)] = None
            continue
        t = crash_t - k
        last = actions[t - 1] if t > 0 else STRAIGHT
        ok, xy = rescue_flight(world, cfg, poses[t], last, t, pending_at(actions, t, latency))
        avoidable[str(k)] = ok
        rescues[k] = xy
    commands = [int(a) for a in actions[first:crash_t]]
    entry = {
        "world": world.name,
        "world_sha256": world.sha256,
        "steps": crash_t,
        "crash_xy": [round(poses[crash_t][0], 3), round(poses[crash_t][1], 3)],
        "hit": {"kind": kind, "index": index},
        "out_of_view": not any(in_view),
        "in_view": in_view,
        "avoidable": avoidable,
        "commands": commands,
        "teacher": teacher,
        "disagreements": int(sum(a != b for a, b in zip(commands, teacher))),
    }
    return entry, rescues


def picture(rec: FlightRecord, entry: dict, rescues: dict, shown: int = 8) -> np.ndarray:
    """The last ``shown`` frames with both commands, beside the map around the crash."""
    views = list(rec.views)[-shown:]
    cmds, teach, seen = entry["commands"][-shown:], entry["teacher"][-shown:], entry["in_view"][-shown:]
    scale = 3
    tiles = []
    for view, a, b, v in zip(views, cmds, teach, seen):
        tile = cv2.cvtColor(
            cv2.resize(view, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST), cv2.COLOR_GRAY2BGR
        )
        pad = np.full((tile.shape[0] + 40, tile.shape[1] + 4, 3), 255, np.uint8)
        pad[20 : 20 + tile.shape[0], 2 : 2 + tile.shape[1]] = tile
        colour = (0, 0, 0) if a == b else (0, 0, 230)
        cv2.putText(pad, f"net {LETTERS[a]}", (4, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1, cv2.LINE_AA)
        cv2.putText(
            pad,
            f"tch {LETTERS[b]}{'' if v else ' (unseen)'}",
            (4, pad.shape[0] - 6),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.35,
            colour,
            1,
            cv2.LINE_AA,
        )
        tiles.append(pad)
    strip = np.concatenate(tiles, axis=1) if tiles else np.full((60, 60, 3), 255, np.uint8)
    world = rec.world
    full, to_px = topdown(world, px_per_m=12.0)
    for _k, xy in sorted(rescues.items()):
        draw_trajectory(full, to_px, xy, (40, 160, 40))
    draw_trajectory(full, to_px, np.array(rec.xy), (200, 80, 20), crashed=True)
    cx, _ = to_px(entry["crash_xy"][0], 0.0)
    lo, hi = max(0, int(cx) - 12 * 18), min(full.shape[1], int(cx) + 12 * 10)
    crop = full[:, lo:hi]
    h = max(strip.shape[0], crop.shape[0]) + 22
    canvas = np.full((h, strip.shape[1] + crop.shape[1] + 10, 3), 255, np.uint8)
    canvas[22 : 22 + strip.shape[0], : strip.shape[1]] = strip
    canvas[22 : 22 + crop.shape[0], strip.shape[1] + 10 :] = crop
    avoid = ", ".join(f"k={k}: {'yes' if v else 'no' if v is not None else '-'}" for k, v in entry["avoidable"].items())
    hit = "wall" if entry["hit"]["kind"] == "wall" else f"obstacle {entry['hit']['index']}"
    cv2.putText(
        canvas,
        f"{world.name}: crash at tick {entry['steps']} into {hit}"
        f"{' (never in view)' if entry['out_of_view'] else ''}; teacher from k ticks before crosses: {avoid}",
        (4, 15),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.42,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    return canvas


def write_forensics(out: Path, crashed: list[FlightRecord], cfg: Config) -> list[dict]:
    """Each crash's forensics entry (``analyse``) and picture ``crashes/<world>.png``."""
    (out / "crashes").mkdir(parents=True, exist_ok=True)
    entries = []
    for rec in crashed:
        entry, rescues = analyse(rec, cfg)
        write_png(out / "crashes" / f"{rec.world.name}.png", picture(rec, entry, rescues))
        entries.append(entry)
    return entries
