"""The simulator: the paper's drone dynamics, exact collision, and a headless PyBullet camera.

``Flight`` is the drone without a camera (used by gen-world's crossability check and
the scripted pilot's tests); ``AvoidEnv`` is the Gymnasium environment that adds the
PyBullet camera and is what record and eval fly.
"""

from __future__ import annotations

import atexit
import copy
import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from avoidcli import LEFT, RIGHT
from avoidcli.config import SimConfig
from avoidcli.formats.world import World, load_world
from avoidcli.util.quiet import import_pybullet

pb = import_pybullet()

#: Episode outcomes, as stored in episode files and results.
FLYING, CRASH, SUCCESS, TIMEOUT = "flying", "crash", "success", "timeout"


# --------------------------------------------------------------------- dynamics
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


@dataclass
class Pose:
    x_m: float
    y_m: float
    heading_rad: float


class Flight:
    """One drone flying one world at constant speed and altitude, without a camera.

    Each ``step(action)`` is one control tick (1 / control_hz seconds): the heading
    is updated by the paper's rule, then the drone moves ``speed * dt`` along it.
    The outcome is checked after the move: clearance <= 0 is a crash, x >= goal_x
    is a success, and more than ``max_steps`` ticks is a timeout.
    """

    def __init__(self, world: World, sim: SimConfig):
        self.world = world
        self.sim = sim
        self.geometry = world.geometry()
        self.dt = 1.0 / sim.control_hz
        self.step_rad = math.radians(sim.heading_step_deg)
        self.limit_rad = math.radians(sim.heading_limit_deg)
        crossing_s = (world.goal_x_m - world.start_x_m) / sim.speed_mps
        self.max_steps = int(math.ceil(sim.time_limit_factor * crossing_s * sim.control_hz))
        self.reset()

    def reset(self, pose: Pose | None = None) -> None:
        w = self.world
        self.pose = pose or Pose(w.start_x_m, w.start_y_m, math.radians(w.start_heading_deg))
        self.pose.heading_rad = float(np.clip(self.pose.heading_rad, -self.limit_rad, self.limit_rad))
        self.steps = 0
        self.clearance_m = self._clearance()
        self.min_clearance_m = self.clearance_m
        self.outcome = CRASH if self.clearance_m <= 0 else FLYING

    def _clearance(self) -> float:
        # No obstacle farther along x than the side walls' distance can be the nearest surface.
        x, reach = self.pose.x_m, self.world.width_m / 2
        d = self.geometry.window(x - reach, x + reach).signed_distance(np.array(x), np.array(self.pose.y_m))
        return float(d) - self.sim.drone_radius_m

    def step(self, action: int) -> str:
        if self.outcome != FLYING:
            raise RuntimeError("step() after the flight ended; call reset()")
        p = self.pose
        h = step_heading(float(p.heading_rad), int(action), self.step_rad, self.limit_rad)
        dist = self.sim.speed_mps * self.dt
        self.pose = Pose(p.x_m + dist * math.cos(h), p.y_m + dist * math.sin(h), h)
        self.steps += 1
        self.clearance_m = self._clearance()
        self.min_clearance_m = min(self.min_clearance_m, self.clearance_m)
        if self.clearance_m <= 0:
            self.outcome = CRASH
        elif self.pose.x_m >= self.world.goal_x_m:
            self.outcome = SUCCESS
        elif self.steps >= self.max_steps:
            self.outcome = TIMEOUT
        return self.outcome

    def info(self) -> dict[str, Any]:
        p = self.pose
        return {
            "x_m": p.x_m,
            "y_m": p.y_m,
            "heading_deg": math.degrees(p.heading_rad),
            "clearance_m": self.clearance_m,
            "min_clearance_m": self.min_clearance_m,
            "progress_m": p.x_m - self.world.start_x_m,
            "step": self.steps,
            "t_s": self.steps * self.dt,
            "outcome": self.outcome,
            # the field's convention (SB3, imitation, Minari): booleans beside the outcome string
            "is_success": self.outcome == SUCCESS,
            "is_crash": self.outcome == CRASH,
        }


# --------------------------------------------------------------------- renderer
TEXTURE_PIXELS = 64  # side of a texture image; PyBullet stretches it over each face


def texture_image(name: str) -> np.ndarray:
    """The pattern of texture ``name`` as a (64, 64) uint8 image. The renderer multiplies it
    with the surface's colour, so 255 keeps the colour and 128 halves it. Fixed patterns (no
    randomness): a world's look is its file."""
    n = TEXTURE_PIXELS
    yy, xx = np.indices((n, n))
    if name == "checker":
        on = ((yy // 8) + (xx // 8)) % 2 == 0
    elif name == "stripes":
        on = (xx // 6) % 2 == 0
    elif name == "noise":
        on = np.random.default_rng(12345).random((n // 4, n // 4)).repeat(4, 0).repeat(4, 1) < 0.5
    else:
        raise ValueError(f"unknown texture {name!r}")
    return np.where(on, 255, 128).astype(np.uint8)


_TEXTURE_DIR: list[Path] = []


def texture_file(name: str) -> Path:
    """A PNG of ``texture_image(name)`` (PyBullet loads textures only from files), written
    once per process into a temporary folder that is removed at exit."""
    if not _TEXTURE_DIR:
        _TEXTURE_DIR.append(Path(tempfile.mkdtemp(prefix="avoid-textures-")))
        atexit.register(shutil.rmtree, _TEXTURE_DIR[0], True)
    path = _TEXTURE_DIR[0] / f"{name}.png"
    if not path.is_file():
        import cv2  # OpenCV loads only where pictures are written

        cv2.imwrite(str(path), np.repeat(texture_image(name)[:, :, None], 3, axis=2))
    return path


class Renderer:
    """The world as a PyBullet scene (DIRECT mode, TinyRenderer) and the forward camera.

    Bodies have visual shapes only: collision is computed exactly by ``Geometry``,
    so PyBullet's job is the picture.
    """

    def __init__(self, world: World, sim: SimConfig, mode: int | None = None):

        self.sim = sim = copy.deepcopy(sim)  # the scene is built for this config: later edits must not reach it
        cam = sim.camera
        # DIRECT (headless TinyRenderer) for every frame a policy sees; GUI only for avoid fly's window
        self.client = pb.connect(pb.DIRECT if mode is None else mode)
        c = self.client
        # Per body: id, colour, and a bounding circle (x, y, r) for view culling.
        self.bodies: list[int] = []
        self.colours: list[list[float]] = []
        circles: list[tuple[float, float, float]] = []
        textures: dict[str, int] = {}

        def body(shape: int, pos, rgb, radius_2d: float, texture: str | None = None, **kw) -> None:
            vis = pb.createVisualShape(shape, rgbaColor=[*rgb, 1.0], physicsClientId=c, **kw)
            self.bodies.append(pb.createMultiBody(0, -1, vis, basePosition=pos, physicsClientId=c))
            self.colours.append([*rgb, 1.0])
            circles.append((pos[0], pos[1], radius_2d))
            if texture is not None:
                if texture not in textures:
                    textures[texture] = pb.loadTexture(str(texture_file(texture)), physicsClientId=c)
                pb.changeVisualShape(self.bodies[-1], -1, textureUniqueId=textures[texture], physicsClientId=c)

        L, W, H = world.length_m, world.width_m, world.wall_height_m
        t = 0.1  # wall and ground thickness, m
        # Long walls and the ground are cut into panels: TinyRenderer does not clip
        # triangles at the near plane, so one 100 m box loses whole faces near the camera.
        n_panels = max(1, int(math.ceil(L / cam.panel_m)))
        self.panel_len = pl = L / n_panels
        rows = [  # (centre y, centre z, half extents, colour, bounding radius, texture) of each row of panels
            (
                0.0,
                -t / 2,
                [pl / 2, W / 2 + 1, t / 2],
                world.ground_rgb,
                math.hypot(pl / 2, W / 2 + 1),
                world.ground_texture,
            ),
            (-W / 2 - t / 2, H / 2, [pl / 2, t / 2, H / 2], world.wall_rgb, pl / 2, world.wall_texture),
            (W / 2 + t / 2, H / 2, [pl / 2, t / 2, H / 2], world.wall_rgb, pl / 2, world.wall_texture),
        ]
        # On a long map only a window of panels around the camera can be seen: a fixed pool
        # of panels per row follows the camera (panel i lives in slot i mod pool), so a
        # frame costs the same on a 1 km map as on a 50 m one. Panels are identical boxes,
        # so the picture is exactly that of the full row.
        # The frustum reaches far_m in depth, so along the map up to far_m / cos(half fov)
        tan_h = cam.width / cam.height * math.tan(math.radians(cam.fov_deg) / 2)
        reach = cam.far_m * math.sqrt(1 + tan_h**2) + W + 2 * pl
        self.pool = min(n_panels, int(math.ceil(reach / pl)) + 2) if cam.cull else n_panels
        self.n_panels = n_panels
        self.panel_rows = rows
        self.panel_bodies: list[list[int]] = []  # per row, per slot: index into self.bodies
        for yc, zc, half, rgb, rad, tex in rows:
            slots = []
            for i in range(self.pool):
                slots.append(len(self.bodies))
                body(pb.GEOM_BOX, [(i + 0.5) * pl, yc, zc], rgb, rad, tex, halfExtents=half)
            self.panel_bodies.append(slots)
        self.slot_panel = np.arange(self.pool)  # which panel each slot shows now
        for x in (-t / 2, L + t / 2):
            body(
                pb.GEOM_BOX,
                [x, 0, H / 2],
                world.wall_rgb,
                W / 2 + t,
                world.wall_texture,
                halfExtents=[t / 2, W / 2 + t, H / 2],
            )
        for o in world.obstacles:
            pos = [o.x_m, o.y_m, o.height_m / 2]
            if o.shape == "cylinder":
                body(pb.GEOM_CYLINDER, pos, o.rgb, o.radius_m, o.texture, radius=o.radius_m, length=o.height_m)
            else:
                body(
                    pb.GEOM_BOX,
                    pos,
                    o.rgb,
                    o.bounding_radius_m,
                    o.texture,
                    halfExtents=[o.size_x_m / 2, o.size_y_m / 2, o.height_m / 2],
                )
        # Only a world that names a light direction passes one: the default picture stays PyBullet's own
        self.light = {"lightDirection": list(world.light_direction)} if world.light_direction is not None else {}
        self.world_width = W
        self.circles = np.array(circles, dtype=np.float64)
        self.shown = np.ones(len(self.bodies), dtype=bool)
        self.projection = pb.computeProjectionMatrixFOV(
            cam.fov_deg, cam.width / cam.height, cam.near_m, cam.far_m, physicsClientId=c
        )
        self.pitch = math.radians(cam.pitch_deg)
        # tan of half the horizontal field of view, widened a little so nothing pops at the edges
        self.tan_half_hfov = cam.width / cam.height * math.tan(math.radians(cam.fov_deg) / 2) * 1.05

    def visible(self, pose: Pose) -> np.ndarray:
        """Which bodies can appear in the frame at ``pose``: bounding circle within the
        camera's range and horizontal field of view (conservative)."""
        c = self.circles
        dx, dy = c[:, 0] - pose.x_m, c[:, 1] - pose.y_m
        ch, sh = math.cos(pose.heading_rad), math.sin(pose.heading_rad)
        ahead = dx * ch + dy * sh
        side = np.abs(-dx * sh + dy * ch)
        r = c[:, 2]
        in_range = (ahead + r > 0) & (ahead - r < self.sim.camera.far_m)
        in_fov = side - r <= np.maximum(ahead + r, 0) * self.tan_half_hfov + r
        return in_range & in_fov

    def place_panels(self, pose: Pose) -> None:
        """Move pooled wall and ground panels to the window of panels the camera can see."""
        if self.pool >= self.n_panels:
            return
        first = int(math.floor((pose.x_m - self.world_width - self.panel_len) / self.panel_len))
        first = min(max(first, 0), self.n_panels - self.pool)
        for i in range(first, first + self.pool):
            slot = i % self.pool
            if self.slot_panel[slot] == i:
                continue
            self.slot_panel[slot] = i
            xc = (i + 0.5) * self.panel_len
            for (yc, zc, *_), slots in zip(self.panel_rows, self.panel_bodies):
                b = slots[slot]
                pb.resetBasePositionAndOrientation(
                    self.bodies[b], [xc, yc, zc], [0, 0, 0, 1], physicsClientId=self.client
                )
                self.circles[b, 0] = xc

    def cull(self, pose: Pose) -> None:
        self.place_panels(pose)
        # A body with alpha 0 is skipped by TinyRenderer; toggling it costs ~1 us, far
        # less than drawing a body the camera cannot see (~10 us each).
        want = self.visible(pose)
        for i in np.flatnonzero(want != self.shown):
            rgba = self.colours[i] if want[i] else self.colours[i][:3] + [0.0]
            pb.changeVisualShape(self.bodies[i], -1, rgbaColor=rgba, physicsClientId=self.client)
        self.shown = want

    def view_matrix(self, pose: Pose):
        eye = [pose.x_m, pose.y_m, self.sim.altitude_m]
        cp = math.cos(self.pitch)
        target = [
            eye[0] + math.cos(pose.heading_rad) * cp,
            eye[1] + math.sin(pose.heading_rad) * cp,
            eye[2] - math.sin(self.pitch),
        ]
        return pb.computeViewMatrix(eye, target, [0, 0, 1], physicsClientId=self.client)

    def render(self, pose: Pose) -> np.ndarray:
        """The camera frame at ``pose``: (height, width, 3) uint8 RGB."""
        cam = self.sim.camera
        if cam.cull:
            self.cull(pose)
        _, _, rgba, depth, _ = pb.getCameraImage(
            cam.width,
            cam.height,
            self.view_matrix(pose),
            self.projection,
            renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.client,
            **self.light,
        )
        self.last_depth_buffer = depth  # the same draw's z-buffer: depth_scan reads it (a privileged target)
        return np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)[:, :, :3].copy()

    def depth_scan(self) -> np.ndarray:
        """Per image column, the distance (m, along the camera's axis) to the nearest surface in the
        two middle rows (the horizon, with the camera level), from the z-buffer of the last ``render``: a laser scan's worth of
        geometry, (width,) float32. Privileged: training targets may use it, a policy never sees it."""
        cam = self.sim.camera
        z = np.asarray(self.last_depth_buffer, dtype=np.float64).reshape(cam.height, cam.width)
        mid = cam.height // 2
        band = z[max(0, mid - 1) : mid + 1]  # at the camera's height: the ground there lies >= 60 m away
        # PyBullet's z-buffer holds non-linear depth in [0, 1]; this is its inverse projection
        with np.errstate(divide="ignore", invalid="ignore"):
            metres = cam.far_m * cam.near_m / (cam.far_m - (cam.far_m - cam.near_m) * band)
        # TinyRenderer leaves a hole (no depth, black pixels) where a panel's edge lies exactly in the
        # camera's plane (a straight flight crossing a panel boundary): read as nothing within range
        metres = np.where(np.isfinite(metres) & (metres > 0), np.minimum(metres, cam.far_m), cam.far_m)
        return metres.min(axis=0).astype(np.float32)

    def close(self) -> None:
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None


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
    (``sim.control_hz``, 15 Hz by default).

    ## Observation space
    ``Box(0, 255, (camera.height, camera.width, 3), uint8)``: the RGB frame of the
    forward camera at the drone's pose, rendered headlessly by PyBullet's TinyRenderer;
    ``(3, height, width)`` with ``channels_first=True`` (what Stable-Baselines3's CNN
    policies take). ``avoidcli.sim.wrappers.NetworkView`` gives what avoid's network sees.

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
    ``is_crash`` (booleans), ``world`` (its name) and ``world_sha256``.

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
        shape = (3, cam.height, cam.width) if channels_first else (cam.height, cam.width, 3)
        self.observation_space = gym.spaces.Box(0, 255, shape, dtype=np.uint8)
        self.action_space = gym.spaces.Discrete(3)
        self.flight = Flight(world, self.sim) if world is not None else None
        self.renderer: Renderer | None = None
        self._frame: np.ndarray | None = None
        self._world_sha256 = world.sha256 if world is not None else None  # once per world, not per tick

    def _observe(self) -> np.ndarray:
        if self.renderer is None:
            self.renderer = Renderer(self.world, self.sim)
        self._frame = self.renderer.render(self.flight.pose)
        return np.ascontiguousarray(self._frame.transpose(2, 0, 1)) if self.channels_first else self._frame

    def _info(self) -> dict[str, Any]:
        return {**self.flight.info(), "world": self.world.name, "world_sha256": self._world_sha256}

    def depth_scan(self) -> np.ndarray:
        """The depth scan (``Renderer.depth_scan``) of the last observation: (width,) float32 metres."""
        return self.renderer.depth_scan()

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
        self.flight.reset(Pose(float(x), float(y), math.radians(hdeg)))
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
        x0 = self.flight.pose.x_m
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
