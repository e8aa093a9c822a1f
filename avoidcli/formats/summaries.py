"""Eval's summary (avoid.eval), the baselines' stored flights (avoid.baseline-flight), the pipeline
report (avoid.report) and study results (avoid.study): formats and checked readers."""

from __future__ import annotations

from pathlib import Path

from avoidcli.formats.header import read_json
from avoidcli.util.fileio import check_file_hashes

EVAL_FORMAT, EVAL_VERSION = "avoid.eval", 1


BASELINE_FORMAT, BASELINE_VERSION = "avoid.baseline-flight", 1


def load_summary(path: str | Path) -> dict:
    """An eval folder's summary.json, checked for format, version and the files it lists."""
    path = Path(path)
    fix = f"run 'avoid eval --out {path.parent}' again"
    summary = read_json(path, EVAL_FORMAT, EVAL_VERSION, fix)
    check_file_hashes(path.parent, summary.get("files"), path, fix)
    return summary


REPORT_FORMAT, REPORT_VERSION = "avoid.report", 1


STUDY_FORMAT, STUDY_VERSION = "avoid.study", 1
