"""The simulator: the paper's drone dynamics, exact collision, and a headless PyBullet camera.

``Flight`` is the drone without a camera (used by gen-world's crossability check and
the scripted pilot's tests); ``AvoidEnv`` is the Gymnasium environment that adds the
PyBullet camera and is what record and eval fly.
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from avoidcli import STRAIGHT
from avoidcli.config import SimConfig
from avoidcli.formats.world import World, load_world
from avoidcli.sim.pose import Pose, step_heading
from avoidcli.sim.quadrotor import Gusts, Quadrotor
from avoidcli.sim.render import Renderer
from avoidcli.sim.sensor import Sensor, world_key

#: Episode outcomes, as stored in episode files and results.
FLYING, CRASH, SUCCESS, TIMEOUT = "flying", "crash", "success", "timeout"


# --------------------------------------------------------------------- dynamics
def advance(x_m: float, y_m: float, heading_rad: float, action: int, step_rad: float, limit_rad: float, dist_m: float):
    """One tick of the drone's dynamics: the heading rule, then ``dist_m`` along the new heading.
    The one copy of it: the flight steps with it, the scripted pilot plans through a latency queue
    with it (``ScriptedPilot.planning_state``)."""
    h = step_heading(float(heading_rad), int(action), step_rad, limit_rad)
    return x_m + dist_m * math.cos(h), y_m + dist_m * math.sin(h), h


class Flight:
    """One drone flying one world at constant speed and altitude, without a camera.

    Each ``step(action)`` is one control tick (1 / control_hz seconds): the heading
    is updated by the paper's rule, then the drone moves ``speed * dt`` along it.
    The outcome is checked after the move: clearance <= 0 is a crash, x >= goal_x
    is a success, and more than ``max_steps`` ticks is a timeout. The clearance is taken
    against every moving obstacle where it is at that tick (``t_s``, ``steps / control_hz``).

    With ``sim.latency_ticks`` k, the command given at tick t steers at tick t + k: the
    commands wait in a queue that starts each flight holding k straights (the start command).
    The one place the dynamics are stepped, so every flier (a network in eval, the scripted
    pilot in record, a person in avoid fly) flies with the same delay.

    With ``sim.dynamics: quadrotor`` the command steers a body instead (``avoidcli.sim.quadrotor``): it
    moves the controller's heading reference by the same rule, and the body, its controller and the
    wind of the episode (``Gusts``, from the world and ``reset``'s ``seed``) fly the tick; the pose
    then carries the body's height and attitude, and touching the ground (height below the drone's
    radius) is a crash too. A reset puts the body in steady flight at the pose, trimmed for the wind there.
    """

    def __init__(self, world: World, sim: SimConfig):
        self.world = world
        self.sim = sim
        self.geometry = world.geometry()
        self.dt = 1.0 / sim.control_hz
        self.step_rad = math.radians(sim.turn_step_deg)
        self.limit_rad = math.radians(sim.heading_limit_deg)
        crossing_s = (world.goal_x_m - world.start_x_m) / sim.speed_mps
        self.max_steps = int(math.ceil(sim.time_limit_factor * crossing_s * sim.control_hz))
        self.body = Quadrotor(sim) if sim.dynamics == "quadrotor" else None
        self.reset()

    def reset(
        self, pose: Pose | None = None, step: int = 0, pending: tuple[int, ...] | None = None, seed: int = 0
    ) -> None:
        """Start at ``pose`` (default: the world's start) at tick ``step`` (where the moving obstacles
        are, and the time limit counts from), with ``pending`` commands queued under latency (default:
        k straights): crash forensics puts the teacher in the drone's place mid-flight this way.
        ``seed``: the episode's (its gusts, under quadrotor dynamics)."""
        w = self.world
        self.pose = pose or Pose(w.start_x_m, w.start_y_m, math.radians(w.start_heading_deg))
        self.pose.heading_rad = float(np.clip(self.pose.heading_rad, -self.limit_rad, self.limit_rad))
        if self.body is not None:  # trimmed for the wind it starts in
            self.gusts = Gusts(self.sim, world_key(w.sha256), seed)
            self.body.reset(self.pose, wind=self.gusts.at(step))
            self.pose = self.body.pose
        self.steps = step
        if pending is not None and len(pending) != self.sim.latency_ticks:
            raise ValueError(f"{len(pending)} commands pending under a latency of {self.sim.latency_ticks} ticks")
        # commands given, not yet steering
        self.pending = deque([STRAIGHT] * self.sim.latency_ticks if pending is None else pending)
        self.clearance_m = self._clearance()
        self.min_clearance_m = self.clearance_m
        self.outcome = CRASH if self.clearance_m <= 0 else FLYING

    @property
    def t_s(self) -> float:
        """Seconds into the flight: where the moving obstacles are (``Geometry.at``, the renderer)."""
        return self.steps * self.dt

    def _clearance(self) -> float:
        # No obstacle farther along x than the side walls' distance can be the nearest surface.
        x, reach = self.pose.x_m, self.world.width_m / 2
        # at this tick's time: a moving obstacle is checked where it is now, not where it started
        local = self.geometry.window(x - reach, x + reach).at(self.t_s)
        d = local.signed_distance(np.array(x), np.array(self.pose.y_m))
        return float(d) - self.sim.drone_radius_m

    def step(self, action: int) -> str:
        if self.outcome != FLYING:
            raise RuntimeError("step() after the flight ended; call reset()")
        p = self.pose
        if self.pending:  # latency: the command given k ticks ago steers now
            self.pending.append(int(action))
            action = self.pending.popleft()
        if self.body is None:
            self.pose = Pose(
                *advance(
                    p.x_m, p.y_m, p.heading_rad, action, self.step_rad, self.limit_rad, self.sim.speed_mps * self.dt
                )
            )
        else:
            self.body.tick(action, self.gusts.at(self.steps))
            self.pose = self.body.pose
        self.steps += 1
        self.clearance_m = self._clearance()
        self.min_clearance_m = min(self.min_clearance_m, self.clearance_m)
        if self.clearance_m <= 0 or (self.body is not None and self.pose.z_m < self.sim.drone_radius_m):
            self.outcome = CRASH
        elif self.pose.x_m >= self.world.goal_x_m:
            self.outcome = SUCCESS
        elif self.steps >= self.max_steps:
            self.outcome = TIMEOUT
        return self.outcome

    def info(self) -> dict[str, Any]:
        p = self.pose
        info = {
            "x_m": p.x_m,
            "y_m": p.y_m,
            "heading_deg": math.degrees(p.heading_rad),
            "clearance_m": self.clearance_m,
            "min_clearance_m": self.min_clearance_m,
            "progress_m": p.x_m - self.world.start_x_m,
            "step": self.steps,
            "t_s": self.t_s,
            "outcome": self.outcome,
            # the field's convention (SB3, imitation, Minari): booleans beside the outcome string
            "is_success": self.outcome == SUCCESS,
            "is_crash": self.outcome == CRASH,
        }
        if self.pending:  # latency: what will steer before a command given now does (the scripted pilot plans
            info["pending"] = tuple(self.pending)  # from there); absent without latency, as before
        if self.body is not None:  # the body's state (the scripted pilot plans from it too); absent when kinematic
            b = self.body
            info.update(
                z_m=p.z_m,
                roll_deg=math.degrees(p.roll_rad),
                pitch_deg=math.degrees(p.pitch_rad),
                vx_mps=b.v[0],
                vy_mps=b.v[1],
                yaw_rate_dps=math.degrees(b.yaw_rate),
                heading_ref_deg=math.degrees(b.heading_ref),
                wind_mps=self.gusts.at(self.steps),
            )
        return info


# -------------------------------------------------------------------------- env
def jittered_start(world: World, sim: SimConfig, rng, start: tuple, jitter: tuple) -> tuple[float, float, float]:
    """``start`` (x_m, y_m, heading_deg) moved sideways by up to ``jitter[0]`` m (kept 0.5 m clear of
    the walls) and turned by up to ``jitter[1]`` degrees, drawn from ``rng`` in that order."""
    x, y, hdeg = start
    jy, jh = jitter
    free = world.width_m / 2 - sim.drone_radius_m - 0.5
    y = float(np.clip(y + rng.uniform(-jy, jy), -free, free))
    return x, y, hdeg + float(rng.uniform(-jh, jh))


class AvoidEnv(gym.Env):
    """Fly a drone through a world of obstacles with one forward camera.

    ## Worlds
    ``AvoidEnv(world)`` flies one world (a ``World`` or a world file). With ``world_source``
    instead, each reset draws one: ``reset(seed=s)`` flies ``world_source(s)``, and a reset
    without a seed draws the index from the env's seeded rng, so vector envs' automatic resets
    keep drawing new worlds deterministically. ``gym.make("avoid/Avoid-v0")`` with no world
    (``avoidcli.sim.worldgen.make_env``) draws gen-world's: index ``s`` of ``kind`` (``"test"``
    corridors or ``"train"`` arenas), byte for byte what ``avoid gen-world`` writes, from a
    ``config`` and ``overrides`` (``KEY=VALUE`` as ``--set`` takes them).

    ## Action space
    ``Discrete(3)``: 0 left (heading += step, up to the limit), 1 right (heading -= step),
    2 straight (heading returns towards 0 by one step). One action per control tick
    (``sim.control_hz``, 15 Hz by default). Under ``sim.dynamics: quadrotor`` the action moves the
    controller's heading reference by that rule and the body follows (``avoidcli.sim.quadrotor``).

    ## Observation space
    ``Box(0, 255, (camera.height, camera.width, 3), uint8)``: the RGB frame of the
    forward camera at the drone's pose, rendered headlessly by PyBullet's TinyRenderer
    (through fog and the sensor model where ``sim`` sets them: ``avoidcli.sim.sensor``, its
    draws seeded by the world and the reset's seed);
    ``(3, height, width)`` with ``channels_first=True`` (what Stable-Baselines3's CNN
    policies take). ``avoidcli.sim.wrappers.NetworkView`` gives what avoid's network sees. With
    ``sim.privileged_flow`` (a diagnostic) twice as wide: the true image motion beside the frame.

    ## Starting state
    The world's start pose. ``start_jitter=(y_m, heading_deg)`` draws the start y and
    heading uniformly within those bounds around it on every reset, from the env's seeded
    rng (automatic resets included). ``reset(options={"start": (x_m, y_m, heading_deg)})``
    sets another start; ``options={"jitter": (y_m, heading_deg)}`` jitters one reset.

    ## Reward
    Metres of progress along the map per tick; -10 on a crash. (Imitation does not
    use it; it is there for RL users.)

    ## Episode end
    Terminated on a crash (clearance to any obstacle or wall <= 0) or on crossing the
    goal line (success). Truncated after ``time_limit_factor`` times the straight-line
    crossing time.

    ## Info
    ``x_m, y_m, heading_deg`` (pose), ``clearance_m`` (distance to the nearest surface
    minus the drone's radius), ``min_clearance_m``, ``progress_m``, ``step``, ``t_s``,
    ``outcome`` ('flying', 'crash', 'success' or 'timeout'), ``is_success`` and
    ``is_crash`` (booleans), ``world`` (its name) and ``world_sha256``. With ``sim.latency_ticks``
    k > 0 also ``pending``: the k commands given and not yet steering, the next to steer first. Under
    ``sim.dynamics: quadrotor`` also the body's ``z_m``, ``roll_deg``, ``pitch_deg``, ``vx_mps``,
    ``vy_mps``, ``yaw_rate_dps``, ``heading_ref_deg`` and ``wind_mps`` (the next tick's wind, x and y).

    ## Expert
    ``expert_command()`` gives the scripted pilot's command at the current state (with the env
    that ``gym.make`` builds), the labeller of DAgger and of avoid's demonstrations.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(
        self,
        world: World | str | Path | None = None,
        sim: SimConfig | None = None,
        render_mode: str | None = None,
        *,
        world_source: Callable[[int], World] | None = None,
        start_jitter: tuple[float, float] | None = None,
        channels_first: bool = False,
        expert: Callable[[World, SimConfig], Any] | None = None,
    ):
        # expert(world, sim) -> a pilot with act(obs, info) and flown(command): the labeller that
        # expert_command() asks (make_env gives the scripted pilot), built once per world
        # world_source(index) -> World: a world per reset (avoidcli.sim.worldgen.make_env gives gen-world's)
        if (world is None) == (world_source is None):
            raise ValueError(
                "AvoidEnv flies a world (a World or a world file) or draws one per reset from "
                "world_source, not both or neither; gym.make('avoid/Avoid-v0') with no world draws "
                "gen-world's"
            )
        if world is not None and not isinstance(world, World):
            world = load_world(world)
        self.world_source = world_source
        self.expert_factory, self._expert, self._last_info = expert, None, None
        self.world = world
        self.sim = sim or SimConfig()
        self.render_mode = render_mode
        self.start_jitter = tuple(start_jitter) if start_jitter else None
        self.channels_first = channels_first
        self.metadata = {**self.metadata, "render_fps": self.sim.control_hz}
        cam = self.sim.camera
        width = cam.width * (2 if self.sim.privileged_flow else 1)  # the flow image beside the frame
        shape = (3, cam.height, width) if channels_first else (cam.height, width, 3)
        self.observation_space = gym.spaces.Box(0, 255, shape, dtype=np.uint8)
        self.action_space = gym.spaces.Discrete(3)
        self.flight = Flight(world, self.sim) if world is not None else None
        self.renderer: Renderer | None = None
        self.flow_scans = False  # whether flow_scan() will be asked (record.flow_scan): the renderer then segments
        self._last_pose = None  # the pose a tick before the observation's (flow_scan's camera motion)
        self.sensor = Sensor(self.sim)  # every frame comes through it: the one place the camera's effects live
        self._frame: np.ndarray | None = None
        self._world_sha256 = world.sha256 if world is not None else None  # once per world, not per tick

    def _observe(self) -> np.ndarray:
        if self.renderer is None:
            self.renderer = Renderer(self.world, self.sim)
        self.renderer.segmentation = self.renderer.segmentation or self.flow_scans
        if not self.sensor.started:  # a frame before the first reset
            self.sensor.start(self._world_sha256, 0, self.flight.pose)
        self.renderer.move_obstacles(self.flight.t_s)  # the camera sees a moving obstacle where it is now
        self._frame = self.sensor.capture(self.renderer, self.flight.pose)
        return np.ascontiguousarray(self._frame.transpose(2, 0, 1)) if self.channels_first else self._frame

    def _info(self) -> dict[str, Any]:
        return {**self.flight.info(), "world": self.world.name, "world_sha256": self._world_sha256}

    def depth_scan(self) -> np.ndarray:
        """The depth scan (``Renderer.depth_scan``) of the last observation: (width,) float32 metres."""
        return self.renderer.depth_scan()

    def flow_scan(self) -> np.ndarray:
        """The flow scan (``Renderer.flow_scan``) of the last observation, (width,) float32 pixels a tick:
        the camera's motion over the tick before it (at the start, the tick it came in at)."""
        if not self.flow_scans:
            raise RuntimeError("flow_scan() of an env made without flow_scans = True (the renderer must segment)")
        p = self.flight.pose
        # at the first frame the drone is already flying, as the sensor takes it
        last = self._last_pose or p.moved_back(self.sim.speed_mps / self.sim.control_hz)
        return self.renderer.flow_scan(p, last, self.flight.t_s, 1.0 / self.sim.control_hz)

    def _draw_world(self, seed: int | None) -> None:
        """The source's world of index ``seed`` (or of one drawn from the env's rng), its scene built anew."""
        index = int(seed) if seed is not None else int(self.np_random.integers(2**31 - 1))
        self.world = self.world_source(index)
        self._world_sha256 = self.world.sha256
        self.flight = Flight(self.world, self.sim)
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        if self.world_source is not None:
            self._draw_world(seed)
        w = self.world
        x, y, hdeg = w.start_x_m, w.start_y_m, w.start_heading_deg
        if "start" in options:
            x, y, hdeg = options["start"]
        jitter = options.get("jitter", self.start_jitter)
        if jitter:
            x, y, hdeg = jittered_start(w, self.sim, self.np_random, (x, y, hdeg), jitter)
        episode_seed = 0
        if self.sensor.active or self.sim.wind.blows:  # the episode's draws: from the reset's seed, else one
            episode_seed = int(seed) if seed is not None else int(self.np_random.integers(2**63 - 1))  # from the rng
        self.flight.reset(Pose(float(x), float(y), math.radians(hdeg)), seed=episode_seed)
        self._last_pose = None
        if self.sensor.active:
            self.sensor.start(self._world_sha256, episode_seed, self.flight.pose)
        if self._expert is not None:
            if self._expert.world is self.world:
                self._expert.reset()
            else:
                self._expert = None  # another world: built again when asked
        self._last_info = self._info()
        return self._observe(), self._last_info

    def step(self, action):
        if self.flight is None:
            raise RuntimeError("step() before reset(): this env draws its world on reset")
        if not (isinstance(action, (int, np.integer)) and 0 <= action <= 2) and not self.action_space.contains(action):
            raise ValueError(f"action must be 0 (left), 1 (right) or 2 (straight), got {action!r}")
        x0, self._last_pose = self.flight.pose.x_m, self.flight.pose
        outcome = self.flight.step(int(action))
        reward = self.flight.pose.x_m - x0 - (10.0 if outcome == CRASH else 0.0)
        terminated = outcome in (CRASH, SUCCESS)
        truncated = outcome == TIMEOUT
        if self._expert is not None:
            self._expert.flown(int(action))
        self._last_info = self._info()
        return self._observe(), float(reward), terminated, truncated, self._last_info

    def expert_command(self) -> int:
        """The expert's command (0 left, 1 right, 2 straight) at the drone's current state: what it would fly
        now. A method of the env, so that vector envs in other processes answer it (``env_method`` in
        Stable-Baselines3, ``call`` in Gymnasium) and DAgger's expert needs no reach into a sub-env."""
        if self.expert_factory is None:
            raise RuntimeError(
                "this env has no expert: make it with gym.make('avoid/Avoid-v0'), which gives the "
                "scripted pilot, or pass expert="
            )
        if self._last_info is None:
            raise RuntimeError("expert_command() before reset()")
        if self._expert is None:
            self._expert = self.expert_factory(self.world, self.sim)
            self._expert.reset()
        return int(self._expert.act(None, self._last_info))

    def render(self):
        if self.render_mode == "rgb_array":
            if self._frame is None:
                self._observe()
            return self._frame
        return None

    def close(self):
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None
