"""Where the drone is and where it heads: the state the dynamics step, the camera renders from and the
pilots plan from."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Pose:
    x_m: float
    y_m: float
    heading_rad: float

    def moved_back(self, dist_m: float) -> Pose:
        """Where a drone at this pose was ``dist_m`` metres earlier along its heading (its heading kept):
        the pose a tick before the first frame, for a drone that is already flying there."""
        return Pose(
            self.x_m - dist_m * math.cos(self.heading_rad),
            self.y_m - dist_m * math.sin(self.heading_rad),
            self.heading_rad,
        )
