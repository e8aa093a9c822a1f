"""Pilots: who chooses the command at each tick.

Every pilot has ``reset()`` and ``act(obs, info) -> int`` (0 left, 1 right, 2 straight).

- ``ScriptedPilot`` knows the world's geometry (privileged) and flies like a careful
  human: it plans over smooth manoeuvres (with a cost for switching command only where
  ``pilot.weight_switch`` asks for one). It works from any pose, so it can also label the states a trained
  network visits (DAgger).
- A recorded keystroke file is replayed by ``avoid record`` from its schedule
  (``KeyRecording.schedule``, ``avoidcli/formats/keys.py``), not by a pilot object.
- ``StraightPilot`` always commands straight: the floor every policy is read against.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from avoidcli import LEFT, RIGHT, STRAIGHT
from avoidcli.config import PilotConfig, SimConfig
from avoidcli.formats.world import World
from avoidcli.sim.env import Flight, Pose, step_heading


class StraightPilot:
    name = "straight"

    def reset(self) -> None:
        pass

    def act(self, obs, info) -> int:
        return STRAIGHT


_OFFSET_CACHES: dict[tuple, object] = {}


class ScriptedPilot:
    """Receding-horizon choice among smooth manoeuvres, scored against the true geometry.

    Candidates: straight for the whole horizon, or left or right held for ``k`` ticks
    (``k`` in ``hold_ticks``) and then straight. Each is rolled out with the real
    dynamics; a rollout that hits something costs more the sooner it hits; otherwise
    it pays for clearance below ``safe_clearance_m``, for ending far from the
    corridor's axis or turned away from it, and (``weight_switch``, 0 by default) for
    switching command: without it the choice is a function of the state alone. The first
    command of the cheapest candidate is flown, and planning starts again next tick.
    """

    name = "scripted"

    def __init__(self, world: World, sim: SimConfig, cfg: PilotConfig | None = None):
        self.world = world
        self.sim = sim
        self.cfg = cfg or PilotConfig()
        self.geometry = world.geometry()
        self.horizon = max(1, int(round(self.cfg.horizon_s * sim.control_hz)))
        plans = [[STRAIGHT] * self.horizon]
        for command in (LEFT, RIGHT):
            for k in self.cfg.hold_ticks:
                k = min(k, self.horizon)
                plans.append([command] * k + [STRAIGHT] * (self.horizon - k))
        self.plans = np.array(plans, dtype=np.int64)  # (C, H)
        self.first = self.plans[:, 0]
        self.step_rad = math.radians(sim.heading_step_deg)
        self.limit_rad = math.radians(sim.heading_limit_deg)
        # Rollout shapes depend only on the heading and the dynamics: shared by every pilot
        # with the same dynamics and manoeuvres (an episode reuses most of the last one's).
        key = (sim.speed_mps, sim.control_hz, sim.heading_step_deg, sim.heading_limit_deg, self.plans.tobytes())
        cache = _OFFSET_CACHES.get(key)
        if cache is None:
            cache = _OFFSET_CACHES[key] = lru_cache(maxsize=8192)(self._offsets)
        self.offsets = cache
        self._heading_terms: dict[float, tuple] = {}
        self._turn_term = self.cfg.weight_turn * (self.first != STRAIGHT)
        self._switch_terms = {c: self.cfg.weight_switch * (self.first != c) for c in (LEFT, RIGHT, STRAIGHT)}
        self.last = STRAIGHT

    def reset(self) -> None:
        self.last = STRAIGHT

    def _offsets(self, heading_key: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Displacement (C, H) in x and y of every candidate from heading ``heading_key``,
        and the final heading (C,). Depends on the heading only, so it is cached."""
        h = np.full(len(self.plans), heading_key)
        dist = self.sim.speed_mps / self.sim.control_hz
        dx = np.empty(self.plans.shape)
        dy = np.empty(self.plans.shape)
        for t in range(self.horizon):
            h = step_heading(h, self.plans[:, t], self.step_rad, self.limit_rad)
            dx[:, t] = dist * np.cos(h)
            dy[:, t] = dist * np.sin(h)
        # Score every other tick: a step is speed/control_hz (0.13 m by default), and the
        # hit margin below covers the gap between two scored points.
        keep = np.arange(self.horizon)[self.horizon - 1::-2][::-1]
        # C order: the indexing above leaves them column-major, which slows every query ~1.5x
        return (np.ascontiguousarray(np.cumsum(dx, axis=1)[:, keep]), np.ascontiguousarray(np.cumsum(dy, axis=1)[:, keep]), h)

    def _terms(self, heading_key: float) -> tuple:
        """What the cost needs from the heading alone, cached per pilot: the rollouts'
        offsets, their largest x offset, and the end-heading term."""
        terms = self._heading_terms.get(heading_key)
        if terms is None:
            ox, oy, h_end = self.offsets(heading_key)
            terms = (ox, oy, float(ox.max()), self.cfg.weight_heading * (h_end / self.limit_rad) ** 2)
            self._heading_terms[heading_key] = terms
        return terms

    def choose(self, x: float, y: float, heading_rad: float) -> int:
        return int(self.first[int(np.argmin(self.costs(x, y, heading_rad)))])

    def costs(self, x: float, y: float, heading_rad: float) -> np.ndarray:
        """The cost of every candidate manoeuvre from this state (``self.first[k]`` is candidate k's
        first command); a candidate that hits something costs >= 100."""
        # Every array below is computed exactly as the plain formula would (same operations,
        # same order): the constant terms are cached, never pre-summed, so the bits and the
        # choices do not change with the caching.
        cfg = self.cfg
        ox, oy, ox_max, heading_term = self._terms(round(heading_rad, 9))
        px, py = x + ox, y + oy
        reach = self.sim.speed_mps * cfg.horizon_s + 2.0
        local = self.geometry.window(x - 1.0, x + reach)
        local.x_hi = np.inf  # the goal line comes before the end wall: never plan against it
        clearance = local.signed_distance(px, py) - self.sim.drone_radius_m  # (C, H)
        if x + ox_max >= self.world.goal_x_m:
            clearance = np.where(px >= self.world.goal_x_m, np.inf, clearance)
        hit = clearance <= self.sim.speed_mps / self.sim.control_hz  # see _offsets
        any_hit = hit.any(axis=1)
        n_scored = hit.shape[1]
        deficit = np.maximum(cfg.safe_clearance_m - clearance, 0.0)
        half_w = self.world.width_m / 2
        off_axis = np.maximum(np.abs(py[:, -1]) / half_w - cfg.center_band, 0.0)
        cost = (cfg.weight_clearance * (deficit ** 2).mean(axis=1)
                + cfg.weight_center * off_axis ** 2
                + heading_term
                + self._turn_term
                + self._switch_terms[self.last])
        if any_hit.any():
            first_hit = np.where(any_hit, hit.argmax(axis=1), n_scored)
            cost = np.where(any_hit, 100.0 + 100.0 * (n_scored - first_hit) / n_scored, cost)
        return cost

    def act(self, obs, info) -> int:
        self.last = self.choose(info["x_m"], info["y_m"], math.radians(info["heading_deg"]))
        return self.last

    def flown(self, command: int) -> None:
        """Told the command flown this tick where someone else flies (a network under DAgger, a
        noise burst): with ``switch_from: flown`` the next switch cost is reckoned from it."""
        if self.cfg.switch_from == "flown":
            self.last = int(command)


def fly_without_camera(world: World, sim: SimConfig, pilot_cfg: PilotConfig | None = None,
                       pose: Pose | None = None) -> Flight:
    """Fly the scripted pilot through ``world`` with no rendering; return the finished flight."""
    flight = Flight(world, sim)
    flight.reset(pose)
    pilot = ScriptedPilot(world, sim, pilot_cfg)
    while flight.outcome == "flying":
        flight.step(pilot.act(None, flight.info()))
    return flight
