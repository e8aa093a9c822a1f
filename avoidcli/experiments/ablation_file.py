"""The ablation file (format ``avoid.ablation`` v1, see avoidcli/experiments/ablation.py and
ablations/quick.yaml), read by the config's typed loader and checked: its levers, the config each
lever runs (``lever_config``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from avoidcli.config import Config, ConfigError, apply_overrides, from_dict, load_config, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.header import check_header
from avoidcli.util.fileio import read_yaml

ABLATION_FORMAT = "avoid.ablation"


ABLATION_VERSION = 1


FIX = "see the format in avoidcli/experiments/ablation.py and ablations/quick.yaml"


@dataclass
class Lever:
    name: str
    description: str
    overrides: list[str]
    ensemble: list[str]  # other levers whose final networks fly together (no pipeline of its own)


@dataclass
class Ablation:
    path: Path
    config: Path
    suite: Path
    split: str
    runs_dir: Path
    baseline: str
    levers: list[Lever]
    record: Path | None = None  # the committed copy of the report (rows of runs not on this disk)


@dataclass
class LeverFile:
    """A lever as the ablation file writes it."""

    name: str = ""  # the lever's name: its run folder under runs_dir and its row in the table
    description: str = ""
    set: list[str] = field(default_factory=list)  # KEY=VALUE overrides of the config
    ensemble: list[str] = field(default_factory=list)  # levers above it whose final networks fly together


@dataclass
class AblationFile:
    """An ablation file, read by the config's typed loader (unknown keys and wrong types name the field)."""

    format: str = ABLATION_FORMAT
    version: int = ABLATION_VERSION
    config: str = ""  # the pipeline config every lever starts from
    suite: str = ""  # the suite whose validation seeds score each lever
    split: str = "validation"  # always validation: levers are chosen on validation seeds only
    runs_dir: str = ""  # where each lever's pipeline runs
    record: str = ""  # the committed copy of the report (rows of runs not on this disk)
    baseline: str = ""  # the lever the others are read against
    levers: list[LeverFile] = field(default_factory=list)


def load_ablation(path: str | Path) -> Ablation:
    path = Path(path)
    if not path.is_file():
        raise AvoidError(f"{path}: ablation file not found; pass ablations/quick.yaml")
    data = read_yaml(path, "ablation file", f"fix the syntax ({FIX})")
    if not isinstance(data, dict):
        raise AvoidError(f"{path}: an ablation file is a mapping; {FIX}")
    check_header(data, ABLATION_FORMAT, ABLATION_VERSION, path, FIX)
    raw = from_dict(AblationFile, data, str(path))
    for key in ("config", "suite", "runs_dir", "baseline"):
        if not getattr(raw, key):
            raise AvoidError(f"{path}: field '{key}' must be a non-empty string; {FIX}")
    if raw.split != "validation":
        raise AvoidError(f"{path}: field 'split' is {raw.split!r}: levers are chosen on validation seeds only")
    levers, names = [], set()
    for i, lv in enumerate(raw.levers):
        if not lv.name:
            raise AvoidError(f"{path}: field 'levers[{i}].name' must be a non-empty string; {FIX}")
        if any(m not in names for m in lv.ensemble) or len(lv.ensemble) == 1:
            raise AvoidError(f"{path}: field 'levers[{i}].ensemble' must list two or more levers named above it")
        if lv.name in names:
            raise AvoidError(f"{path}: field 'levers[{i}].name' {lv.name!r} is used twice")
        names.add(lv.name)
        levers.append(Lever(lv.name, lv.description, lv.set, lv.ensemble))
    if raw.baseline not in names:
        raise AvoidError(f"{path}: field 'baseline' {raw.baseline!r} names no lever; pick one of {', '.join(names)}")
    return Ablation(
        path,
        Path(raw.config),
        Path(raw.suite),
        raw.split,
        Path(raw.runs_dir),
        raw.baseline,
        levers,
        Path(raw.record) if raw.record else None,
    )


def lever_config(ab: Ablation, lever: Lever) -> Config:
    base = load_config(ab.config)
    try:
        raw = apply_overrides(
            to_dict(base), [*lever.overrides, f"run_dir={ab.runs_dir / lever.name}"], f"{ab.path}: lever {lever.name}"
        )
        return from_dict(Config, raw, f"{ab.path}: lever {lever.name}")
    except ConfigError as e:
        raise AvoidError(str(e)) from None
