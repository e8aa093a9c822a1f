"""Typed configuration for every stage, loaded strictly from YAML.

One YAML file configures the whole pipeline; each stage reads its own sections.
The dataclass defaults below *are* the quick config (``configs/quick.yaml`` spells
them out, and a test keeps the two equal). Loading is strict: an unknown key is an
error that names the closest valid key, a value of the wrong type is an error that
names the field. Any field can be overridden from the command line with
``--set section.field=value`` (the value is parsed as YAML).

Units are in the field names or comments: ``_m`` metres, ``_s`` seconds,
``_deg`` degrees, ``_hz`` hertz, ``_mps`` metres per second.
"""

from __future__ import annotations

import dataclasses
import difflib
import inspect
import json
import math
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from avoidcli.errors import AvoidError
from avoidcli.util.fileio import check_yaml_limits, read_yaml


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

    def __post_init__(self) -> None:
        _check(
            self.length_m > self.start_x_m + self.start_clear_m + self.goal_margin_m,
            "length_m",
            "must exceed start_x_m + start_clear_m + goal_margin_m",
        )
        _check(self.width_m > 1.0, "width_m", "must be more than 1 m")
        _check(self.start_x_m >= 0.5, "start_x_m", "must be >= 0.5 m (the start keeps 0.5 m from the back wall)")
        _check(self.obstacle_density >= 0, "obstacle_density", "must be >= 0")
        _check(0 <= self.box_fraction <= 1, "box_fraction", "must lie in [0, 1]")
        for name in ("cylinder_radius_m", "box_side_m", "obstacle_height_m", "obstacle_grey"):
            lo, hi = getattr(self, name)
            _check(0 <= lo <= hi, name, "must be [low, high] with 0 <= low <= high")
        for name in ("ground_grey", "wall_grey"):
            lo, hi = grey_range(getattr(self, name))
            _check(
                0 <= lo <= hi <= 1, name, "must be a grey level in [0, 1], or [low, high] with 0 <= low <= high <= 1"
            )
        _check(
            self.obstacle_density_max == 0 or self.obstacle_density_max >= self.obstacle_density,
            "obstacle_density_max",
            "must be 0 (off) or >= obstacle_density",
        )
        _check(
            0 <= self.texture_prob <= 1 and 0 <= self.wall_texture_prob <= 1,
            "texture_prob/wall_texture_prob",
            "must each lie in [0, 1]",
        )
        _check(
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
    # density randomisation, 2-4 obstacles per 100 m^2 (never sparser than the test corridors, up
    # to the suite's denser_2x): the ablation's no_switch_density lever, chosen on the suite's
    # validation seeds (docs/ABLATION.md)
    return ArenaConfig(obstacle_density=2.0, obstacle_density_max=4.0)


def _default_test_arena() -> ArenaConfig:
    return ArenaConfig(length_m=100.0, width_m=10.0, obstacle_density=2.0)


@dataclass
class GenWorldConfig:
    """`avoid gen-world`: how many worlds of each kind, from which seed."""

    seed: int = 0  # world i of kind K has rng seed [seed, kind id, i, attempt]
    train_count: int = 24  # training arenas to generate (24: the density lever's, one density each)
    test_count: int = 20  # unseen test corridors to generate
    max_attempts: int = 20  # regenerate an uncrossable world at most this often, then refuse
    train: ArenaConfig = field(default_factory=_default_train_arena)
    test: ArenaConfig = field(default_factory=_default_test_arena)

    def __post_init__(self) -> None:
        _check(self.seed >= 0, "gen_world.seed", "must be >= 0")
        _check(self.train_count >= 0 and self.test_count >= 0, "gen_world.train_count/test_count", "must be >= 0")
        _check(self.max_attempts >= 1, "gen_world.max_attempts", "must be >= 1")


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

    def __post_init__(self) -> None:
        _check(8 <= self.width <= 1024 and 8 <= self.height <= 1024, "width/height", "must lie in [8, 1024] pixels")
        _check(10 <= self.fov_deg <= 170, "fov_deg", "must lie in [10, 170]")
        _check(0 < self.near_m < self.far_m, "sim.camera.near_m/far_m", "need 0 < near_m < far_m")
        _check(-90 < self.pitch_deg < 90, "sim.camera.pitch_deg", "must lie in (-90, 90)")
        _check(self.panel_m > 0, "sim.camera.panel_m", "must be > 0")


@dataclass
class SimConfig:
    """The drone and its world: the paper's dynamics at a fixed altitude."""

    speed_mps: float = 2.0  # constant forward speed
    altitude_m: float = 1.0  # fixed flight (and camera) height
    control_hz: float = 15.0  # control and camera rate, as in the paper
    heading_step_deg: float = 3.0  # heading change per tick for left/right (and back to 0 for straight)
    heading_limit_deg: float = 45.0  # |heading| never exceeds this
    drone_radius_m: float = 0.25  # collision radius of the drone
    time_limit_factor: float = 2.5  # truncate after this many times the straight-line crossing time
    camera: CameraConfig = field(default_factory=CameraConfig)

    def __post_init__(self) -> None:
        _check(self.speed_mps > 0, "speed_mps", "must be > 0")
        _check(self.control_hz > 0, "control_hz", "must be > 0")
        _check(
            0 < self.heading_step_deg <= self.heading_limit_deg <= 90,
            "heading_step_deg",
            "need 0 < heading_step_deg <= heading_limit_deg <= 90",
        )
        _check(self.drone_radius_m > 0, "drone_radius_m", "must be > 0")
        _check(self.altitude_m > 0, "sim.altitude_m", "must be > 0 (the drone flies above the ground)")
        _check(self.time_limit_factor > 0, "sim.time_limit_factor", "must be > 0")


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
    weight_switch: float = 0.0  # cost of choosing a command other than the last one (hysteresis)
    # 0 since the no_switch lever won on the validation suite (docs/ABLATION.md): without it the
    # label is a function of the state alone; 0.15 was the recipe before.
    switch_from: str = "own"  # what 'the last one' is when labelling others' flights: own (its label) or flown
    # (the command flown: under DAgger or noise bursts, what the clip's motion shows)

    def __post_init__(self) -> None:
        _check(self.horizon_s > 0, "pilot.horizon_s", "must be > 0")
        _check(
            len(self.hold_ticks) > 0 and all(k >= 1 for k in self.hold_ticks),
            "pilot.hold_ticks",
            "must be a non-empty list of tick counts >= 1",
        )
        _check(self.safe_clearance_m >= 0, "pilot.safe_clearance_m", "must be >= 0")
        _check(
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
        _check(self.switch_from in ("own", "flown"), "pilot.switch_from", "must be 'own' or 'flown'")


# --------------------------------------------------------------------------- record
@dataclass
class NoiseConfig:
    """DART-style noise injection: bursts of a random executed command.

    The recorded label stays the pilot's own command, so the data holds recoveries.
    """

    burst_prob: float = 0.0  # chance per tick that a burst starts (0 disables noise)
    burst_ticks: tuple[int, int] = (3, 8)  # burst length range, in ticks

    def __post_init__(self) -> None:
        _check(0 <= self.burst_prob <= 1, "noise.burst_prob", "must lie in [0, 1]")
        _check(
            1 <= self.burst_ticks[0] <= self.burst_ticks[1],
            "noise.burst_ticks",
            "must be [low, high] with 1 <= low <= high",
        )


@dataclass
class RecordConfig:
    """`avoid record`: roll a pilot through worlds and save each episode."""

    seed: int = 0  # episode i uses rng seed [seed, i]
    episodes: int = 32  # episodes to record
    workers: int = 2  # parallel episodes (processes); the output does not depend on it
    pilot: Literal["scripted", "keys", "network"] = (
        "scripted"  # 'network': a checkpoint flies, the scripted pilot labels
    )
    checkpoint: str = ""  # the checkpoint that flies when pilot is 'network' (DAgger)
    beta: float = 0.0  # with pilot 'network': chance per tick that the scripted pilot's command is flown instead
    world_kind: Literal["train", "test", "any"] = "train"  # which worlds of a folder to fly
    start_jitter_y_m: float = 2.0  # start y drawn uniformly in +-this (clipped to the free width)
    start_jitter_heading_deg: float = 30.0  # start heading drawn uniformly in +-this
    noise: NoiseConfig = field(default_factory=NoiseConfig)

    def __post_init__(self) -> None:
        _check(self.seed >= 0, "record.seed", "must be >= 0")
        _check(self.episodes >= 0, "record.episodes", "must be >= 0")
        _check(self.workers >= 1, "record.workers", "must be >= 1")
        _check(0 <= self.beta <= 1, "record.beta", "must lie in [0, 1]")
        _check(
            self.start_jitter_y_m >= 0 and 0 <= self.start_jitter_heading_deg <= 90,
            "record.start_jitter_*",
            "need start_jitter_y_m >= 0 and start_jitter_heading_deg in [0, 90]",
        )


# ----------------------------------------------------------------------- preprocess
@dataclass
class PreprocessConfig:
    """`avoid preprocess`: grayscale, resize, clips, and a split by episode."""

    seed: int = 0  # seeds the episode split
    clip_length: int = 8  # T frames per clip; the label is the command at the last frame
    image_size: tuple[int, int] = (32, 32)  # (height, width) the model sees
    test_fraction: float = 0.3  # the paper's 7:3 split
    label_lag_ms: float = 0.0  # a person presses a key some hundreds of ms after seeing the need: frame t
    # takes the command given label_lag_ms later (rounded to ticks; the last frames keep the final command)
    split: Literal["episode", "clip"] = "episode"  # 'episode': whole episodes to one side (honest);
    # 'clip': each clip drawn at random, as a split that ignores episodes would be: neighbouring,
    # overlapping clips land on both sides and leak (kept to measure that leak, docs/RESULTS.md)
    include_crashed: bool = False  # crashed demonstrations are excluded by default (not those a network or noise flew)
    depth_bins: int = 0  # > 0: keep each frame's depth scan (the renderer's distances per image column), min-pooled
    # into this many bins, as a privileged target for train.depth_weight; 0: none (the clips of before)
    heading: bool = False  # keep each frame's heading (from the episode's poses), the input of model.heading_input
    passed_weight: float = 0.0  # the weight in the loss of a takeover file's network ticks (labelled with the
    # network's own command, which the person let pass); 0: they are no clip's label, only its history (HG-DAgger)

    def __post_init__(self) -> None:
        _check(self.seed >= 0, "preprocess.seed", "must be >= 0")
        _check(1 <= self.clip_length <= 1000, "clip_length", "must lie in [1, 1000] frames")
        _check(0.0 <= self.test_fraction < 1.0, "test_fraction", "must lie in [0, 1)")
        _check(
            self.label_lag_ms >= 0, "preprocess.label_lag_ms", "must be >= 0 (labels move earlier in time, never later)"
        )
        _check(all(4 <= s <= 512 for s in self.image_size), "image_size", "each side in [4, 512]")
        _check(0 <= self.depth_bins <= 512, "preprocess.depth_bins", "must lie in [0, 512] (0: no depth targets)")
        _check(
            0 <= self.passed_weight <= 1,
            "preprocess.passed_weight",
            "must lie in [0, 1] (0: labels from the person only)",
        )


# ------------------------------------------------------------------------- model
#: The built-in model families (avoidcli/learn/models.py's MODEL_KINDS); model.kind may also name a class
MODEL_KIND_NAMES = ("cnn3d", "mlp_frame", "cnn2d_frame", "cnn2d_stack", "cnn_gru")
_IMPORT_PATH = re.compile(r"(?:[A-Za-z_][\w]*(?:\.[A-Za-z_][\w]*)*|[^:]+\.py):[A-Za-z_]\w*")


@dataclass
class ModelConfig:
    """The paper's 3D-CNN (avoidcli/learn/models.py). Widths are ours; the layer pattern is the paper's."""

    kind: str = "cnn3d"  # cnn3d: the paper's; mlp_frame, cnn2d_frame, cnn2d_stack, cnn_gru for comparison
    # (avoidcli/learn/models.py): fully connected or 2D-CNN on the last frame, 2D-CNN on the T frames stacked
    # as channels, 2D-CNN per frame then a GRU over them. Or your own torch.nn.Module by import path,
    # 'package.module:Class' or 'path/to/file.py:Class' (the interface: docs/custom-models.md)
    channels: tuple[int, int, int, int] = (8, 16, 32, 32)  # filters of the four 3x3x3 convolutions
    hidden: int = 128  # units of the fully connected hidden layer
    dropout: float = 0.0  # dropout before the output layer (the paper uses none)
    init_std: float = 0.0  # truncated-normal std of the weights; 0 = He scaling sqrt(2 / fan_in)
    heading_input: bool = False  # the 3D-CNN also reads the drone's heading (radians) beside the clip's features,
    # as a real drone knows its yaw; the paper's network did not (false). Needs clips made with preprocess.heading

    def __post_init__(self) -> None:
        _check(
            self.kind in MODEL_KIND_NAMES or bool(_IMPORT_PATH.fullmatch(self.kind)),
            "model.kind",
            f"is {self.kind!r}: one of {', '.join(MODEL_KIND_NAMES)}, or a model class by import path, "
            "'package.module:Class' or 'path/to/file.py:Class'",
        )
        _check(all(c >= 1 for c in self.channels) and self.hidden >= 1, "model.channels/hidden", "must each be >= 1")
        _check(0 <= self.dropout < 1, "model.dropout", "must lie in [0, 1)")
        _check(self.init_std >= 0, "model.init_std", "must be >= 0 (0: He scaling)")


# ------------------------------------------------------------------------- train
@dataclass
class PhotometricConfig:
    """Photometric augmentation of training clips: one draw per clip, the same for all its frames
    (a clip is a moment of one flight: its lighting does not flicker), in this order."""

    prob: float = 0.0  # chance per clip of being augmented (0 disables the augmentation)
    brightness: float = 0.25  # add a level drawn in +-this (1 = full range)
    contrast: tuple[float, float] = (0.6, 1.4)  # scale about the clip's mean by a factor in this range
    gamma: tuple[float, float] = (0.7, 1.4)  # then raise to a power in this range
    noise_std: float = 6.0  # then add Gaussian noise of std up to this, in grey levels (0..255)
    blur_prob: float = 0.3  # then, with this chance, a 3x3 box blur

    def __post_init__(self) -> None:
        _check(
            0 <= self.prob <= 1 and 0 <= self.blur_prob <= 1, "train.photometric.prob/blur_prob", "must lie in [0, 1]"
        )
        _check(
            0 <= self.brightness <= 1 and self.noise_std >= 0,
            "train.photometric.brightness/noise_std",
            "need brightness in [0, 1] and noise_std >= 0",
        )
        _check(
            0 < self.contrast[0] <= self.contrast[1] and 0 < self.gamma[0] <= self.gamma[1],
            "train.photometric.contrast/gamma",
            "must be [low, high] with 0 < low <= high",
        )


@dataclass
class TrainConfig:
    """`avoid train`: imitation by cross-entropy on the clips of preprocess's train split."""

    seed: int = 0  # weights, batch order and augmentation all follow from it
    epochs: int = 4  # passes over the training clips (4 with the cosine schedule: the 8 of constant lr took twice
    # the time for no better final network on the validation worlds; README, 'Choosing the quick schedule')
    batch_size: int = 64  # clips per training step
    lr: float = 0.001  # Adam, as in the paper
    lr_schedule: Literal["constant", "cosine"] = "cosine"  # 'cosine': from lr down to 0 over each training run (each
    # DAgger round its own); 'constant': lr throughout, as the paper (configs/paper.yaml keeps it)
    weight_decay: float = 0.0  # Adam's L2 weight decay (the paper uses none)
    class_weights: Literal["none", "balanced"] = "balanced"  # 'balanced': loss weights ~ 1 / class frequency
    flip_augment: bool = True  # mirror half the clips left-right and swap left/right labels
    photometric: PhotometricConfig = field(
        default_factory=PhotometricConfig
    )  # brightness, contrast, gamma, noise, blur
    eval_every: int = 0  # steps between test-split evaluations (metric lines); 0 = five per run
    eval_clips: int = 1000  # test clips per evaluation during training (0 = all); the last uses all
    device: str = "auto"  # 'auto' (CUDA if present), 'cpu', 'cuda', 'cuda:1', ...
    threads: int = 0  # intra-op CPU threads; 0 = torch's default (all cores)
    precision: Literal["auto", "fp32", "bf16"] = "fp32"  # 'fp32' on every machine, so that two processors train
    # the same precision (bf16 where AMX has it gave other networks than fp32 elsewhere: issue 26); 'auto': bf16
    # autocast where the CPU has it natively (AMX, AVX512-BF16) and on CUDA, fp32 elsewhere; 'bf16': always
    channels_last: bool = True  # channels-last 3D layout (faster convolutions on CPU)
    first_conv_fp32: bool = True  # under bf16/fp16 autocast, the 3D-CNN's first convolution (one input channel)
    # runs in fp32: low precision gains nothing there, and on CPU its backward pays a reorder of the largest
    # activation; a quarter off a CPU step (benchmarks/bench_train_step.py); chosen on the validation seeds with
    # 3 DAgger rounds (docs/ABLATION.md, density_first_conv_fp32_rounds3). Eval always runs fp32
    init_from: str = ""  # warm start from this checkpoint's weights (DAgger rounds)
    keep_checkpoints: bool = False  # also keep every evaluation's checkpoint as checkpoints/step_NNNNNNN.pt
    tensorboard: bool = False  # also log every metrics line as TensorBoard scalars in <out>/tensorboard/ (loss/train,
    # acc/test, perf/clips_per_s, ...; needs the tensorboard package: pip install 'avoidcli[tensorboard]')
    depth_weight: float = 0.0  # > 0: an auxiliary head on the hidden layer predicts the depth scan of the clip's
    # last frame (needs clips made with preprocess.depth_bins), its loss (smooth L1 on log metres) weighted by
    # this; the network still flies from grayscale frames alone (DoShiCo's auxiliary depth)

    def __post_init__(self) -> None:
        _check(self.epochs >= 1, "train.epochs", "must be >= 1")
        _check(self.depth_weight >= 0, "train.depth_weight", "must be >= 0 (0: no depth head)")
        _check(self.batch_size >= 1, "train.batch_size", "must be >= 1")
        _check(self.lr > 0, "train.lr", "must be > 0")
        _check(self.seed >= 0, "train.seed", "must be >= 0")
        _check(self.weight_decay >= 0, "train.weight_decay", "must be >= 0")
        _check(
            self.eval_every >= 0 and self.eval_clips >= 0 and self.threads >= 0,
            "train.eval_every/eval_clips/threads",
            "must each be >= 0",
        )


# -------------------------------------------------------------------------- eval
@dataclass
class EvalConfig:
    """`avoid eval`: offline accuracy, and closed-loop flights on unseen test worlds."""

    worlds: tuple[str, ...] = ("{run_dir}/worlds",)  # world files or folders; '{run_dir}' is expanded
    world_kind: Literal["train", "test", "any"] = "test"  # which worlds of those folders to fly
    canonical: bool = True  # also fly the three canonical test maps shipped in worlds/
    fresh_count: int = 0  # also generate this many new test worlds ...
    fresh_seed: int = 1000  # ... from this gen-world seed
    batch_size: int = 64  # worlds flown in lockstep per forward pass (results do not depend on it)
    workers: int = 3  # processes that fly the worlds in lockstep, each its share with its own copy of a
    # CPU network (a GPU network stays in this process, the workers step and render, pipelined);
    # results do not depend on it; 1 = in-process. On 2 cores, the quick run's final network on its
    # 23 worlds (benchmarks/probe_eval_workers.py): 20.9 s in-process, 13.3 s with 2, 12.3 s with 3, 12.5 s with 4
    baselines: bool = True  # also fly always-straight and the scripted pilot on the same worlds
    offline: bool = True  # accuracy and confusion matrix on preprocess's splits
    offline_train_clips: int = 4096  # the train split's accuracy from a seeded sample of this many clips (0 = all;
    # the test split is always whole): DAgger's aggregated train splits reach 20,000+ clips, a fifth of an eval
    device: str = "auto"  # 'auto' (CUDA if present), 'cpu', 'cuda', 'cuda:N'
    threads: int = 0  # intra-op CPU threads of a network flown in this process: 0 = torch's default (all
    # cores) with workers = 1, one thread beside worker processes (they render on the other cores);
    # a worker process that flies its own copy of a CPU network always uses one thread
    video_worlds: tuple[str, ...] = ()  # names of worlds to film with --video (default: the first)

    def __post_init__(self) -> None:
        _check(self.fresh_count >= 0 and self.fresh_seed >= 0, "eval.fresh_count/fresh_seed", "must be >= 0")
        _check(self.offline_train_clips >= 0, "eval.offline_train_clips", "must be >= 0 (0: the whole train split)")
        _check(self.batch_size >= 1 and self.workers >= 1, "eval.batch_size/workers", "must be >= 1")
        _check(self.threads >= 0, "eval.threads", "must be >= 0")


# ------------------------------------------------------------------------ dagger
@dataclass
class DaggerConfig:
    """DAgger rounds: the network flies (mixed with the pilot), the scripted pilot labels."""

    rounds: int = 2  # DAgger rounds on top of the noise variant (3 before the cosine schedule; 4 before
    # density_first_conv_fp32_rounds3)
    episodes: int = 24  # new episodes per round
    beta: float = 0.5  # chance per tick that the pilot's command is flown in round 1 ...
    beta_decay: float = 0.5  # ... multiplied by this each further round
    epochs: int = 1  # training epochs per round, warm-started from the previous round (1 with the cosine schedule;
    # 2, not 3, before it: the same validation suite score, 148/155; docs/ABLATION.md, density_dagger_epochs2)
    validation_worlds: int = 0  # > 0: every round is also flown on this many validation corridors (gen-world
    # test kind, from validation_seed: never the test worlds), and the best round by validation success is kept
    validation_seed: int = 9000  # gen-world seed of the validation corridors (the test worlds' seeds differ)
    patience: int = (
        0  # with validation_worlds: stop after this many rounds without a better validation score (0 = never)
    )
    labeller: Literal["scripted", "human"] = "scripted"  # 'human': each round the person's stand-in (the gated
    # human-like pilot, avoidcli/stages/fly.py) watches the network fly and takes over when a crash is near
    # (HG-DAgger); the takeover ticks are the labels, written as keystroke files and replayed by record
    person: str = ""  # with labeller human: a person's name, who flies each round's flights at the keyboard
    # (avoid fly's front end: the network flies, steering takes over, n hands back); empty: the stand-in

    def __post_init__(self) -> None:
        _check(self.rounds >= 0, "dagger.rounds", "must be >= 0")
        _check(
            self.validation_worlds >= 0 and self.validation_seed >= 0 and self.patience >= 0,
            "dagger.validation_worlds/validation_seed/patience",
            "must each be >= 0",
        )
        _check(self.episodes >= 1 and self.epochs >= 1, "dagger.episodes/epochs", "must be >= 1")
        _check(0 <= self.beta <= 1 and 0 <= self.beta_decay <= 1, "dagger.beta/beta_decay", "must lie in [0, 1]")


# ---------------------------------------------------------------------- pipeline
@dataclass
class PipelineConfig:
    """`avoid pipeline`: plain behaviour cloning, then each remedy, all on the same unseen worlds."""

    noise: NoiseConfig = field(
        default_factory=lambda: NoiseConfig(burst_prob=0.04)
    )  # the noise-injection variant's bursts
    dagger: bool = True  # run DAgger rounds (dagger section) on top of the noise variant
    labeller: Literal["scripted", "human"] = "scripted"  # 'human': every demonstration comes from the person's
    # stand-in flying in real time (bc: its flights; noise: with DART bursts; DAgger: its takeovers), as keystroke
    # files replayed by record; nothing is labelled after the fact by the scripted pilot
    start_jitter_y_m: float = 2.0  # with labeller human: the stand-in's flights start this far off the world's start
    start_jitter_heading_deg: float = 30.0  # ... and turned this much (drawn per flight, written into its file)


# ------------------------------------------------------------------------- study
@dataclass
class StudyConfig:
    """`avoid study`: measurements on a finished pipeline run (avoidcli/experiments/studies.py)."""

    worlds_per_point: int = 20  # fresh unseen test worlds flown per point of a study
    seed: int = 5000  # gen-world seed of the first point's worlds (point i uses seed + i)
    densities: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 5.0)  # the density study's points (training: 2)
    checkpoints_variant: str = "bc"  # whose kept checkpoints the checkpoints study flies
    model_kinds: tuple[str, ...] = ("mlp_frame", "cnn2d_frame", "cnn2d_stack", "cnn3d", "cnn_gru")  # the models study's
    model_epochs: int = 2  # the models study's budget, the same for every kind
    data_minutes: tuple[float, ...] = (5.0, 15.0, 30.0, 60.0)  # the data study's points (bc itself is ~120)

    def __post_init__(self) -> None:
        _check(self.worlds_per_point >= 1, "study.worlds_per_point", "must be >= 1")
        _check(self.seed >= 0, "study.seed", "must be >= 0")
        _check(all(d > 0 for d in self.densities), "study.densities", "each must be > 0")
        _check(
            all(k in MODEL_KIND_NAMES for k in self.model_kinds),
            "study.model_kinds",
            f"each one of {', '.join(MODEL_KIND_NAMES)}",
        )
        _check(self.model_epochs >= 1, "study.model_epochs", "must be >= 1")
        _check(all(m > 0 for m in self.data_minutes), "study.data_minutes", "each must be > 0")


# ---------------------------------------------------------------------------- whole
@dataclass
class Config:
    """The whole pipeline. Each stage reads the sections it needs."""

    run_dir: str = "runs/quick"  # where the stages write, one sub-folder each
    gen_world: GenWorldConfig = field(default_factory=GenWorldConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    pilot: PilotConfig = field(default_factory=PilotConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    dagger: DaggerConfig = field(default_factory=DaggerConfig)
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    study: StudyConfig = field(default_factory=StudyConfig)

    def __post_init__(self) -> None:
        # Across sections: what one stage writes, the next must be able to take
        _check(
            self.model.kind != "cnn3d" or self.preprocess.clip_length >= 4,
            "preprocess.clip_length",
            f"is {self.preprocess.clip_length}, but model.kind cnn3d pools time twice (2x2x2): use clips of >= 4 frames",
        )
        _check(self.run_dir.strip() != "", "run_dir", "must name a folder")


# ------------------------------------------------------------------------- loading
class ConfigError(AvoidError):
    pass


def _check(ok: bool, name: str, fix: str) -> None:
    if not ok:
        raise ConfigError(f"config field '{name}' {fix}")


def to_dict(obj: Any) -> Any:
    """A dataclass as plain YAML-ready data (tuples become lists)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


def _coerce(value: Any, tp: Any, where: str, source: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    bad = lambda what: ConfigError(f"{source}: field '{where}' {what}")  # noqa: E731
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise bad(f"must be a mapping of {tp.__name__} fields, got {type(value).__name__}")
        return from_dict(tp, value, source, prefix=where + ".")
    if origin is Literal:
        if value not in args:
            raise bad(f"must be one of {', '.join(map(repr, args))}, got {value!r}")
        return value
    if origin in (typing.Union, types.UnionType):
        for a in args:
            try:
                return _coerce(value, a, where, source)
            except ConfigError:
                pass
        raise bad(f"has the wrong type: {value!r}")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise bad(f"must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]", source) for i, v in enumerate(value))
        if len(value) != len(args):
            raise bad(f"must be a list of {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a, f"{where}[{i}]", source) for i, (v, a) in enumerate(zip(value, args)))
    if origin is list:
        if not isinstance(value, (list, tuple)):
            raise bad(f"must be a list, got {value!r}")
        return [_coerce(v, args[0], f"{where}[{i}]", source) for i, v in enumerate(value)]
    if tp is bool:
        if not isinstance(value, bool):
            raise bad(f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad(f"must be an integer, got {value!r}")
        if not -(2**63) <= value < 2**63:  # seeds and counts go to numpy and torch as int64
            raise bad(f"must fit in 64 bits, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad(f"must be a number, got {value!r}")
        if not math.isfinite(value):
            raise bad(f"must be a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise bad(f"must be a string, got {value!r}")
        return value
    if tp is type(None):
        if value is not None:
            raise bad("must be null")
        return None
    return value


def from_dict(cls: type, data: dict, source: str = "config", prefix: str = "", base: Any = None) -> Any:
    """Build dataclass ``cls`` from ``data``, rejecting unknown keys.

    Fields missing from ``data`` keep their value in ``base`` (by default ``cls()``), so
    a partial section only changes what it names, however the section's default was made.
    """
    base = cls() if base is None else base
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    for key in data:
        if key not in names:
            close = difflib.get_close_matches(str(key), names, n=1)
            hint = f"did you mean '{prefix}{close[0]}'?" if close else f"valid keys: {', '.join(names)}"
            raise ConfigError(f"{source}: unknown config key {prefix + str(key)!r}; {hint}")
    kwargs = {}
    for key in names:
        current = getattr(base, key)
        if key not in data:
            kwargs[key] = current
        elif dataclasses.is_dataclass(hints[key]):
            value = data[key]
            if not isinstance(value, dict):
                raise ConfigError(
                    f"{source}: field '{prefix}{key}' must be a mapping of "
                    f"{hints[key].__name__} fields, got {type(value).__name__}"
                )
            kwargs[key] = from_dict(hints[key], value, source, prefix + key + ".", current)
        else:
            kwargs[key] = _coerce(data[key], hints[key], prefix + key, source)
    try:
        return cls(**kwargs)
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}") from None


def apply_overrides(data: dict, overrides: list[str], source: str = "--set") -> dict:
    """Apply ``a.b.c=value`` overrides to nested ``data`` (the value is parsed as YAML)."""
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"{source} {item!r}: expected KEY=VALUE, e.g. --set train.lr=0.0003")
        key, raw = item.split("=", 1)
        check_yaml_limits(raw, f"{source} {key.strip()}", "config value")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            value = raw
        node = data
        parts = key.strip().split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{source} {item!r}: {p!r} is not a section")
        node[parts[-1]] = value
    return data


def load_config(path: str | Path | None = None, overrides: list[str] | None = None) -> Config:
    """Load a pipeline config from YAML (or the defaults), then apply overrides."""
    data: dict = {}
    source = "defaults"
    if path is not None:
        path = Path(path)
        source = str(path)
        if not path.is_file():
            raise ConfigError(f"{path}: config file not found; pass an existing file, e.g. --config configs/quick.yaml")
        # the pure-Python loader, as before: PyYAML's C loader reads some odd scalars differently
        loaded = read_yaml(path, "config file", "fix the syntax there", ConfigError, yaml.SafeLoader)
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise ConfigError(f"{path}: a config must be a mapping of sections, e.g. 'sim:'")
        data = loaded
    if overrides:
        data = apply_overrides(data, overrides)
        source += " (with --set)"
    return from_dict(Config, data, source)


def dump_config(cfg: Any) -> str:
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)


# ------------------------------------------------------------------------- explaining
def field_comments(cls: type) -> dict[str, str]:
    """Each field's comment in the dataclass's source (``name: type = default  # comment``,
    continued on the comment-only lines below it): the one place fields are documented."""
    comments: dict[str, str] = {}
    last = None
    for line in inspect.getsource(cls).splitlines():
        m = re.match(r"\s+(\w+): [^#]+?(?:#\s?(.*))?$", line)
        if (
            m
            and not line.strip().startswith(("def ", "#", "@"))
            and m.group(1) in {f.name for f in dataclasses.fields(cls)}
        ):
            last = m.group(1)
            comments[last] = (m.group(2) or "").strip()
        elif last and re.match(r"\s+#", line):
            comments[last] = (comments[last] + " " + line.strip().lstrip("#").strip()).strip()
        else:
            last = None
    return comments


def explain(cfg: Config, section: str | None = None) -> list[dict]:
    """Every field (of ``section``, or of all sections) with its type, default, current value
    and its comment: rows for `avoid config --explain` and docs/config.md."""
    rows: list[dict] = []
    default = Config()

    def walk(cls, current, base, prefix):
        hints = typing.get_type_hints(cls)
        notes = field_comments(cls)
        for f in dataclasses.fields(cls):
            value, dflt = getattr(current, f.name), getattr(base, f.name)
            if dataclasses.is_dataclass(hints[f.name]):
                walk(hints[f.name], value, dflt, f"{prefix}{f.name}.")
                continue
            rows.append(
                {
                    "field": prefix + f.name,
                    "type": _type_name(hints[f.name]),
                    "default": _show(dflt),
                    "value": _show(value),
                    "doc": notes.get(f.name, ""),
                    "section": cls.__doc__ or "",
                }
            )

    names = [f.name for f in dataclasses.fields(Config)]
    if section is None:
        walk(Config, cfg, default, "")
        return rows
    head = section.split(".")[0]
    if head not in names:
        close = difflib.get_close_matches(section, names, n=1)
        raise ConfigError(
            f"--explain {section!r}: no such config section; "
            + (f"did you mean '{close[0]}'?" if close else f"sections: {', '.join(names)}")
        )
    walk(Config, cfg, default, "")
    return [r for r in rows if r["field"] == section or r["field"].startswith(section + ".")]


def _type_name(tp) -> str:
    text = getattr(tp, "__name__", None) if not typing.get_args(tp) else None
    return text or str(tp).replace("typing.", "")


def _show(value) -> str:
    if isinstance(value, tuple):
        value = list(value)
    return json.dumps(value) if not isinstance(value, str) else value


def config_markdown() -> str:
    """docs/config.md: every section and field, from the dataclasses (tests keep it current)."""
    lines = [
        "# Configuration",
        "",
        "Generated from `avoidcli/config.py` by `avoid config --explain --markdown > docs/config.md`; "
        "`tests/test_config.py` fails when it is not current. Every field can be set in a YAML file "
        "(`--config`) or on the command line (`--set section.field=value`).",
        "",
    ]
    section = None
    for r in explain(Config()):
        top = r["field"].split(".")[0] if "." in r["field"] else "(top level)"
        if top != section:
            section = top
            lines += [
                "",
                "## Top level" if top == "(top level)" else f"## `{top}`",
                "",
                r["section"].strip().splitlines()[0] if r["section"] else "",
                "",
                "| field | type | default | meaning |",
                "|---|---|---|---|",
            ]
        doc = r["doc"].replace("|", "\\|")
        lines.append(f"| `{r['field']}` | {r['type'].replace('|', '/')} | `{r['default']}` | {doc} |")
    return "\n".join(lines).replace("\n\n\n", "\n\n") + "\n"
