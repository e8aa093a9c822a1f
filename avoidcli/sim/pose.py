"""Where the drone is and where it heads: the state the dynamics step, the camera renders from and the
pilots plan from, and the paper's rule that moves the heading (the kinematic drone's, and the quadrotor
controller's heading reference)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from avoidcli import LEFT, RIGHT


@dataclass
class Pose:
    x_m: float
    y_m: float
    heading_rad: float
    # a body's attitude and height (sim.dynamics quadrotor); None and 0: the kinematic drone, level at
    # sim.altitude_m
    z_m: float | None = None
    roll_rad: float = 0.0  # positive: the right side down
    pitch_rad: float = 0.0  # positive: the nose down

    @property
    def level(self) -> bool:
        """Whether the camera sees from the kinematic drone's place: level, at the fixed altitude."""
        return self.z_m is None and self.roll_rad == 0.0 and self.pitch_rad == 0.0

    def moved_back(self, dist_m: float) -> Pose:
        """Where a drone at this pose was ``dist_m`` metres earlier along its heading (its heading and
        attitude kept): the pose a tick before the first frame, for a drone that is already flying there."""
        return dataclasses.replace(
            self,
            x_m=self.x_m - dist_m * math.cos(self.heading_rad),
            y_m=self.y_m - dist_m * math.sin(self.heading_rad),
        )


def step_heading(heading: np.ndarray | float, action: np.ndarray | int, step: float, limit: float):
    """The paper's heading rule, vectorised: left/right turn by ``step`` up to +-``limit``;
    straight returns the heading towards 0 by ``step`` (and lands exactly on 0)."""
    if isinstance(heading, float) and isinstance(action, int):  # one drone: plain floats are 10x faster
        if action == LEFT:
            return min(heading + step, limit)
        if action == RIGHT:
            return max(heading - step, -limit)
        return heading - math.copysign(min(abs(heading), step), heading) if heading else 0.0
    h = np.asarray(heading, dtype=np.float64)
    a = np.asarray(action)
    left = np.minimum(h + step, limit)
    right = np.maximum(h - step, -limit)
    straight = h - np.sign(h) * np.minimum(np.abs(h), step)
    return np.where(a == LEFT, left, np.where(a == RIGHT, right, straight))
