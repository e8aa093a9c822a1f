"""A world's exact geometry: signed distances from points to its walls and obstacles (cylinders and
boxes), for the simulator's collision check, the scripted pilot's planning and the start's clearance;
``window`` restricts it to the obstacles near a stretch of the corridor, ``at`` gives the moving
obstacles' positions at a time (``path_y``: each goes back and forth along y at a set speed)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def path_y(u0, lo, span, speed, t):
    """The y of an obstacle going back and forth between ``lo`` and ``lo + span`` at ``speed`` m/s,
    ``t`` seconds after it stood at ``u0`` metres along its round trip (0 at ``lo`` heading up,
    ``span`` at the top, back down to ``2 span``): a triangle wave, a pure function of time, so every
    flier, the renderer and the planner see an obstacle at the same place at the same tick."""
    u = np.mod(u0 + speed * t, 2.0 * span)
    return lo + np.where(u <= span, u, 2.0 * span - u)


@dataclass
class Geometry:
    """The world as arrays, for exact vectorised distance queries.

    ``signed_distance(x, y)`` is the distance in metres from points to the nearest
    surface (obstacle or wall), negative inside an obstacle. The simulator's
    collision test, ``info['clearance_m']`` and the scripted pilot all use it.

    Every obstacle is a rounded rectangle (centre x, centre y, half size x, half size y,
    corner radius): a box has radius 0, a cylinder of radius r is a 'box' of half size r
    rounded by r. One formula then serves both, sorted by x for window queries.
    """

    shapes: np.ndarray  # (N, 5): cx, cy, hx, hy, r
    y_lo: float
    y_hi: float
    x_lo: float
    x_hi: float
    # (N, 4) per shape u0, lo, span, speed of its path (path_y; a static shape: lo = cy, span 1, speed 0,
    # which path_y maps to cy exactly), or None when nothing moves. cy is each shape's y at time 0: the
    # queries without a time (and point_distance) measure then
    motion: np.ndarray | None = None

    def __post_init__(self) -> None:
        # The largest x half-extent, so a window query is a binary search on the sorted x (obstacles move
        # along y only, so the x order holds at every time).
        self._reach = float(self.shapes[:, 2].max()) if len(self.shapes) else 0.0

    def window(self, x0: float, x1: float) -> "Geometry":
        """Only the obstacles that reach into x in [x0, x1]: O(log n) in the map's obstacles,
        so queries cost the same on a 1 km map as on a 50 m one."""
        i0, i1 = np.searchsorted(self.shapes[:, 0], [x0 - self._reach, x1 + self._reach])
        g = Geometry.__new__(Geometry)
        g.shapes = self.shapes[i0:i1]
        g.y_lo, g.y_hi, g.x_lo, g.x_hi, g._reach = self.y_lo, self.y_hi, self.x_lo, self.x_hi, self._reach
        g.motion = self.motion[i0:i1] if self.motion is not None else None
        return g

    def _cy(self, t) -> np.ndarray:
        """The shapes' centre y at time(s) ``t`` (s): (N, *shape of t)."""
        m = self.motion.T.reshape(4, -1, *([1] * np.ndim(t)))
        return path_y(m[0], m[1], m[2], m[3], np.asarray(t, dtype=np.float64))

    def at(self, t: float) -> "Geometry":
        """The geometry at time ``t`` (s): every moving shape where its path has it then, nothing moving.
        A geometry without motion is itself."""
        if self.motion is None:
            return self
        g = Geometry.__new__(Geometry)
        g.shapes = self.shapes.copy()
        g.shapes[:, 1] = self._cy(float(t))
        g.y_lo, g.y_hi, g.x_lo, g.x_hi, g._reach = self.y_lo, self.y_hi, self.x_lo, self.x_hi, self._reach
        g.motion = None
        return g

    def signed_distance(self, x: np.ndarray, y: np.ndarray, walls: bool = True, t=None) -> np.ndarray:
        """With ``t`` (seconds, broadcastable against ``x``: one time per point, a planner's rollout
        ticks), each point is measured against the moving shapes where they are at its own time."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if t is not None and self.motion is not None and np.ndim(t) == 0:
            return self.at(float(t)).signed_distance(x, y, walls)
        if x.ndim == 0 and y.ndim == 0:
            return np.float64(self.point_distance(float(x), float(y), walls))
        if walls:
            d = np.minimum(y - self.y_lo, self.y_hi - y)
            d = np.minimum(d, x - self.x_lo)
            if np.isfinite(self.x_hi):
                d = np.minimum(d, self.x_hi - x)
        else:
            d = np.full(np.broadcast(x, y).shape, np.inf)
        if len(self.shapes):
            # Shapes run along the first axis: numpy reduces over a leading axis element-wise,
            # many times faster than over a short trailing one (the pilot's queries are
            # a few hundred points against a handful of shapes).
            s = self.shapes.T.reshape(5, -1, *([1] * x.ndim))
            cx, cy, hx, hy, r = s
            if t is not None and self.motion is not None:
                t = np.asarray(t, dtype=np.float64)
                cy = self._cy(t.reshape((1,) * (x.ndim - t.ndim) + t.shape))  # (N, ...) against x's axes
            qx = np.abs(x - cx)
            qx -= hx - r
            qy = np.abs(y - cy)
            qy -= hy - r
            inside = np.minimum(np.maximum(qx, qy), 0.0)
            np.maximum(qx, 0.0, out=qx)
            np.maximum(qy, 0.0, out=qy)
            qx *= qx
            qy *= qy
            qx += qy
            np.sqrt(qx, out=qx)  # the distance outside the rectangle's rounded corners
            qx += inside
            qx -= r
            d = np.minimum(d, qx.min(axis=0))
        return d

    def point_distance(self, x: float, y: float, walls: bool = True) -> float:
        """``signed_distance`` of one point in plain floats: the same IEEE operations in the
        same order, so the same bits, at a fraction of the cost (the simulator asks every tick)."""
        d = min(y - self.y_lo, self.y_hi - y, x - self.x_lo) if walls else math.inf
        if walls and math.isfinite(self.x_hi):
            d = min(d, self.x_hi - x)
        for cx, cy, hx, hy, r in self.shapes.tolist():
            qx = abs(x - cx) - (hx - r)
            qy = abs(y - cy) - (hy - r)
            inside = min(max(qx, qy), 0.0)
            qx = max(qx, 0.0)
            qy = max(qy, 0.0)
            d = min(d, math.sqrt(qx * qx + qy * qy) + inside - r)
        return d
