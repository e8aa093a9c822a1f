"""Typed configuration for every stage, loaded strictly from YAML.

One YAML file configures the whole pipeline; each stage reads its own sections. The package:
``sim`` (the world, simulator and pilot sections) and ``schema`` (the learning sections and the
whole ``Config``): dataclasses with their defaults and checks; ``loading`` (YAML in and out,
``--set`` overrides); ``explain`` (`avoid config --explain`, docs/config.md). Everything is
importable from ``avoidcli.config``.
"""

from avoidcli.config.checks import ConfigError
from avoidcli.config.explain import config_markdown, explain, field_comments
from avoidcli.config.loading import apply_overrides, dump_config, from_dict, load_config, to_dict
from avoidcli.config.schema import (
    MODEL_KIND_NAMES,
    MODEL_KINDS,
    Config,
    DaggerConfig,
    EvalConfig,
    ModelConfig,
    NoiseConfig,
    PhotometricConfig,
    PipelineConfig,
    PreprocessConfig,
    RecordConfig,
    StudyConfig,
    TrainConfig,
)
from avoidcli.config.sim import (
    ArenaConfig,
    CameraConfig,
    GenWorldConfig,
    PilotConfig,
    SensorConfig,
    SimConfig,
    grey_range,
)

__all__ = [
    "MODEL_KIND_NAMES",
    "MODEL_KINDS",
    "ArenaConfig",
    "CameraConfig",
    "Config",
    "ConfigError",
    "DaggerConfig",
    "EvalConfig",
    "GenWorldConfig",
    "ModelConfig",
    "NoiseConfig",
    "PhotometricConfig",
    "PilotConfig",
    "PipelineConfig",
    "PreprocessConfig",
    "RecordConfig",
    "SensorConfig",
    "SimConfig",
    "StudyConfig",
    "TrainConfig",
    "apply_overrides",
    "config_markdown",
    "dump_config",
    "explain",
    "field_comments",
    "from_dict",
    "grey_range",
    "load_config",
    "to_dict",
]
