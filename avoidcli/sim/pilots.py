"""Pilots: who chooses the command at each tick.

Every pilot has ``reset()`` and ``act(obs, info) -> int`` (0 left, 1 right, 2 straight).

- ``ScriptedPilot`` knows the world's geometry (privileged) and flies like a careful
  human: it plans over smooth manoeuvres (with a cost for switching command only where
  ``pilot.weight_switch`` asks for one). It works from any pose, so it can also label the states a trained
  network visits (DAgger).
- A recorded keystroke file is replayed by ``avoid record`` from its schedule
  (``KeyRecording.schedule``, ``avoidcli/formats/keys.py``), not by a pilot object.
- ``StraightPilot`` always commands straight: the floor every policy is read against.
- ``HumanlikePilot`` and ``GatedHumanlikePilot``: the scripted pilot flown as a person would
  (late and missed corrections; taking over from a network and handing back), the stand-in
  for a person in ``avoid fly --synthetic humanlike``.

``fly_scripted`` flies a pilot that needs no camera through a world, without rendering.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from avoidcli import LEFT, RIGHT, STRAIGHT
from avoidcli.config import PilotConfig, SimConfig
from avoidcli.formats.world import World
from avoidcli.sim.env import Flight, Pose, advance, step_heading
from avoidcli.sim.quadrotor import BodyState, ClosedLoopModel


class StraightPilot:
    name = "straight"

    def reset(self) -> None:
        pass

    def act(self, obs, info) -> int:
        return STRAIGHT


_OFFSET_CACHES: dict[tuple, object] = {}


def _scored(horizon: int) -> np.ndarray:
    """Which rollout ticks are scored: every other one, ending at the last. A step is speed/control_hz
    (0.13 m by default), and the pilot's hit margin covers the gap between two scored points."""
    return np.arange(horizon)[horizon - 1 :: -2][::-1]


class ScriptedPilot:
    """Receding-horizon choice among smooth manoeuvres, scored against the true geometry.

    Candidates: straight for the whole horizon, or left or right held for ``k`` ticks
    (``k`` in ``hold_ticks``) and then straight. Each is rolled out with the real
    dynamics; a rollout that hits something costs more the sooner it hits; otherwise
    it pays for clearance below ``safe_clearance_m``, for ending far from the
    corridor's axis or turned away from it, and (``weight_switch``, 0 by default) for
    switching command: without it the choice is a function of the state alone. The first
    command of the cheapest candidate is flown, and planning starts again next tick.

    Moving obstacles are known too: each rollout point is scored against them where they will
    be at its tick (the state's ``step`` plus the ticks rolled out), their true future positions.
    """

    name = "scripted"

    def __init__(self, world: World, sim: SimConfig, cfg: PilotConfig | None = None):
        self.world = world
        self.sim = sim
        self.cfg = cfg or PilotConfig()
        self.geometry = world.geometry()
        self.dt = 1.0 / sim.control_hz  # as the Flight's: a rollout tick's time is the simulator's
        self.horizon = max(1, int(round(self.cfg.horizon_s * sim.control_hz)))
        plans = [[STRAIGHT] * self.horizon]
        for command in (LEFT, RIGHT):
            for k in self.cfg.hold_ticks:
                k = min(k, self.horizon)
                plans.append([command] * k + [STRAIGHT] * (self.horizon - k))
        self.plans = np.array(plans, dtype=np.int64)  # (C, H)
        self.first = self.plans[:, 0]
        self.scored_ticks = _scored(self.horizon) + 1  # ticks from now to each scored rollout point
        self.step_rad = math.radians(sim.turn_step_deg)
        self.limit_rad = math.radians(sim.heading_limit_deg)
        # Rollout shapes depend only on the heading and the dynamics: shared by every pilot
        # with the same dynamics and manoeuvres (an episode reuses most of the last one's).
        key = (sim.speed_mps, sim.control_hz, sim.turn_step_deg, sim.heading_limit_deg, self.plans.tobytes())
        cache = _OFFSET_CACHES.get(key)
        if cache is None:
            cache = _OFFSET_CACHES[key] = lru_cache(maxsize=8192)(self._offsets)
        self.offsets = cache
        self._heading_terms: dict[float, tuple] = {}
        self._turn_term = self.cfg.weight_turn * (self.first != STRAIGHT)
        self._switch_terms = {c: self.cfg.weight_switch * (self.first != c) for c in (LEFT, RIGHT, STRAIGHT)}
        self.last = STRAIGHT
        # under quadrotor dynamics the rollouts go through the body's closed-loop model, from its state
        self.model = ClosedLoopModel(sim) if sim.dynamics == "quadrotor" else None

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
        keep = _scored(self.horizon)
        # C order: the indexing above leaves them column-major, which slows every query ~1.5x
        return (
            np.ascontiguousarray(np.cumsum(dx, axis=1)[:, keep]),
            np.ascontiguousarray(np.cumsum(dy, axis=1)[:, keep]),
            h,
        )

    def _terms(self, heading_key: float) -> tuple:
        """What the cost needs from the heading alone, cached per pilot: the rollouts'
        offsets, their largest x offset, and the end-heading term."""
        terms = self._heading_terms.get(heading_key)
        if terms is None:
            ox, oy, h_end = self.offsets(heading_key)
            terms = (ox, oy, float(ox.max()), self.cfg.weight_heading * (h_end / self.limit_rad) ** 2)
            self._heading_terms[heading_key] = terms
        return terms

    def _body_terms(self, x: float, y: float, heading_rad: float, body: BodyState | None) -> tuple:
        """``_terms`` under quadrotor dynamics: the rollouts through the closed-loop model from the body's
        state (steady flight along the heading where none is given), computed afresh each tick."""
        if body is None:
            body = BodyState.steady(self.sim.speed_mps, heading_rad)
        px, py, h_end, _ = self.model.rollout(self.plans, x, y, heading_rad, body)
        keep = _scored(self.horizon)
        ox, oy = np.ascontiguousarray(px[:, keep] - x), np.ascontiguousarray(py[:, keep] - y)
        return ox, oy, float(ox.max()), self.cfg.weight_heading * (h_end / self.limit_rad) ** 2

    def choose(self, x: float, y: float, heading_rad: float, step: int = 0, body: BodyState | None = None) -> int:
        return int(self.first[int(np.argmin(self.costs(x, y, heading_rad, step, body)))])

    def costs(self, x: float, y: float, heading_rad: float, step: int = 0, body: BodyState | None = None) -> np.ndarray:
        """The cost of every candidate manoeuvre from this state, ``step`` ticks into the flight (where
        the moving obstacles are; ``self.first[k]`` is candidate k's first command); a candidate that
        hits something costs >= 100. ``body``: the quadrotor's state beyond the pose (``planning_state``)."""
        # Every array below is computed exactly as the plain formula would (same operations,
        # same order): the constant terms are cached, never pre-summed, so the bits and the
        # choices do not change with the caching.
        cfg = self.cfg
        if self.model is None:
            ox, oy, ox_max, heading_term = self._terms(round(heading_rad, 9))
        else:
            ox, oy, ox_max, heading_term = self._body_terms(x, y, heading_rad, body)
        px, py = x + ox, y + oy
        reach = self.sim.speed_mps * cfg.horizon_s + 2.0
        local = self.geometry.window(x - 1.0, x + reach)
        local.x_hi = np.inf  # the goal line comes before the end wall: never plan against it
        if local.motion is None:
            clearance = local.signed_distance(px, py) - self.sim.drone_radius_m  # (C, H)
        else:  # each rollout point against the moving obstacles at its own future tick
            t = (step + self.scored_ticks) * self.dt
            clearance = local.signed_distance(px, py, t=t) - self.sim.drone_radius_m
        if x + ox_max >= self.world.goal_x_m:
            clearance = np.where(px >= self.world.goal_x_m, np.inf, clearance)
        hit = clearance <= self.sim.speed_mps / self.sim.control_hz  # see _offsets
        any_hit = hit.any(axis=1)
        n_scored = hit.shape[1]
        deficit = np.maximum(cfg.safe_clearance_m - clearance, 0.0)
        half_w = self.world.width_m / 2
        off_axis = np.maximum(np.abs(py[:, -1]) / half_w - cfg.center_band, 0.0)
        cost = (
            cfg.weight_clearance * (deficit**2).mean(axis=1)
            + cfg.weight_center * off_axis**2
            + heading_term
            + self._turn_term
            + self._switch_terms[self.last]
        )
        if any_hit.any():
            first_hit = np.where(any_hit, hit.argmax(axis=1), n_scored)
            cost = np.where(any_hit, 100.0 + 100.0 * (n_scored - first_hit) / n_scored, cost)
        return cost

    def act(self, obs, info) -> int:
        self.last = self.choose(*self.planning_state(info))
        return self.last

    def planning_state(self, info: dict) -> tuple[float, float, float, int]:
        """The state a command chosen now starts from: the drone's pose (x_m, y_m, heading in radians)
        and tick, or, under latency, the pose and tick after the commands queued before it
        (``info['pending']``) are flown, by the dynamics of ``Flight.step``. The queued ticks are the
        same for every candidate, so each rollout is the queue, then the candidate's horizon, scored
        from the queue's end (moving obstacles where they will be then). A state without a tick count
        is taken at time 0 (a static world's plan does not depend on it). Under quadrotor dynamics a fifth
        element, the body's state (``BodyState``), the queue flown through the closed-loop model."""
        x, y, heading = info["x_m"], info["y_m"], math.radians(info["heading_deg"])
        pending = info.get("pending", ())
        if self.model is not None:
            return self._body_planning_state(info, x, y, heading, pending)
        dist = self.sim.speed_mps * (1.0 / self.sim.control_hz)
        for command in pending:
            x, y, heading = advance(x, y, heading, command, self.step_rad, self.limit_rad, dist)
        return x, y, heading, info.get("step", 0) + len(pending)

    def _body_planning_state(self, info: dict, x: float, y: float, heading: float, pending: tuple) -> tuple:
        r = math.radians
        if "vx_mps" in info:
            body = BodyState(info["vx_mps"], info["vy_mps"], r(info["yaw_rate_dps"]), r(info["heading_ref_deg"]))
        else:  # a state without the body's (crash forensics' from a flight's record): steady flight along the heading
            body = BodyState.steady(self.sim.speed_mps, heading)
        if pending:
            px, py, h, after = self.model.rollout(np.array([pending], dtype=np.int64), x, y, heading, body)
            x, y, heading = float(px[0, -1]), float(py[0, -1]), float(h[0])
            body = BodyState(
                *(float(v[0]) for v in (after.vx_mps, after.vy_mps, after.yaw_rate_rad_s, after.heading_ref_rad))
            )
        return x, y, heading, info.get("step", 0) + len(pending), body

    def flown(self, command: int) -> None:
        """Told the command flown this tick where someone else flies (a network under DAgger, a
        noise burst): with ``switch_from: flown`` the next switch cost is reckoned from it."""
        if self.cfg.switch_from == "flown":
            self.last = int(command)


class HumanlikePilot:
    """The scripted pilot as a person would fly it, for studying human data without a human:
    it acts on what it saw ``reaction_ticks`` ago, and with chance ``miss_prob`` lets a new
    correction pass for ``miss_ticks`` (late or missed). Seeded: the same seed, the same flight.
    Files it writes say ``synthetic`` and are never a person's."""

    def __init__(
        self,
        world: World,
        sim: SimConfig,
        pilot: PilotConfig,
        seed: int = 0,
        reaction_ticks: int = 4,
        miss_prob: float = 0.05,
        miss_ticks: int = 6,
    ):
        self.inner = ScriptedPilot(world, sim, pilot)
        self.rng = np.random.default_rng(seed)
        self.reaction_ticks, self.miss_prob, self.miss_ticks = reaction_ticks, miss_prob, miss_ticks
        self.planned: list[int] = []
        self.current = STRAIGHT
        self.ignore = 0

    @property
    def description(self) -> str:
        return (
            f"humanlike pilot: scripted pilot with {self.reaction_ticks}-tick reaction, "
            f"misses {self.miss_prob:g} of corrections for {self.miss_ticks} ticks"
        )

    def act(self, info: dict) -> int:
        self.planned.append(self.inner.act(None, info))
        wanted = self.planned[-1 - self.reaction_ticks] if len(self.planned) > self.reaction_ticks else STRAIGHT
        if self.ignore > 0:
            self.ignore -= 1
        elif wanted != self.current:
            if wanted != STRAIGHT and self.rng.random() < self.miss_prob:
                self.ignore = self.miss_ticks  # a correction noticed late
            else:
                self.current = wanted
        return self.current


class GatedHumanlikePilot:
    """The human-like pilot watching a network fly, gated the way a person is (HG-DAgger's expert):
    it takes over once it notices danger, ``reaction_ticks`` after it arose, and hands back after
    ``clear_ticks`` ticks without danger with its keys released. Danger: the network's command is
    clearly worse than the best manoeuvre by the scripted pilot's cost (by ``margin``: a hit costs
    >= 100), or the clearance is below ``clearance_m``. In control it flies as ``HumanlikePilot``
    (late, sometimes missed corrections). Seeded; its files say ``synthetic``."""

    def __init__(
        self,
        world: World,
        sim: SimConfig,
        pilot: PilotConfig,
        seed: int = 0,
        reaction_ticks: int = 4,
        margin: float = 50.0,
        clearance_m: float = 0.3,
        clear_ticks: int = 15,
    ):
        self.hand = HumanlikePilot(world, sim, pilot, seed, reaction_ticks)
        self.judge = ScriptedPilot(world, sim, pilot)
        self.reaction_ticks, self.margin = reaction_ticks, margin
        self.clearance_m, self.clear_ticks = clearance_m, clear_ticks
        self.danger: list[bool] = []
        self.in_control, self.clear = False, 0

    @property
    def description(self) -> str:
        return (
            f"humanlike pilot gating a network: takes over {self.reaction_ticks} ticks after the network's command "
            f"costs {self.margin:g} more than the best (scripted cost) or clearance < {self.clearance_m:g} m, "
            f"hands back after {self.clear_ticks} clear ticks; in control: {self.hand.description}"
        )

    def act(self, info: dict, network_command: int) -> tuple[bool, int]:
        """Whether it is in control after this tick's look, and the key it holds (straight when not in control)."""
        key = self.hand.act(info)  # what it would steer now (its lag included), watched or not
        costs = self.judge.costs(*self.judge.planning_state(info))
        worse = costs[self.judge.first == network_command].min() - costs.min()
        self.danger.append(bool(worse > self.margin or info["clearance_m"] < self.clearance_m))
        noticed = len(self.danger) > self.reaction_ticks and self.danger[-1 - self.reaction_ticks]
        if not self.in_control:
            self.in_control, self.clear = noticed, 0
        else:
            self.clear = 0 if self.danger[-1] else self.clear + 1
            if self.clear >= self.clear_ticks and key == STRAIGHT:
                self.in_control = False
        return self.in_control, key if self.in_control else STRAIGHT


@dataclass
class ScriptedFlight:
    """A flight without a camera, finished: the simulator's ``Flight`` (outcome, steps, clearance),
    the command flown at each tick, and the path, the start first."""

    flight: Flight
    actions: list[int]
    xy: list[tuple[float, float]]

    @property
    def outcome(self) -> str:
        return self.flight.outcome


def fly_scripted(
    world: World, sim: SimConfig, pilot, pose: Pose | None = None, step: int = 0, pending: tuple | None = None
) -> ScriptedFlight:
    """Fly ``pilot`` (any pilot that needs no camera: scripted, straight) through ``world`` from
    ``pose`` (default: the world's start; at tick ``step`` with ``pending`` commands queued, see
    ``Flight.reset``) until the flight ends; nothing is rendered. The one camera-less flight:
    eval's baselines, crash forensics' rescues and gen-world's crossability check."""
    flight = Flight(world, sim)
    if pose is not None or step or pending is not None:
        flight.reset(pose, step, pending)
    actions, xy = [], [(flight.pose.x_m, flight.pose.y_m)]
    while flight.outcome == "flying":
        command = pilot.act(None, flight.info())
        flight.step(command)
        actions.append(command)
        xy.append((flight.pose.x_m, flight.pose.y_m))
    return ScriptedFlight(flight, actions, xy)
