"""What the results pages are written with: the run's JSON files read and checked, percentages and
metres as the pages print them, markdown tables, and pictures copied beside the page."""

from __future__ import annotations

import shutil
from pathlib import Path

from avoidcli.config import load_config
from avoidcli.formats.clips import CLIPS_FORMAT, CLIPS_VERSION, CLIPS_VERSION_EXTRA
from avoidcli.formats.header import read_json
from avoidcli.formats.summaries import REPORT_FORMAT, REPORT_VERSION, STUDY_FORMAT, STUDY_VERSION, load_summary
from avoidcli.util.fileio import sha256_file
from avoidcli.util.paths import REPORT_JSON, RESOLVED_CONFIG, SUMMARY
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
    }[path.name]
    return read_json(path, fmt, version, fix)


def pct(v, digits: int = 1) -> str:
    return "-" if v is None else f"{100 * v:.{digits}f}%"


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
