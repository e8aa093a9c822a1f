"""Where the drone is and where it heads: the state the dynamics step, the camera renders from and the
pilots plan from."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Pose:
    x_m: float
    y_m: float
    heading_rad: float
