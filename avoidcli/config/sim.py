"""The simulated world's sections: how worlds are generated (arenas, gen-world), the simulator
(camera, dynamics) and the scripted pilot. Each field's comment says what it is and why (it is
the field's documentation: ``avoid config --explain``, docs/config.md); how a default came to be
is in CHANGELOG.md and docs/ABLATION.md.

Units are in the field names or comments: ``_m`` metres, ``_s`` seconds, ``_deg`` degrees,
``_hz`` hertz, ``_mps`` metres per second.

The simulator's harder settings (``sim.sensor``, fog, latency) are off by default, so the paper's
setting stays the default; they are written into a run's config only when set (``written_when_set``),
so the runs made before them keep their bytes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from avoidcli.config.checks import require, written_when_set
from avoidcli.config.dynamics import QuadrotorConfig, WindConfig


# --------------------------------------------------------------------------- worlds
@dataclass
class ArenaConfig:
    """How one kind of world (train arena or test corridor) is generated."""

    length_m: float = 60.0  # along x, from the back wall (x=0) to the end wall
    width_m: float = 10.0  # along y, walls at y = +-width/2
    wall_height_m: float = 3.0  # height of the walls around the arena
    obstacle_density: float = 2.0  # obstacles per 100 m^2 of the obstacle zone
    box_fraction: float = 0.3  # share of obstacles that are boxes (the rest cylinders)
    cylinder_radius_m: tuple[float, float] = (0.3, 0.6)  # uniform range
    box_side_m: tuple[float, float] = (0.6, 1.2)  # side lengths, uniform range
    obstacle_height_m: tuple[float, float] = (2.2, 3.0)  # all taller than the drone flies
    obstacle_grey: tuple[float, float] = (0.05, 0.35)  # 0 black .. 1 white
    min_gap_m: float = 1.4  # free space kept between any two obstacles (surface to surface)
    wall_gap_m: float = 0.3  # free space kept between obstacles and the side walls
    start_x_m: float = 2.0  # start pose x; the start heading is 0 (down the corridor)
    start_clear_m: float = 6.0  # no obstacle closer than this ahead of the start
    goal_margin_m: float = 3.0  # the goal line lies this far before the end wall
    ground_grey: float | tuple[float, float] = 0.55  # grey level of the ground (0 black, 1 white); [low, high]:
    # drawn per world (appearance randomisation)
    wall_grey: float | tuple[float, float] = 0.8  # grey level of the walls; [low, high]: drawn per world
    obstacle_density_max: float = 0.0  # above obstacle_density: each world's density is drawn uniformly in
    # [obstacle_density, obstacle_density_max] (density randomisation); 0 = every world at obstacle_density
    texture_prob: float = 0.0  # chance that an obstacle carries a texture (checker, stripes or noise)
    wall_texture_prob: float = 0.0  # chance, per world, that the walls carry a texture; the same for the ground
    light_direction: tuple[float, float, float] | None = None  # towards the light; null = PyBullet's default
    light_random: bool = False  # draw each world's light direction (azimuth any, elevation 20-80 degrees)
    moving_share: float = written_when_set(0.0)  # share of a world's obstacles that move back and forth across
    # the corridor (rounded to a count; one whose path would be shorter than 1 m stands still), each path
    # running between the walls or the nearest obstacles beside it; 0 = every obstacle stands still
    moving_speed_mps: tuple[float, float] = written_when_set((0.5, 1.0))  # a moving obstacle's speed, drawn
    # uniformly in [low, high] per obstacle; with moving_share

    def __post_init__(self) -> None:
        require(
            self.length_m > self.start_x_m + self.start_clear_m + self.goal_margin_m,
            "length_m",
            "must exceed start_x_m + start_clear_m + goal_margin_m",
        )
        require(self.width_m > 1.0, "width_m", "must be more than 1 m")
        require(self.start_x_m >= 0.5, "start_x_m", "must be >= 0.5 m (the start keeps 0.5 m from the back wall)")
        require(self.obstacle_density >= 0, "obstacle_density", "must be >= 0")
        require(0 <= self.box_fraction <= 1, "box_fraction", "must lie in [0, 1]")
        for name in ("cylinder_radius_m", "box_side_m", "obstacle_height_m", "obstacle_grey"):
            lo, hi = getattr(self, name)
            require(0 <= lo <= hi, name, "must be [low, high] with 0 <= low <= high")
        for name in ("ground_grey", "wall_grey"):
            lo, hi = grey_range(getattr(self, name))
            require(
                0 <= lo <= hi <= 1, name, "must be a grey level in [0, 1], or [low, high] with 0 <= low <= high <= 1"
            )
        require(
            self.obstacle_density_max == 0 or self.obstacle_density_max >= self.obstacle_density,
            "obstacle_density_max",
            "must be 0 (off) or >= obstacle_density",
        )
        require(
            0 <= self.texture_prob <= 1 and 0 <= self.wall_texture_prob <= 1,
            "texture_prob/wall_texture_prob",
            "must each lie in [0, 1]",
        )
        require(0 <= self.moving_share <= 1, "moving_share", "must lie in [0, 1] (0 = no obstacle moves)")
        lo, hi = self.moving_speed_mps
        require(0 < lo <= hi <= 20, "moving_speed_mps", "must be [low, high] m/s with 0 < low <= high <= 20")
        require(
            self.light_direction is None or any(self.light_direction),
            "light_direction",
            "must be [x, y, z], not all 0, or null",
        )

    @property
    def randomises_appearance(self) -> bool:
        """Whether worlds draw anything beyond the obstacles (then from a stream of their own)."""
        return (
            isinstance(self.ground_grey, tuple)
            or isinstance(self.wall_grey, tuple)
            or self.texture_prob > 0
            or self.wall_texture_prob > 0
            or self.light_random
            or self.obstacle_density_max > 0
        )


def grey_range(value: float | tuple[float, float]) -> tuple[float, float]:
    """A grey config value as [low, high] (a fixed level is low == high)."""
    return (value, value) if isinstance(value, (int, float)) else (value[0], value[1])


def _default_train_arena() -> ArenaConfig:
    # density randomisation, 2-4 obstacles per 100 m^2: never sparser than the test corridors, up to
    # the suite's denser_2x (docs/ABLATION.md: how it was chosen)
    return ArenaConfig(obstacle_density=2.0, obstacle_density_max=4.0)


def _default_test_arena() -> ArenaConfig:
    return ArenaConfig(length_m=100.0, width_m=10.0, obstacle_density=2.0)


@dataclass
class GenWorldConfig:
    """`avoid gen-world`: how many worlds of each kind, from which seed."""

    seed: int = 0  # world i of kind K has rng seed [seed, kind id, i, attempt]
    train_count: int = 24  # training arenas to generate
    test_count: int = 20  # unseen test corridors to generate
    max_attempts: int = 20  # regenerate an uncrossable world at most this often, then refuse
    train: ArenaConfig = field(default_factory=_default_train_arena)
    test: ArenaConfig = field(default_factory=_default_test_arena)

    def __post_init__(self) -> None:
        require(self.seed >= 0, "gen_world.seed", "must be >= 0")
        require(self.train_count >= 0 and self.test_count >= 0, "gen_world.train_count/test_count", "must be >= 0")
        require(self.max_attempts >= 1, "gen_world.max_attempts", "must be >= 1")


# ------------------------------------------------------------------------ simulator
@dataclass
class CameraConfig:
    """The forward monocular camera (PyBullet TinyRenderer, headless)."""

    width: int = 64  # pixels
    height: int = 64  # pixels
    fov_deg: float = 90.0  # vertical field of view (square image: horizontal too)
    near_m: float = 0.05  # near clipping plane
    far_m: float = 40.0  # far clipping plane; also the range beyond which nothing is drawn
    pitch_deg: float = 0.0  # positive looks down
    panel_m: float = 4.0  # walls and ground are drawn as panels this long
    cull: bool = True  # leave out of the renderer what the camera cannot see (same picture, faster)
    mount_m: tuple[float, float, float] = written_when_set((0.0, 0.0, 0.0))  # where the camera sits on the body,
    # metres forward, left and up of the drone's centre (its pitch is pitch_deg); under sim.dynamics
    # quadrotor it turns with the body, so the image tilts as the drone banks and pitches

    def __post_init__(self) -> None:
        require(8 <= self.width <= 1024 and 8 <= self.height <= 1024, "width/height", "must lie in [8, 1024] pixels")
        require(10 <= self.fov_deg <= 170, "fov_deg", "must lie in [10, 170]")
        require(0 < self.near_m < self.far_m, "sim.camera.near_m/far_m", "need 0 < near_m < far_m")
        require(-90 < self.pitch_deg < 90, "sim.camera.pitch_deg", "must lie in (-90, 90)")
        require(self.panel_m > 0, "sim.camera.panel_m", "must be > 0")


@dataclass
class SensorConfig:
    """The camera as a sensor, after the renderer: motion blur, exposure, noise, tone curve, dropped frames.

    All off by default (the paper's perfect greys). Applied in this order to each frame
    (avoidcli/sim/sensor.py): the sub-frames of the motion blur averaged, times the episode's gain,
    shot noise, read noise, rounded to grey levels 0-255, through the episode's tone curve; then,
    with chance drop_prob, the frame is dropped and the last one returned instead. Every draw comes
    from the episode's seed (and the tick): the same seed, the same frames.
    """

    read_noise_std: float = 0.0  # Gaussian read noise: std in grey levels (0-255), drawn per pixel and channel
    # every frame, independent of the signal; 0 = off
    shot_noise: float = 0.0  # shot noise, grey levels per photo-electron: a pixel of signal L grey levels reads
    # shot_noise * Poisson(L / shot_noise), mean L, variance shot_noise * L (grey levels^2); 0 = off
    motion_blur_samples: int = 0  # renders averaged per frame along the tick's motion (the pose moved linearly
    # from the last frame's pose to this one's over the shutter time); 0 = off, else at least 2
    motion_blur_exposure: float = 1.0  # shutter time as a fraction of the tick (1 / control_hz), ending at the
    # frame's pose; with motion_blur_samples only
    gain_range: tuple[float, float] = (1.0, 1.0)  # exposure gain multiplying the signal, drawn uniformly in
    # [low, high] once per episode; [1, 1] = off
    gamma_range: tuple[float, float] = (1.0, 1.0)  # tone-curve exponent, drawn uniformly in [low, high] once per
    # episode: a grey level g becomes 255 * (g / 255)^gamma (above 1 darker mid-greys); [1, 1] = off
    drop_prob: float = 0.0  # chance per tick that the camera delivers no new frame and the last frame is
    # returned again, byte for byte (never the episode's first frame); 0 = off

    def __post_init__(self) -> None:
        require(0 <= self.read_noise_std <= 255, "sim.sensor.read_noise_std", "must lie in [0, 255] grey levels")
        require(0 <= self.shot_noise <= 255, "sim.sensor.shot_noise", "must lie in [0, 255] grey levels per electron")
        require(
            self.motion_blur_samples == 0 or 2 <= self.motion_blur_samples <= 32,
            "sim.sensor.motion_blur_samples",
            "must be 0 (off) or a number of renders in [2, 32]",
        )
        require(0 < self.motion_blur_exposure <= 1, "sim.sensor.motion_blur_exposure", "must lie in (0, 1]")
        for name, top in (("gain_range", 10.0), ("gamma_range", 5.0)):
            lo, hi = getattr(self, name)
            require(0 < lo <= hi <= top, f"sim.sensor.{name}", f"must be [low, high] with 0 < low <= high <= {top:g}")
        require(0 <= self.drop_prob < 1, "sim.sensor.drop_prob", "must lie in [0, 1)")

    @property
    def active(self) -> bool:
        """Whether any effect is on (off: the renderer's frame, untouched)."""
        return (
            self.read_noise_std > 0
            or self.shot_noise > 0
            or self.motion_blur_samples > 0
            or tuple(self.gain_range) != (1.0, 1.0)
            or tuple(self.gamma_range) != (1.0, 1.0)
            or self.drop_prob > 0
        )


@dataclass
class SimConfig:
    """The drone and its world: the paper's dynamics at a fixed altitude."""

    speed_mps: float = 2.0  # constant forward speed
    altitude_m: float = 1.0  # fixed flight (and camera) height
    control_hz: float = 15.0  # control and camera rate, as in the paper
    heading_step_deg: float = 3.0  # heading change per tick for left/right (and back to 0 for straight), where
    # turn_rate_dps is 0: the paper's turn rate is heading_step_deg * control_hz = 45 degrees per second
    heading_limit_deg: float = 45.0  # |heading| never exceeds this
    drone_radius_m: float = 0.25  # collision radius of the drone
    time_limit_factor: float = 2.5  # truncate after this many times the straight-line crossing time
    camera: CameraConfig = field(default_factory=CameraConfig)
    latency_ticks: int = written_when_set(0)  # ticks between a frame and its command taking effect: the command
    # decided on frame t steers at tick t + latency_ticks (the first ticks fly straight, the start command),
    # for every flier alike; 0 = the paper's drone, which turns the tick it is told
    fog_visibility_m: float = written_when_set(0.0)  # fog's visibility range (Koschmieder): a surface d metres
    # away keeps exp(-3 d / visibility) of its contrast (e^-3, about a twentieth, at the visibility range) and
    # takes the rest from fog_grey; what lies beyond the camera's far_m is all fog; 0 = clear air
    fog_grey: float = written_when_set(0.7)  # grey level of the fog (0 black .. 1 white); with fog_visibility_m
    sensor: SensorConfig = written_when_set(default_factory=SensorConfig)  # the camera's sensor model (off)
    turn_rate_dps: float = written_when_set(0.0)  # the turn rate as a physical quantity, degrees per second:
    # the heading changes by turn_rate_dps / control_hz per tick (so a faster drone or another control rate
    # keeps the rate, and a faster drone turns on a wider circle); 0 = heading_step_deg per tick
    privileged_flow: bool = written_when_set(False)  # a diagnostic, never shipped: beside each camera frame
    # (to its right, the frame twice as wide) the true sideways image motion of every pixel, from the
    # simulator's state, not the pixels (avoidcli/sim/render.py image_flow): the bound of what a network
    # that perceived motion perfectly could fly; preprocess.image_size then needs width = 2 x height
    dynamics: Literal["kinematic", "quadrotor"] = written_when_set("kinematic")  # kinematic: the paper's drone,
    # a point at constant speed and altitude whose heading follows the commands by the rule above, the camera
    # level; quadrotor: a rigid body with motors (sim.quadrotor), the commands setpoints of a cascaded
    # controller (heading rate and forward speed, the altitude held), the camera fixed to the body, the
    # wind felt (sim.wind); avoidcli/sim/quadrotor.py, docs/simulator.md
    quadrotor: QuadrotorConfig = written_when_set(default_factory=QuadrotorConfig)  # the body and its
    # controller, with sim.dynamics quadrotor
    wind: WindConfig = written_when_set(default_factory=WindConfig)  # steady wind and gusts; quadrotor only

    def __post_init__(self) -> None:
        require(self.speed_mps > 0, "speed_mps", "must be > 0")
        require(self.control_hz > 0, "control_hz", "must be > 0")
        require(
            0 < self.heading_step_deg <= self.heading_limit_deg <= 90,
            "heading_step_deg",
            "need 0 < heading_step_deg <= heading_limit_deg <= 90",
        )
        require(
            self.turn_rate_dps == 0 or 0 < self.turn_rate_dps / self.control_hz <= self.heading_limit_deg,
            "sim.turn_rate_dps",
            "must be 0 (heading_step_deg per tick) or > 0 with turn_rate_dps / control_hz <= heading_limit_deg",
        )
        require(self.drone_radius_m > 0, "drone_radius_m", "must be > 0")
        require(self.altitude_m > 0, "sim.altitude_m", "must be > 0 (the drone flies above the ground)")
        require(self.time_limit_factor > 0, "sim.time_limit_factor", "must be > 0")
        require(self.latency_ticks in (0, 1, 2, 3), "sim.latency_ticks", "must be 0 (off), 1, 2 or 3 control ticks")
        require(self.fog_visibility_m >= 0, "sim.fog_visibility_m", "must be >= 0 metres (0 = no fog)")
        require(0 <= self.fog_grey <= 1, "sim.fog_grey", "must be a grey level in [0, 1]")
        require(
            self.dynamics == "quadrotor" or not self.wind.blows,
            "sim.wind",
            "needs sim.dynamics=quadrotor (the kinematic drone is a point on a rail: nothing pushes it)",
        )

    @property
    def turn_step_deg(self) -> float:
        """The heading's change per tick that the dynamics and the scripted pilot use: turn_rate_dps /
        control_hz where a turn rate is set, else heading_step_deg (the same float: unchanged flights)."""
        return self.turn_rate_dps / self.control_hz if self.turn_rate_dps else self.heading_step_deg


# --------------------------------------------------------------------------- pilots
@dataclass
class PilotConfig:
    """The scripted pilot: receding-horizon choice among smooth manoeuvres.

    Each tick it rolls out candidate manoeuvres (hold left or right for k ticks,
    then straight) with the true dynamics against the true geometry, scores
    them, and executes the first command of the best one.
    """

    horizon_s: float = 4.0  # how far ahead manoeuvres are rolled out
    hold_ticks: tuple[int, ...] = (2, 4, 7, 10, 14, 19, 25, 32)  # manoeuvre lengths
    safe_clearance_m: float = 1.0  # clearance below which a rollout is penalised
    weight_clearance: float = 4.0  # per m^2 of clearance deficit, averaged over the rollout
    weight_center: float = 0.6  # squared distance beyond the centre band (in half widths) at rollout end
    center_band: float = 0.3  # no centring cost within this fraction of the half width of the axis
    weight_heading: float = 0.3  # squared end heading, in units of the heading limit
    weight_turn: float = 0.05  # cost of turning at all: straight wins ties
    weight_switch: float = 0.0  # cost of choosing a command other than the last one (hysteresis); 0: the
    # label is a function of the state alone, which a network that sees only frames can learn
    switch_from: str = "own"  # what 'the last one' is when labelling others' flights: own (its label) or flown
    # (the command flown: under DAgger or noise bursts, what the clip's motion shows)

    def __post_init__(self) -> None:
        require(self.horizon_s > 0, "pilot.horizon_s", "must be > 0")
        require(
            len(self.hold_ticks) > 0 and all(k >= 1 for k in self.hold_ticks),
            "pilot.hold_ticks",
            "must be a non-empty list of tick counts >= 1",
        )
        require(self.safe_clearance_m >= 0, "pilot.safe_clearance_m", "must be >= 0")
        require(
            min(
                self.weight_clearance,
                self.weight_center,
                self.center_band,
                self.weight_heading,
                self.weight_turn,
                self.weight_switch,
            )
            >= 0,
            "pilot.weight_*/center_band",
            "must each be >= 0",
        )
        require(self.switch_from in ("own", "flown"), "pilot.switch_from", "must be 'own' or 'flown'")
