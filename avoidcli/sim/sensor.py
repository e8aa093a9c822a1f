"""The camera as a sensor: what stands between the renderer's perfect frame and the frame a pilot sees.

One ``Sensor`` per environment turns the renderer's scene into the observation, in this order:

1. fog (``sim.fog_visibility_m``): each render's pixels blended towards ``sim.fog_grey`` by
   Koschmieder's law, transmission ``exp(-3 d / V)`` at distance ``d`` (``Renderer.distance_m``,
   the z-buffer linearised with the renderer's own near and far planes), e^-3 (about a twentieth)
   of the contrast left at the visibility range ``V``;
2. motion blur (``sensor.motion_blur_samples`` N): the mean of N renders at poses spaced evenly
   over the shutter time, from where the drone was ``motion_blur_exposure`` of a tick ago to
   where it is, the pose moved linearly in x, y and heading. Renders, not an image-space blur
   kernel: the drone's motion is a forward translation (flow growing with the nearness of each
   surface, so depth-dependent) and a yaw (a sideways shift), which no single kernel draws; N
   renders draw both exactly, at N times a frame's cost, only where asked for;
3. exposure: times the episode's gain; shot noise (Poisson counts of ``shot_noise`` grey levels
   each), then Gaussian read noise; rounded and clipped to grey levels 0-255 (the converter);
4. the episode's tone curve ``255 (g / 255)^gamma`` (a table over the 256 levels);
5. a dropped frame: with chance ``drop_prob`` the last frame delivered is delivered again.

With ``sim.privileged_flow`` (a diagnostic, never shipped) the frame delivered is twice as wide: the
camera's frame as above, and to its right the true sideways image motion of each pixel
(``Renderer.image_flow``, from the simulator's state) as grey levels, 128 + FLOW_GREY_PER_PIXEL per
pixel a tick (right brighter, left darker, clipped to 0-255): what a network would see if it
perceived motion perfectly. The flow is the tick's own even when the camera's frame is dropped.

Randomness: the gain and gamma come from ``[DRIFT, world, seed]``, a tick's noise from ``[NOISE,
world, seed, tick]`` and its drop from ``[DROP, world, seed, tick]`` (``world`` from the world's
sha256, ``seed`` the episode's reset seed): a frame depends on its world, its episode's seed and
its tick only, never on the other worlds flying beside it, their order, the batch size, the
number of workers or the lockstep backend; and one effect's draws never shift another's.

With every effect off the renderer's frame is returned as it is, byte for byte.
"""

from __future__ import annotations

import numpy as np

from avoidcli.config import SimConfig
from avoidcli.sim.pose import Pose

DRIFT, NOISE, DROP = 0, 1, 2  # the random streams, each its own generator (module docstring)
# grey levels per pixel a tick of the privileged flow image: +-2 pixels a tick (a crossing obstacle at
# 1.5 m/s about 3 m away, at the camera's 64 pixels) fill the range
FLOW_GREY_PER_PIXEL = 64.0


def world_key(world_sha256: str) -> int:
    """A world's part of its frames' seeds: the first 60 bits of its sha256."""
    return int(world_sha256[:15], 16)


def stream(kind: int, world: int, seed: int, tick: int | None = None) -> np.random.Generator:
    """The generator of stream ``kind`` for the episode (``world``, ``seed``), at ``tick`` where per tick."""
    return np.random.default_rng([kind, world, seed] + ([] if tick is None else [tick]))


def blend_pose(a: Pose, b: Pose, f: float) -> Pose:
    """The pose a fraction ``f`` of the way from ``a`` to ``b`` (x, y and heading linearly; a body's height
    and attitude too, under quadrotor dynamics)."""
    pose = Pose(
        a.x_m + f * (b.x_m - a.x_m), a.y_m + f * (b.y_m - a.y_m), a.heading_rad + f * (b.heading_rad - a.heading_rad)
    )
    if not (a.level and b.level):  # a body's poses: both have a height
        pose.z_m = a.z_m + f * (b.z_m - a.z_m)
        pose.roll_rad = a.roll_rad + f * (b.roll_rad - a.roll_rad)
        pose.pitch_rad = a.pitch_rad + f * (b.pitch_rad - a.pitch_rad)
    return pose


def fogged(rgb: np.ndarray, distance_m: np.ndarray, visibility_m: float, grey: float) -> np.ndarray:
    """``rgb`` (H, W, 3) seen through fog of ``visibility_m`` (Koschmieder: transmission exp(-3 d / V)),
    ``distance_m`` (H, W) per pixel (inf: all fog), blended towards ``grey`` (0-1): float64 grey levels."""
    t = np.exp(-3.0 * distance_m / visibility_m)[:, :, None]
    return t * rgb + (1.0 - t) * (255.0 * grey)


def tone_table(gamma: float) -> np.ndarray:
    """The tone curve as a table over the 256 grey levels: g -> round(255 (g / 255)^gamma), uint8."""
    return np.array([round(255.0 * (g / 255.0) ** gamma) for g in range(256)], dtype=np.uint8)


class Sensor:
    """The camera's sensor model for one environment (module docstring). ``start`` begins an episode
    (its seed, its start pose); ``capture(renderer, pose)`` is the frame seen at ``pose``, one per tick.
    The renderer's last draw is always at ``pose`` itself, so its depth scan is the true pose's."""

    def __init__(self, sim: SimConfig):
        self.sim = sim
        self.cfg = sim.sensor
        self.fog = sim.fog_visibility_m > 0
        self.flow = sim.privileged_flow
        self.active = self.cfg.active or self.fog or self.flow  # off: the renderer's frame, untouched
        self.started = False

    def start(self, world_sha256: str, seed: int, pose: Pose) -> None:
        """A new episode in the world of ``world_sha256`` with reset seed ``seed``, starting at ``pose``."""
        self.world, self.seed, self.tick = world_key(world_sha256), int(seed), 0
        drift = stream(DRIFT, self.world, self.seed)
        self.gain = float(drift.uniform(*self.cfg.gain_range))  # drawn in this order whatever is on
        self.gamma = float(drift.uniform(*self.cfg.gamma_range))
        self.tone = tone_table(self.gamma) if self.gamma != 1.0 else None
        # The drone is already flying at the first frame: the shutter opened while it came to the start
        self.last_pose = pose.moved_back(self.sim.speed_mps / self.sim.control_hz)
        self.last_frame: np.ndarray | None = None
        self.started = True

    def capture(self, renderer, pose: Pose) -> np.ndarray:
        """The frame seen at ``pose``: (height, width, 3) uint8 RGB."""
        if not self.active:
            return renderer.render(pose)
        tick, self.tick = self.tick, self.tick + 1
        p = self.cfg.drop_prob
        dropped = p > 0 and self.last_frame is not None and stream(DROP, self.world, self.seed, tick).random() < p
        if dropped:
            renderer.render(pose)  # no frame comes, but the scene's depth (a privileged target) is the pose's
            frame = self.last_frame
        else:
            frame = self._develop(self._expose(renderer, pose), stream(NOISE, self.world, self.seed, tick))
        last_pose, self.last_pose, self.last_frame = self.last_pose, pose, frame
        if self.flow:
            flow = renderer.image_flow(pose, last_pose, renderer.t_s, 1.0 / self.sim.control_hz)
            grey = np.clip(np.rint(128.0 + FLOW_GREY_PER_PIXEL * flow), 0, 255).astype(np.uint8)
            return np.concatenate([frame, np.repeat(grey[:, :, None], 3, axis=2)], axis=1)
        return frame.copy()

    def _expose(self, renderer, pose: Pose) -> np.ndarray:
        """The light the sensor gathers over the shutter time: the fogged renders' mean, float64 grey levels."""
        n = self.cfg.motion_blur_samples
        if n == 0:
            poses = [pose]
        else:
            e = self.cfg.motion_blur_exposure
            poses = [blend_pose(self.last_pose, pose, 1.0 - e * (n - 1 - s) / (n - 1)) for s in range(n)]
            poses[-1] = pose  # the last render exactly at the pose (its depth scan)
        total = None
        for q in poses:
            rgb = renderer.render(q).astype(np.float64)
            if self.fog:
                rgb = fogged(rgb, renderer.distance_m(), self.sim.fog_visibility_m, self.sim.fog_grey)
            total = rgb if total is None else total + rgb
        return total / len(poses)

    def _develop(self, signal: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The exposed ``signal`` as the converter reads it and the tone curve maps it: uint8."""
        cfg = self.cfg
        x = signal * self.gain if self.gain != 1.0 else signal
        if cfg.shot_noise > 0:
            x = cfg.shot_noise * rng.poisson(np.maximum(x, 0.0) / cfg.shot_noise)
        if cfg.read_noise_std > 0:
            x = x + cfg.read_noise_std * rng.standard_normal(x.shape)
        codes = np.clip(np.rint(x), 0, 255).astype(np.uint8)
        return self.tone[codes] if self.tone is not None else codes
