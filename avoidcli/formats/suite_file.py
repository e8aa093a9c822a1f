"""The suite file `avoid suite` reads, format ``avoid.suite`` version 1 (YAML; ``suites/standard.yaml``,
``suites/realism.yaml``)::

    format: avoid.suite
    version: 1
    name: standard
    description: ...
    base:                        # ArenaConfig fields over the built-in test corridor (avoidcli/config/sim.py)
      length_m: 100.0
    max_attempts: 50             # gen-world's crossability filter, per world
    families:
    - name: denser_2x            # letters, digits, '_', '.' and '-'; names the world files
      description: twice the training density
      arena: {obstacle_density: 4.0}   # ArenaConfig fields over base
      sim: {latency_ticks: 2}          # optional: SimConfig fields over the run's sim section
      test: {seed: 70200, count: 20}   # the reported worlds: never used to choose anything
      validation: {seed: 80200, count: 10}   # other seeds, for choosing levers and checkpoints
    include: [realism.yaml]      # optional: other suite files (beside this one) whose families
                                 # follow this file's, each with its own base (suites/harder.yaml)

Every key is checked by the config's typed loader: an unknown key names the closest valid one,
a value of the wrong type or out of range names its field. A family's ``sim`` mapping sets the
simulator its worlds are generated, flown and judged under (every checkpoint and both baselines
alike), over whatever the run's config says; nested sections merge field by field
(``sensor: {read_noise_std: 6}`` changes only that field).

A suite that includes others is one leaderboard over all their families (an ablation scored on
both suites at once); its sha256 covers its own bytes and every included suite's, so a result
keyed by it goes stale when any of them changes. Included suites keep their own seeds and must
share the including file's ``max_attempts``; family names stay unique across all of them.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path

from avoidcli.config import ArenaConfig, SimConfig, from_dict
from avoidcli.config.checks import require
from avoidcli.errors import AvoidError
from avoidcli.formats.header import check_header
from avoidcli.formats.world import NAME_CHARS
from avoidcli.util.fileio import read_yaml, sha256_file
from avoidcli.util.reuse import json_digest

SUITE_FORMAT = "avoid.suite"
SUITE_VERSION = 1
SPLITS = ("test", "validation")
FIX = "see the format in avoidcli/formats/suite_file.py and suites/standard.yaml"


@dataclass
class Family:
    name: str
    description: str
    arena: ArenaConfig
    seeds: dict  # split -> (seed, count)
    sim: dict = field(default_factory=dict)  # SimConfig fields over the run's sim section, as the file writes them
    source: str = ""  # the suite file, for the messages of sim_over

    def sim_over(self, sim: SimConfig) -> SimConfig:
        """The simulator this family flies under: its ``sim`` fields over ``sim`` (``sim`` itself,
        the same object, where it sets none, so a family without them flies the run's settings)."""
        if not self.sim:
            return sim
        return from_dict(SimConfig, self.sim, self.source, f"families[{self.name}].sim.", copy.deepcopy(sim))


@dataclass
class Suite:
    name: str
    description: str
    path: Path
    sha256: str
    max_attempts: int
    families: list[Family]


@dataclass
class SplitSeeds:
    """One split's worlds of a family: from this gen-world seed, this many."""

    seed: int = 0  # gen-world seed of the split's worlds
    count: int = 1  # how many worlds

    def __post_init__(self) -> None:
        require(self.seed >= 0 and self.count >= 1, "seed/count", "needs seed >= 0 and count >= 1")


@dataclass
class FamilyFile:
    """A family as the suite file writes it (the format in this module's docstring)."""

    name: str = ""  # letters, digits, '_', '.' and '-' (at most 60); names the world files
    description: str = ""
    arena: dict = field(default_factory=dict)  # ArenaConfig fields over the suite's base
    sim: dict = field(default_factory=dict)  # SimConfig fields over the run's sim section (latency, sensor, ...)
    test: SplitSeeds | None = None  # the reported worlds: never used to choose anything
    validation: SplitSeeds | None = None  # other seeds, for choosing levers and checkpoints


@dataclass
class SuiteFile:
    """A suite file, read by the config's typed loader (unknown keys and wrong types name the field)."""

    format: str = SUITE_FORMAT
    version: int = SUITE_VERSION
    name: str = ""
    description: str = ""
    base: dict = field(default_factory=dict)  # ArenaConfig fields over the built-in test corridor
    max_attempts: int = 50  # gen-world's crossability filter, per world
    families: list[FamilyFile] = field(default_factory=list)
    include: list[str] = field(default_factory=list)  # other suite files, relative to this one's folder

    def __post_init__(self) -> None:
        require(self.max_attempts >= 1, "max_attempts", "must be an integer >= 1")


def load_suite(path: str | Path, _within: tuple[Path, ...] = ()) -> Suite:
    """A suite file, checked: header, known keys and types (the typed loader), every family's arena
    a valid ArenaConfig over the base and its sim a valid SimConfig over the defaults, unique names,
    both splits, validation seeds apart from test seeds."""
    path = Path(path)
    if not path.is_file():
        raise AvoidError(f"{path}: suite file not found; pass --suite suites/standard.yaml")
    data = read_yaml(path, "suite file", f"fix the syntax ({FIX})")
    src = str(path)
    if not isinstance(data, dict):
        raise AvoidError(f"{src}: a suite file is a mapping; {FIX}")
    check_header(data, SUITE_FORMAT, SUITE_VERSION, src, FIX)
    raw = from_dict(SuiteFile, data, src)
    if not raw.families and not raw.include:
        raise AvoidError(f"{src}: field 'families' must be a non-empty list; {FIX}")
    base = from_dict(ArenaConfig, raw.base, src, "base.", ArenaConfig(length_m=100.0))
    families, names = [], set()
    for i, f in enumerate(raw.families):
        w = f"families[{i}]."
        if not f.name or not set(f.name) <= NAME_CHARS or len(f.name) > 60 or f.name in names:
            raise AvoidError(
                f"{src}: field '{w}name' {f.name!r} must be unique, at most 60 letters, digits, '_', '.' or '-'"
            )
        names.add(f.name)
        arena = from_dict(ArenaConfig, f.arena, src, w + "arena.", copy.deepcopy(base))
        from_dict(SimConfig, f.sim, src, w + "sim.")  # checked here, applied over the run's sim when flown
        for split in SPLITS:
            if getattr(f, split) is None:
                raise AvoidError(f"{src}: field '{w}{split}' must be a mapping {{seed: S, count: N}}; {FIX}")
        seeds = {split: (getattr(f, split).seed, getattr(f, split).count) for split in SPLITS}
        families.append(Family(f.name, f.description, arena, seeds, f.sim, src))
    included = _included(path, raw, _within)
    for sub in included:
        for f in sub.families:
            if f.name in names:
                raise AvoidError(f"{src}: family '{f.name}' of the included {sub.path} is also named here; rename one")
            names.add(f.name)
            families.append(f)
    test_seeds = {f.seeds["test"][0] for f in families}
    for f in families:
        if f.seeds["validation"][0] in test_seeds:
            raise AvoidError(
                f"{src}: family '{f.name}': its validation seed {f.seeds['validation'][0]} is a test "
                "seed; validation worlds must never be test worlds"
            )
    sha = sha256_file(path)
    if included:  # the file alone would not name what is flown: its included suites' contents too
        sha = json_digest({"file": sha, "include": [sub.sha256 for sub in included]})
    return Suite(raw.name or path.stem, raw.description, path, sha, raw.max_attempts, families)


def _included(path: Path, raw: SuiteFile, within: tuple[Path, ...]) -> list[Suite]:
    """The suites ``path`` includes, each loaded and checked, in the order it names them."""
    subs = []
    for i, name in enumerate(raw.include):
        sub_path = (path.parent / name).resolve()
        if sub_path in (*within, path.resolve()):
            raise AvoidError(f"{path}: field 'include[{i}]' {name!r} includes this suite again; remove the cycle")
        sub = load_suite(sub_path, (*within, path.resolve()))
        if sub.max_attempts != raw.max_attempts:
            raise AvoidError(
                f"{path}: field 'include[{i}]' {name!r} has max_attempts {sub.max_attempts}, this file "
                f"{raw.max_attempts}; set the same in both (gen-world's filter is the suite's)"
            )
        subs.append(sub)
    return subs
