"""What the results pages are written with: the run's JSON files read and checked, percentages and
metres as the pages print them, markdown tables, and pictures copied beside the page."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from avoidcli.config import Config, load_config
from avoidcli.formats.clips import CLIPS_FORMAT, CLIPS_VERSION, CLIPS_VERSION_EXTRA
from avoidcli.formats.eval_summary import load_summary
from avoidcli.formats.header import read_json
from avoidcli.formats.pipeline_report import REPORT_FORMAT, REPORT_VERSION
from avoidcli.formats.suite_report import SUITE_REPORT_FORMAT, SUITE_REPORT_VERSION
from avoidcli.formats.summaries import STUDY_FORMAT, STUDY_VERSION
from avoidcli.render.markdown import percent
from avoidcli.util.fileio import sha256_file
from avoidcli.util.paths import REPORT_JSON, RESOLVED_CONFIG, SUITE_JSON, SUMMARY
from avoidcli.util.stats import format_group


def load_run_file(path: Path) -> dict | None:
    """One of the run's JSON files, checked for its format and version (None when missing)."""
    if not path.is_file():
        return None
    if path.name == SUMMARY:
        return load_summary(path)
    fmt, version, fix = {
        REPORT_JSON: (REPORT_FORMAT, REPORT_VERSION, "run 'avoid pipeline' again"),
        "meta.json": (CLIPS_FORMAT, (CLIPS_VERSION, CLIPS_VERSION_EXTRA), "run 'avoid preprocess' again"),
        "study.json": (STUDY_FORMAT, STUDY_VERSION, "run 'avoid study' again"),
        SUITE_JSON: (SUITE_REPORT_FORMAT, SUITE_REPORT_VERSION, "run 'avoid suite' again"),  # the lead's suites
    }[path.name]
    return read_json(path, fmt, version, fix)


def pct(v, digits: int = 1) -> str:
    """A share as the pages print it (one decimal unless told): render.markdown.percent's."""
    return percent(v, digits)


def metres(v) -> str:
    return "-" if v is None else f"{v:.1f}"


def copy_picture(src: Path, images: Path, name: str, rel_to: Path) -> str:
    images.mkdir(parents=True, exist_ok=True)
    dst = images / name
    shutil.copyfile(src, dst)
    return str(dst.relative_to(rel_to))


def run_config(run_dir: Path):
    """The run's resolved config (config.yaml), or None where it is missing."""
    path = run_dir / RESOLVED_CONFIG
    return load_config(path, []) if path.is_file() else None


def same_worlds(a: Path, b: Path) -> bool:
    files = sorted(p.name for p in a.glob("*.yaml"))
    return (
        bool(files)
        and files == sorted(p.name for p in b.glob("*.yaml"))
        and all(sha256_file(a / f) == sha256_file(b / f) for f in files)
    )


def policy_table(rows: list[dict], key: str) -> str:
    keys = list(dict.fromkeys(r[key] for r in rows))
    lines = [f"| {key} | network | scripted pilot | always straight |", "|---|---|---|---|"]
    for k in keys:
        by = {r["policy"]: r for r in rows if r[key] == k}
        lines.append(
            f"| {k} | " + " | ".join(format_group(by.get(p)) for p in ("network", "scripted", "straight")) + " |"
        )
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class RunView:
    """What every section of docs/RESULTS.md reads: the run's files, loaded once, and the page being written
    (``lines``, appended to through ``add``)."""

    run_dir: Path  # the paper-scale run, as given
    out: Path  # the report being written (docs/RESULTS.md)
    ship_to: Path  # where section 11 says to ship the final network
    report: dict  # report.json
    docs: Path  # the folder of ``out``
    show: Callable[[str | Path], str]  # a path the run recorded, shown under run_dir as given here
    images: Path  # where the report's pictures go
    bc: dict | None  # report.json's bc row
    final: dict  # report.json's final row
    bc_sum: dict | None  # the bc variant's eval summary.json
    final_sum: dict | None  # the final variant's eval summary.json
    meta: dict | None  # the bc clips' meta.json
    lines: list[str]  # the page so far
    add: Callable[[str], None]  # appends one line (or block) to ``lines``
    machine: str  # report.json's machine, in words
    run_cfg: Config | None  # the run's resolved config.yaml
    fps: float  # the run's control rate
