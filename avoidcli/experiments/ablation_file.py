"""The ablation file (format ``avoid.ablation`` v1, see avoidcli/experiments/ablation.py and
ablations/quick.yaml), read by the config's typed loader and checked: its levers, the config each
lever runs (``lever_config``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from avoidcli.config import Config, ConfigError, apply_overrides, from_dict, load_config, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.header import check_header
from avoidcli.util import reuse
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
class SearchParam:
    """One config field (``key``) a search draws: between ``low`` and ``high`` (on a log scale where ``log``;
    whole numbers where ``integer``), or one of ``choices`` (values as ``--set`` takes them)."""

    key: str = ""  # the config field, as --set names it (train.lr)
    low: float = 0.0
    high: float = 0.0
    log: bool = False
    integer: bool = False
    choices: list[str] = field(default_factory=list)


@dataclass
class Search:
    """The ablation file's ``search:`` section: config fields searched with Ray Tune and Optuna's TPE
    sampler, each trial a whole pipeline scored on the validation suite; the best trial is the row
    ``name`` of the table."""

    name: str = ""
    description: str = ""
    trials: int = 0
    seed: int = 0
    concurrent: int = 1  # trials at once; 1: the sampler sees every result before the next draw (same trials each run)
    cpus_per_trial: float = 2.0
    params: list[SearchParam] = field(default_factory=list)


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
    search: Search | None = None
    focus: list[str] = field(default_factory=list)  # the families the levers are about (AblationFile.focus)
    kernels: str = ""  # the instruction set every lever's kernels run with (AblationFile.kernels); '' any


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
    search: Search = field(default_factory=Search)  # optional: no params, no search
    # optional: the suite families the levers are about; the table pools them in a column of their own
    # (with the interval and the difference to the baseline), and the page per family shows each lever's
    # crash forensics on each of them
    focus: list[str] = field(default_factory=list)
    # optional: the instruction set (e.g. AVX2) ATen's and oneDNN's kernels must use in every lever's run:
    # training's bits follow it. A run flown with other kernels gives no row, and none is flown here with them
    kernels: str = ""


def kernels_mismatch(kernels: str, machine: dict) -> str | None:
    """Why a run's or this process's machine (``numerics``/``machine_info`` fields) did not use ``kernels``."""
    aten = machine.get("cpu_capability") or machine.get("aten_isa") or ""
    onednn = machine.get("onednn_isa") or ""
    want = kernels.lower().replace("-", "")  # ATen says AVX512, oneDNN AVX-512
    if not kernels or all(want in have.lower().replace("-", "") for have in (aten, onednn)):
        return None
    return f"its kernels are ATen {aten or 'unknown'} and oneDNN {onednn or 'unknown'}, not {kernels}"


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
    search = _checked_search(path, raw.search, names) if raw.search.params else None
    if len(set(raw.focus)) != len(raw.focus) or not all(raw.focus):
        raise AvoidError(f"{path}: field 'focus' must list suite families, each once; {FIX}")
    return Ablation(
        path,
        Path(raw.config),
        Path(raw.suite),
        raw.split,
        Path(raw.runs_dir),
        raw.baseline,
        levers,
        Path(raw.record) if raw.record else None,
        search,
        list(raw.focus),
        raw.kernels,
    )


def _checked_search(path: Path, s: Search, names: set[str]) -> Search:
    if not s.name or s.name in names:
        raise AvoidError(f"{path}: field 'search.name' must be a name no lever has (the best trial's row)")
    if s.trials < 1 or s.concurrent < 1 or s.cpus_per_trial <= 0:
        raise AvoidError(f"{path}: fields 'search.trials' and 'search.concurrent' must be >= 1, 'cpus_per_trial' > 0")
    for i, p in enumerate(s.params):
        ranged = p.high > p.low and (p.low > 0 or not p.log)
        if not p.key or (not p.choices and not ranged):
            raise AvoidError(
                f"{path}: field 'search.params[{i}]' needs a 'key' and 'choices', or 'low' < 'high' "
                "(low > 0 on a log scale)"
            )
    return s


def lever_config(ab: Ablation, lever: Lever) -> Config:
    base = load_config(ab.config)
    try:
        raw = apply_overrides(
            to_dict(base), [*lever.overrides, f"run_dir={ab.runs_dir / lever.name}"], f"{ab.path}: lever {lever.name}"
        )
        return from_dict(Config, raw, f"{ab.path}: lever {lever.name}")
    except ConfigError as e:
        raise AvoidError(str(e)) from None


LEVER_KEY = "lever-key.json"  # in a lever's run folder: the key its pipeline ran under
PIPELINE_CODE = ("avoidcli.experiments.pipeline", "avoidcli.stages.suite")  # what makes a row's numbers


def result_config(cfg: Config) -> dict:
    """The settings a lever's results depend on: its resolved config without the run folder and
    the worker counts (results never depend on them: make repro)."""

    def strip(d):
        return {k: strip(v) if isinstance(v, dict) else v for k, v in d.items() if k not in ("run_dir", "workers")}

    return strip(to_dict(cfg))


def lever_key(cfg: Config) -> dict:
    return reuse.make_key("lever run", {}, {"lever": result_config(cfg)}, reuse.code_key(*PIPELINE_CODE))
