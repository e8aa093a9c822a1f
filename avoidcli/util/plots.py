"""Pictures: top-down maps of worlds, with trajectories drawn over them."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import cv2
import numpy as np

from avoidcli.util.fileio import atomic_path, sha256_bytes, write_bytes

if TYPE_CHECKING:  # pictures of worlds need only their fields; util stays below formats
    from avoidcli.formats.world import World

#: Trajectory colours (BGR) by policy name; others cycle through the palette.
POLICY_COLOURS = {"network": (200, 80, 20), "scripted": (40, 160, 40), "straight": (30, 30, 220)}
_PALETTE = [(200, 80, 20), (40, 160, 40), (30, 30, 220), (180, 40, 180), (20, 160, 200)]


def _grey(rgb) -> tuple[int, int, int]:
    r, g, b = (int(round(255 * c)) for c in rgb)
    return (b, g, r)


def _half_x(o) -> float:
    return o.radius_m if o.shape == "cylinder" else o.size_x_m / 2


def topdown(world: World, px_per_m: float = 10.0, margin_px: int = 12) -> tuple[np.ndarray, callable]:
    """A top-down BGR image of ``world`` (x to the right, y up) and its metre-to-pixel map. A moving
    obstacle is drawn where it stands at time 0, over the band its path sweeps (a line down its middle)."""
    w_px = int(round(world.length_m * px_per_m)) + 2 * margin_px
    h_px = int(round(world.width_m * px_per_m)) + 2 * margin_px
    img = np.full((h_px, w_px, 3), 255, np.uint8)

    def to_px(x, y):
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        return (
            np.round(margin_px + x * px_per_m).astype(np.int32),
            np.round(margin_px + (world.width_m / 2 - y) * px_per_m).astype(np.int32),
        )

    x0, y0 = to_px(0, world.width_m / 2)
    x1, y1 = to_px(world.length_m, -world.width_m / 2)
    cv2.rectangle(img, (int(x0), int(y0)), (int(x1), int(y1)), _grey(world.ground_rgb), -1)
    cv2.rectangle(img, (int(x0), int(y0)), (int(x1), int(y1)), _grey([c * 0.6 for c in world.wall_rgb]), 2)
    for o in world.obstacles:
        if o.motion is not None:  # its path under it: a band as wide as it, lighter than the obstacle
            ax, ay = to_px(o.x_m - _half_x(o), o.motion.y_hi_m)
            bx, by = to_px(o.x_m + _half_x(o), o.motion.y_lo_m)
            band = _grey([0.25 * c + 0.75 * g for c, g in zip(o.rgb, world.ground_rgb)])
            mid = int(to_px(o.x_m, 0.0)[0])
            cv2.rectangle(img, (int(ax), int(ay)), (int(bx), int(by)), band, -1)
            cv2.line(img, (mid, int(ay)), (mid, int(by)), _grey(o.rgb), 1)
    for o in world.obstacles:
        cx, cy = to_px(o.x_m, o.y_m)
        if o.shape == "cylinder":
            cv2.circle(
                img, (int(cx), int(cy)), max(1, int(round(o.radius_m * px_per_m))), _grey(o.rgb), -1, cv2.LINE_AA
            )
        else:
            ax, ay = to_px(o.x_m - o.size_x_m / 2, o.y_m + o.size_y_m / 2)
            bx, by = to_px(o.x_m + o.size_x_m / 2, o.y_m - o.size_y_m / 2)
            cv2.rectangle(img, (int(ax), int(ay)), (int(bx), int(by)), _grey(o.rgb), -1)
    gx, gy0 = to_px(world.goal_x_m, world.width_m / 2)
    _, gy1 = to_px(world.goal_x_m, -world.width_m / 2)
    cv2.line(img, (int(gx), int(gy0)), (int(gx), int(gy1)), (0, 0, 230), 2)
    sx, sy = to_px(world.start_x_m, world.start_y_m)
    h = np.radians(world.start_heading_deg)
    ex, ey = to_px(world.start_x_m + 1.5 * np.cos(h), world.start_y_m + 1.5 * np.sin(h))
    cv2.arrowedLine(img, (int(sx), int(sy)), (int(ex), int(ey)), (0, 140, 255), 2, tipLength=0.4)
    return img, to_px


def draw_trajectory(img: np.ndarray, to_px, xy: np.ndarray, colour, crashed: bool = False) -> None:
    if len(xy) < 2:
        return
    px, py = to_px(xy[:, 0], xy[:, 1])
    pts = np.stack([px, py], axis=1).reshape(-1, 1, 2)
    cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA)
    if crashed:
        cv2.drawMarker(img, (int(px[-1]), int(py[-1])), (0, 0, 255), cv2.MARKER_TILTED_CROSS, 14, 3)


def trajectories_figure(
    world: World, tracks: Sequence[tuple[str, np.ndarray, bool]], px_per_m: float = 10.0
) -> np.ndarray:
    """``world`` from above with one trajectory per (label, xy array, crashed), and a legend."""
    img, to_px = topdown(world, px_per_m)
    labels = []
    for i, (label, xy, crashed) in enumerate(tracks):
        colour = POLICY_COLOURS.get(label, _PALETTE[i % len(_PALETTE)])
        draw_trajectory(img, to_px, xy, colour, crashed)
        labels.append((label, colour))
    legend = np.full((22, img.shape[1], 3), 255, np.uint8)
    cv2.putText(legend, world.name, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    x = 12 + 9 * len(world.name)
    for label, colour in labels:
        cv2.line(legend, (x, 11), (x + 20, 11), colour, 3)
        cv2.putText(legend, label, (x + 25, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        x += 35 + 9 * len(label)
    return np.concatenate([legend, img], axis=0)


def write_png(path, img: np.ndarray) -> str:
    """Write ``img`` as PNG (atomically); returns the file's sha256."""

    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError(f"could not encode {path}")
    write_bytes(path, buf.tobytes())
    return sha256_bytes(buf.tobytes())


def stack_pictures(images: list[np.ndarray]) -> np.ndarray:
    w = max(i.shape[1] for i in images)
    pad = [np.pad(i, ((0, 6), (0, w - i.shape[1]), (0, 0)), constant_values=255) for i in images]
    return np.concatenate(pad, axis=0)


def write_flight_video(path: Path, world: World, frames: list) -> None:
    """Camera view (as flown, and as the network saw it) beside the map with position and command."""
    base, to_px = topdown(world, px_per_m=6.0)
    side = 192
    names = {0: "LEFT", 1: "RIGHT", 2: "STRAIGHT"}
    h = max(side, base.shape[0] + 40)
    width = 2 * side + base.shape[1] + 20
    with atomic_path(path) as tmp:
        vw = cv2.VideoWriter(str(tmp) + ".mp4", cv2.VideoWriter_fourcc(*"mp4v"), 15, (width, h))
        trail = []
        for rgb, seen, action, (x, y) in frames:
            canvas = np.full((h, width, 3), 255, np.uint8)
            canvas[:side, :side] = cv2.resize(rgb[:, :, ::-1], (side, side), interpolation=cv2.INTER_NEAREST)
            canvas[:side, side : 2 * side] = cv2.cvtColor(
                cv2.resize(seen, (side, side), interpolation=cv2.INTER_NEAREST), cv2.COLOR_GRAY2BGR
            )
            m = base.copy()
            trail.append((x, y))
            px, py = to_px(np.array(trail)[:, 0], np.array(trail)[:, 1])
            cv2.polylines(m, [np.stack([px, py], 1).reshape(-1, 1, 2)], False, (200, 80, 20), 2)
            cv2.circle(m, (int(px[-1]), int(py[-1])), 4, (0, 0, 255), -1)
            canvas[40 : 40 + m.shape[0], 2 * side + 20 : 2 * side + 20 + m.shape[1]] = m
            cv2.putText(
                canvas,
                f"command: {names[action]}",
                (2 * side + 20, 28),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.7,
                (0, 0, 0),
                2,
                cv2.LINE_AA,
            )
            vw.write(canvas)
        vw.release()
        Path(str(tmp) + ".mp4").replace(tmp)
