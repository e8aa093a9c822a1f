"""A moving obstacle's path in the world format (version 3): straight back and forth across the corridor.

An obstacle with a ``motion`` field goes back and forth along y between ``y_lo_m`` and ``y_hi_m`` at
``speed_mps``, turning at each end; its file's ``y_m`` is where it stands at time 0 and ``direction``
(+1 up towards ``y_hi_m``, -1 down) the way it goes then, which is its phase. Its position is a pure
function of the time, ``tick / control_hz`` seconds into a flight (``Motion.y_at``,
``avoidcli.formats.geometry.path_y``), so a flight in it is as deterministic as one in a static world::

    - {shape: cylinder, x_m: 30.0, y_m: -1.2, radius_m: 0.4, height_m: 2.6, rgb: [0.2, 0.2, 0.2],
       motion: {y_lo_m: -3.5, y_hi_m: 3.5, speed_mps: 0.8, direction: 1}}
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from avoidcli.errors import AvoidError
from avoidcli.formats.geometry import path_y

MAX_SPEED_MPS = 20.0  # faster than any drone here flies: a larger value is a typo


@dataclass
class Motion:
    y_lo_m: float  # the lower end of the path (the obstacle's centre turns there)
    y_hi_m: float  # the upper end
    speed_mps: float  # along the path, constant
    direction: int  # +1: moving towards y_hi_m at time 0; -1: towards y_lo_m

    def to_dict(self) -> dict:
        return {"y_lo_m": self.y_lo_m, "y_hi_m": self.y_hi_m, "speed_mps": self.speed_mps, "direction": self.direction}

    @property
    def span_m(self) -> float:
        return self.y_hi_m - self.y_lo_m

    def u0(self, y0: float) -> float:
        """Where along its round trip (``path_y``'s ``u0``) an obstacle at ``y0`` at time 0 is."""
        up = y0 - self.y_lo_m
        return up if self.direction > 0 else 2.0 * self.span_m - up

    def y_at(self, y0: float, t_s: float) -> float:
        """The y of an obstacle that stood at ``y0`` at time 0, ``t_s`` seconds later."""
        return float(path_y(self.u0(y0), self.y_lo_m, self.span_m, self.speed_mps, t_s))

    def row(self, y0: float) -> tuple[float, float, float, float]:
        """The obstacle's row of ``Geometry.motion``: u0, lo, span, speed."""
        return (self.u0(y0), self.y_lo_m, self.span_m, self.speed_mps)


def _number(d: dict, key: str, where: str, src: str, error: type[AvoidError]) -> float:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise error(f"{src}: field '{where}{key}' must be a number, got {v!r}")
    return float(v)


def motion_from_dict(d: Any, y0: float, half_width: float, where: str, src: str, error: type[AvoidError]) -> Motion:
    """``obstacles[i].motion`` of a world file, checked: a path inside the walls through ``y0``, a speed."""
    if not isinstance(d, dict):
        raise error(f"{src}: field '{where}' must be a mapping, got {type(d).__name__}")
    w = where + "."
    unknown = sorted(set(d) - {"y_lo_m", "y_hi_m", "speed_mps", "direction"})
    if unknown:
        raise error(f"{src}: field '{w}{unknown[0]}' is not part of a motion (y_lo_m, y_hi_m, speed_mps, direction)")
    m = Motion(
        _number(d, "y_lo_m", w, src, error),
        _number(d, "y_hi_m", w, src, error),
        _number(d, "speed_mps", w, src, error),
        d.get("direction"),
    )
    if m.direction not in (1, -1) or isinstance(m.direction, bool):
        raise error(f"{src}: field '{w}direction' must be 1 (towards y_hi_m) or -1, got {m.direction!r}")
    if not -half_width <= m.y_lo_m < m.y_hi_m <= half_width:
        raise error(
            f"{src}: field '{where}' path [{m.y_lo_m:g}, {m.y_hi_m:g}] must have y_lo_m < y_hi_m, both within "
            f"the walls (|y| <= {half_width:g}); fix its ends"
        )
    if not m.y_lo_m <= y0 <= m.y_hi_m:
        raise error(f"{src}: field '{where}' path [{m.y_lo_m:g}, {m.y_hi_m:g}] must hold the obstacle's y_m ({y0:g})")
    if not 0 < m.speed_mps <= MAX_SPEED_MPS:
        raise error(f"{src}: field '{w}speed_mps' must lie in (0, {MAX_SPEED_MPS:g}] m/s, got {m.speed_mps:g}")
    return m
