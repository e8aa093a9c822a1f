"""The robustness suite's report as a record: ``suite.json`` (format ``avoid.suite-report`` v1), the
only module that writes or reads it (``avoid suite`` makes it: avoidcli/stages/suite.py)::

    format, version    avoid.suite-report, 1
    code               the commit that flew it (util.provenance.code_provenance)
    machine            the machine that ran avoid suite (learn.hardware.machine_info); reports
                       written before it was kept have none
    suite              name, file, sha256 of the suite file
    split              test (reporting) or validation (choosing)
    checkpoints        [{label, path, sha256, step, flights: flown|reused, key_sha256}]
    families           [FamilyRow], one per family and, with more than one, 'all' (pooled)
    elapsed_s          the run's wall time (volatile for avoid manifest)

A FamilyRow: name, description, worlds, ``policies`` {label or 'scripted' or 'straight': GroupStats},
``forensics`` {label: CrashShares}, the scripted pilot's ``ceiling`` on raw draws, and ``sim`` (the
family's simulator settings) where it sets some.
"""

from __future__ import annotations

from pathlib import Path
from typing import NotRequired, TypedDict

from avoidcli.formats.eval_summary import GroupStats
from avoidcli.formats.forensics import CrashShares
from avoidcli.formats.header import read_json
from avoidcli.util.fileio import write_json
from avoidcli.util.paths import SUITE_JSON

SUITE_REPORT_FORMAT, SUITE_REPORT_VERSION = "avoid.suite-report", 1


class Ceiling(TypedDict):
    """The scripted pilot on gen-world's raw draws, before the filter that keeps only crossable worlds."""

    raw_draws: int
    raw_crossed: int
    raw_success_rate: float
    ci95: list[float]
    refused_share: float


class FamilyRow(TypedDict, total=False):
    name: str
    description: str
    worlds: int
    policies: dict[str, GroupStats]
    forensics: dict[str, CrashShares]
    ceiling: Ceiling
    sim: dict  # only where the family sets simulator fields


class SuiteReport(TypedDict):
    format: str
    version: int
    code: dict
    machine: NotRequired[dict]
    suite: dict
    split: str
    checkpoints: list[dict]
    families: list[FamilyRow]
    elapsed_s: float


def labels(report: SuiteReport) -> list[str]:
    """The report's checkpoint labels, in its column order."""
    return [c["label"] for c in report["checkpoints"]]


def pooled(report: SuiteReport) -> FamilyRow:
    """The row that pools every family ('all'), or the one family's row where the suite flew one."""
    rows = report["families"]
    return next((f for f in rows if f["name"] == "all"), rows[0])


def write_report(out: Path, report: SuiteReport) -> None:
    write_json(Path(out) / SUITE_JSON, report)


def load_report(path: str | Path, fix: str | None = None) -> SuiteReport:
    """A suite.json (or the folder holding it), checked for format and version; ``fix`` is what the
    error tells the reader to do (default: run the suite into its folder again)."""
    path = Path(path)
    path = path / SUITE_JSON if path.is_dir() else path
    fix = fix or f"run 'avoid suite --out {path.parent}' again"
    return read_json(path, SUITE_REPORT_FORMAT, SUITE_REPORT_VERSION, fix)
