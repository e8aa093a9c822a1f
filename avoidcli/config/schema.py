"""The learning pipeline's sections (record, preprocess, model, train, eval, dagger, pipeline,
study) and ``Config``, the whole file. The defaults *are* the quick config (``configs/quick.yaml``
spells them out, and a test keeps the two equal). Field comments as in ``config.sim``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Literal

from avoidcli.config.checks import require, written_when_set
from avoidcli.config.sim import GenWorldConfig, PilotConfig, SimConfig


# --------------------------------------------------------------------------- record
@dataclass
class NoiseConfig:
    """DART-style noise injection: bursts of a random executed command.

    The recorded label stays the pilot's own command, so the data holds recoveries.
    """

    burst_prob: float = 0.0  # chance per tick that a burst starts (0 disables noise)
    burst_ticks: tuple[int, int] = (3, 8)  # burst length range, in ticks

    def __post_init__(self) -> None:
        require(0 <= self.burst_prob <= 1, "noise.burst_prob", "must lie in [0, 1]")
        require(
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
    pilot: Literal["scripted", "keys", "network"] = "scripted"  # 'network': a checkpoint flies, the pilot labels
    checkpoint: str = ""  # the checkpoint that flies when pilot is 'network' (DAgger)
    beta: float = 0.0  # with pilot 'network': chance per tick that the scripted pilot's command is flown instead
    world_kind: Literal["train", "test", "any"] = "train"  # which worlds of a folder to fly
    start_jitter_y_m: float = 2.0  # start y drawn uniformly in +-this (clipped to the free width)
    start_jitter_heading_deg: float = 30.0  # start heading drawn uniformly in +-this
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    sim_mix: str = written_when_set("")  # a suite file (suites/realism.yaml): a share of the episodes is flown
    # under one of its families' sim settings (noise, blur, latency, speed, fog), drawn per episode from rng
    # [seed, i, 1]: demonstrations and DAgger rounds under the harder simulator. Families without a sim
    # mapping (moving obstacles live in the worlds: gen_world.train.moving_share) are not drawn; '' = off
    sim_mix_share: float = written_when_set(0.5)  # with sim_mix: the chance per episode of a harder sim
    sim_mix_families: tuple[str, ...] = written_when_set(())  # with sim_mix: only these of its families
    # (e.g. [dynamics, dynamics_4mps, wind, wind_gusts]: training under the quadrotor); () = every one with a sim
    flow_scan: bool = written_when_set(False)  # also keep each frame's flow scan in the episode file: per image
    # column, how fast the nearest surface at the camera's height moves sideways in the image (pixels a tick,
    # from the simulator's state: Renderer.flow_scan), a privileged target for train.flow_weight, never an input
    gate_std: float = written_when_set(0.0)  # with pilot 'network' and an ensemble checkpoint (avoid ensemble):
    # the scripted pilot also flies each tick where the members disagree by more than this (the largest std of
    # their softmax probabilities over the commands; EnsembleDAgger, Menda et al. 2019); 0 = off

    def __post_init__(self) -> None:
        require(self.seed >= 0, "record.seed", "must be >= 0")
        require(0 <= self.sim_mix_share <= 1, "record.sim_mix_share", "must lie in [0, 1]")
        require(0 <= self.gate_std <= 0.5, "record.gate_std", "must lie in [0, 0.5] (0 = off)")
        require(self.episodes >= 0, "record.episodes", "must be >= 0")
        require(self.workers >= 1, "record.workers", "must be >= 1")
        require(0 <= self.beta <= 1, "record.beta", "must lie in [0, 1]")
        require(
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
    # into this many bins, as a privileged target for train.depth_weight; 0: none
    heading: bool = False  # keep each frame's heading (from the episode's poses), the input of model.heading_input
    flow_bins: int = written_when_set(0)  # > 0: keep each frame's flow scan (episodes recorded with record.flow_scan),
    # in this many bins (each bin the flow of its nearest surface), as a privileged target for train.flow_weight
    passed_weight: float = 0.0  # the weight in the loss of a takeover file's network ticks (labelled with the
    # network's own command, which the person let pass); 0: they are no clip's label, only its history (HG-DAgger)
    switch_weight: float = 1.0  # the weight in the loss of frames near a change of the teacher's command (within
    # switch_window_ticks before or after it): key frames, where a network with history learns when to turn rather
    # than to copy its last command (issue 44). 1 = every frame the same, the paper's
    switch_window_ticks: int = 4  # how near a change a frame must be to take switch_weight

    def __post_init__(self) -> None:
        require(self.seed >= 0, "preprocess.seed", "must be >= 0")
        require(1 <= self.clip_length <= 1000, "clip_length", "must lie in [1, 1000] frames")
        require(0.0 <= self.test_fraction < 1.0, "test_fraction", "must lie in [0, 1)")
        require(
            self.label_lag_ms >= 0, "preprocess.label_lag_ms", "must be >= 0 (labels move earlier in time, never later)"
        )
        require(all(4 <= s <= 512 for s in self.image_size), "image_size", "each side in [4, 512]")
        require(0 <= self.depth_bins <= 512, "preprocess.depth_bins", "must lie in [0, 512] (0: no depth targets)")
        require(0 <= self.flow_bins <= 512, "preprocess.flow_bins", "must lie in [0, 512] (0: no flow targets)")
        require(
            0 <= self.passed_weight <= 1,
            "preprocess.passed_weight",
            "must lie in [0, 1] (0: labels from the person only)",
        )
        require(0 < self.switch_weight <= 100, "preprocess.switch_weight", "must lie in (0, 100] (1: no key frames)")
        require(self.switch_window_ticks >= 0, "preprocess.switch_window_ticks", "must be >= 0 ticks")


# ------------------------------------------------------------------------- model
#: The built-in model families, the one registry of them: model.kind -> the torch.nn.Module subclass that
#: builds it (avoidcli/learn/models.py), named by import path as a user's own class is (docs/custom-models.md),
#: so the config checks a kind without importing torch. model.kind may also name any class by its path.
MODEL_KINDS = {
    "cnn3d": "avoidcli.learn.models:Paper3DCNN",
    "mlp_frame": "avoidcli.learn.models:FrameMLP",
    "cnn2d_frame": "avoidcli.learn.models:Frame2DCNN",
    "cnn2d_stack": "avoidcli.learn.models:Stacked2DCNN",
    "cnn_gru": "avoidcli.learn.models:FrameCNNGRU",
}
MODEL_KIND_NAMES = tuple(MODEL_KINDS)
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
    motion_lags: tuple[int, ...] = ()  # the 3D-CNN also reads, per lag L, each frame minus the one L frames before
    # (frame differences: what moved; the clip's first frames take its first frame as the earlier one), as input
    # channels beside the frames. () = the frames alone, the paper's input. Motion at 1-1.5 m/s is a few tenths of
    # a pixel a frame at 32x32 (issue 44): lags of 2-4 frames make it whole pixels
    frame_stride: int = 1  # the 3D-CNN reads every this-many-th frame of the clip, ending at its last (after the
    # differences are taken at the full rate): with preprocess.clip_length 22 and 3 it sees 8 frames over 21 ticks
    # while still deciding at 15 Hz. 1 = every frame, the paper's

    def __post_init__(self) -> None:
        require(
            self.kind in MODEL_KIND_NAMES or bool(_IMPORT_PATH.fullmatch(self.kind)),
            "model.kind",
            f"is {self.kind!r}: one of {', '.join(MODEL_KIND_NAMES)}, or a model class by import path, "
            "'package.module:Class' or 'path/to/file.py:Class'",
        )
        require(all(c >= 1 for c in self.channels) and self.hidden >= 1, "model.channels/hidden", "must each be >= 1")
        require(0 <= self.dropout < 1, "model.dropout", "must lie in [0, 1)")
        require(self.init_std >= 0, "model.init_std", "must be >= 0 (0: He scaling)")
        require(self.frame_stride >= 1, "model.frame_stride", f"is {self.frame_stride}: must be >= 1 (1: every frame)")
        require(
            all(lag >= 1 for lag in self.motion_lags) and len(set(self.motion_lags)) == len(self.motion_lags),
            "model.motion_lags",
            f"is {list(self.motion_lags)}: each lag a whole number of frames >= 1, none twice (e.g. [2, 4])",
        )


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
        require(
            0 <= self.prob <= 1 and 0 <= self.blur_prob <= 1, "train.photometric.prob/blur_prob", "must lie in [0, 1]"
        )
        require(
            0 <= self.brightness <= 1 and self.noise_std >= 0,
            "train.photometric.brightness/noise_std",
            "need brightness in [0, 1] and noise_std >= 0",
        )
        require(
            0 < self.contrast[0] <= self.contrast[1] and 0 < self.gamma[0] <= self.gamma[1],
            "train.photometric.contrast/gamma",
            "must be [low, high] with 0 < low <= high",
        )


@dataclass
class TrainConfig:
    """`avoid train`: imitation by cross-entropy on the clips of preprocess's train split."""

    seed: int = 0  # weights, batch order and augmentation all follow from it
    epochs: int = 4  # passes over the training clips
    batch_size: int = 64  # clips per training step
    lr: float = 0.001  # Adam, as in the paper
    lr_schedule: Literal["constant", "cosine"] = "cosine"  # 'cosine': from lr down to 0 over each training run (each
    # DAgger round its own); 'constant': lr throughout, as the paper (configs/paper.yaml keeps it)
    weight_decay: float = 0.0  # Adam's L2 weight decay (the paper uses none)
    class_weights: Literal["none", "balanced"] = "balanced"  # 'balanced': loss weights ~ 1 / class frequency
    flip_augment: bool = True  # mirror half the clips left-right and swap left/right labels
    photometric: PhotometricConfig = field(default_factory=PhotometricConfig)  # brightness, contrast, gamma, ...
    eval_every: int = 0  # steps between test-split evaluations (metric lines); 0 = five per run
    eval_clips: int = 1000  # test clips per evaluation during training (0 = all); the last uses all
    device: str = "auto"  # 'auto' (CUDA if present), 'cpu', 'cuda', 'cuda:1', ...
    threads: int = 0  # intra-op CPU threads; 0 = torch's default (all cores)
    precision: Literal["auto", "fp32", "bf16"] = "fp32"  # 'fp32': the same arithmetic on every machine, so two
    # processors train the same network; 'auto': bf16 autocast on CUDA and on a CPU with AMX, fp32 elsewhere
    # (AVX-512 BF16 alone went NaN: hardware.cpu_bf16_training); 'bf16': always
    channels_last: bool = True  # channels-last 3D layout (faster convolutions on CPU)
    first_conv_fp32: bool = True  # under bf16/fp16 autocast, the 3D-CNN's first convolution (one input channel)
    # runs in fp32: low precision gains nothing there, and on CPU its backward pays a reorder of the largest
    # activation (benchmarks/bench_train_step.py). Eval always runs fp32
    init_from: str = ""  # warm start from this checkpoint's weights (DAgger rounds)
    keep_checkpoints: bool = False  # also keep every evaluation's checkpoint as checkpoints/step_NNNNNNN.pt
    tensorboard: bool = False  # also log every metrics line as TensorBoard scalars in <out>/tensorboard/ (loss/train,
    # acc/test, perf/clips_per_s, ...; needs the tensorboard package: pip install 'avoidcli[tensorboard]')
    depth_weight: float = 0.0  # > 0: an auxiliary head on the hidden layer predicts the depth scan of the clip's
    # last frame (needs clips made with preprocess.depth_bins), its loss (smooth L1 on log metres) weighted by
    # this; the network still flies from grayscale frames alone (DoShiCo's auxiliary depth)
    flow_weight: float = written_when_set(0.0)  # > 0: a motion head on the hidden layer predicts the flow scan
    # of the clip's last frame (needs clips made with preprocess.flow_bins): how fast each image region's
    # nearest surface moves sideways, a crossing obstacle's cue; its loss (smooth L1 on pixels a tick) weighted
    # by this. The network still flies from grayscale frames alone

    def __post_init__(self) -> None:
        require(self.epochs >= 1, "train.epochs", "must be >= 1")
        require(self.depth_weight >= 0, "train.depth_weight", "must be >= 0 (0: no depth head)")
        require(self.flow_weight >= 0, "train.flow_weight", "must be >= 0 (0: no motion head)")
        require(self.batch_size >= 1, "train.batch_size", "must be >= 1")
        require(self.lr > 0, "train.lr", "must be > 0")
        require(self.seed >= 0, "train.seed", "must be >= 0")
        require(self.weight_decay >= 0, "train.weight_decay", "must be >= 0")
        require(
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
    # results do not depend on it; 1 = in-process (benchmarks/probe_eval_workers.py compares them)
    baselines: bool = True  # also fly always-straight and the scripted pilot on the same worlds
    offline: bool = True  # accuracy and confusion matrix on preprocess's splits
    offline_train_clips: int = 4096  # the train split's accuracy from a seeded sample of this many clips (0 = all;
    # the test split is always whole): a diagnostic, and DAgger's aggregated train splits grow large
    device: str = "auto"  # 'auto' (CUDA if present), 'cpu', 'cuda', 'cuda:N'
    threads: int = 0  # intra-op CPU threads of a network flown in this process: 0 = torch's default (all
    # cores) with workers = 1, one thread beside worker processes (they render on the other cores);
    # a worker process that flies its own copy of a CPU network always uses one thread
    video_worlds: tuple[str, ...] = ()  # names of worlds to film with --video (default: the first)

    def __post_init__(self) -> None:
        require(self.fresh_count >= 0 and self.fresh_seed >= 0, "eval.fresh_count/fresh_seed", "must be >= 0")
        require(self.offline_train_clips >= 0, "eval.offline_train_clips", "must be >= 0 (0: the whole train split)")
        require(self.batch_size >= 1 and self.workers >= 1, "eval.batch_size/workers", "must be >= 1")
        require(self.threads >= 0, "eval.threads", "must be >= 0")


# ------------------------------------------------------------------------ dagger
@dataclass
class DaggerConfig:
    """DAgger rounds: the network flies (mixed with the pilot), the scripted pilot labels."""

    rounds: int = 2  # DAgger rounds on top of the noise variant
    episodes: int = 24  # new episodes per round
    beta: float = 0.5  # chance per tick that the pilot's command is flown in round 1 ...
    beta_decay: float = 0.5  # ... multiplied by this each further round
    epochs: int = 1  # training epochs per round, warm-started from the previous round
    validation_worlds: int = 0  # > 0: every round is also flown on this many validation corridors (gen-world
    # test kind, from validation_seed: never the test worlds), and the best round by validation success is kept
    validation_seed: int = 9000  # gen-world seed of the validation corridors (the test worlds' seeds differ)
    patience: int = 0  # with validation_worlds: stop after this many rounds without a better score (0: never)
    labeller: Literal["scripted", "human"] = "scripted"  # 'human': each round the person's stand-in (the gated
    # human-like pilot, avoidcli/sim/pilots.py) watches the network fly and takes over when a crash is near
    # (HG-DAgger); the takeover ticks are the labels, written as keystroke files and replayed by record
    person: str = ""  # with labeller human: a person's name, who flies each round's flights at the keyboard
    # (avoid fly's front end: the network flies, steering takes over, n hands back); empty: the stand-in
    members: int = written_when_set(1)  # >= 2: EnsembleDAgger. Each round also trains members - 1 more networks
    # (train.seed + k, each warm-started from its own member of the round before) into dagger<r>/train-m<k>/,
    # and the next round flies their ensemble (dagger<r>/ensemble.json) with record.gate_std as its gate:
    # the teacher flies where they disagree. The round's result stays member 0 (dagger<r>/train/)
    gate_std: float = written_when_set(0.2)  # with members >= 2: the gate's threshold (record.gate_std)

    def __post_init__(self) -> None:
        require(self.rounds >= 0, "dagger.rounds", "must be >= 0")
        require(
            self.validation_worlds >= 0 and self.validation_seed >= 0 and self.patience >= 0,
            "dagger.validation_worlds/validation_seed/patience",
            "must each be >= 0",
        )
        require(self.episodes >= 1 and self.epochs >= 1, "dagger.episodes/epochs", "must be >= 1")
        require(
            1 <= self.members <= 8 and 0 < self.gate_std <= 0.5,
            "dagger.members/gate_std",
            "need members in [1, 8] and gate_std in (0, 0.5]",
        )
        require(0 <= self.beta <= 1 and 0 <= self.beta_decay <= 1, "dagger.beta/beta_decay", "must lie in [0, 1]")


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
        require(self.worlds_per_point >= 1, "study.worlds_per_point", "must be >= 1")
        require(self.seed >= 0, "study.seed", "must be >= 0")
        require(all(d > 0 for d in self.densities), "study.densities", "each must be > 0")
        require(
            all(k in MODEL_KIND_NAMES for k in self.model_kinds),
            "study.model_kinds",
            f"each one of {', '.join(MODEL_KIND_NAMES)}",
        )
        require(self.model_epochs >= 1, "study.model_epochs", "must be >= 1")
        require(all(m > 0 for m in self.data_minutes), "study.data_minutes", "each must be > 0")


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
        require(
            self.model.kind != "cnn3d" or self.preprocess.clip_length >= 4,
            "preprocess.clip_length",
            f"is {self.preprocess.clip_length}, but model.kind cnn3d pools time twice (2x2x2): use clips of >= 4 "
            "frames",
        )
        require(self.run_dir.strip() != "", "run_dir", "must name a folder")
