"""Eval's results as records: ``summary.json`` (format ``avoid.eval`` v1), the only module that
writes or reads it, and ``EvalRun``, what ``avoid eval`` hands back to its caller.

``summary.json`` (docs/formats-results.md, "Evaluation")::

    format, version       avoid.eval, 1
    checkpoint            path, sha256, step
    worlds                [{name, sha256, canonical}] in the run's order
    policies              {policy: {group: GroupStats}}: policy 'network', 'straight', 'scripted';
                          group 'all', and 'canonical' and 'unseen' where the run flew any
    offline               {split: {clips, accuracy, paper_accuracy, confusion}} or null
    forensics             the network's crash shares (formats/forensics.py: CrashShares)
    paper                 the paper's figures beside ours
    compute               where the network flew (learn.hardware.numerics); a merge lists each shard's
    files                 {file: sha256} of every other file of the folder (checked when read)

``EvalRun`` adds what is not a result: the folder, and how the closed loop ran (``ClosedLoop``:
decisions and seconds where it flew here, the count of shares where it flew on a cluster). It
never goes into a file: the same flights take other times on other machines.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TypedDict

from avoidcli.formats.forensics import CrashShares
from avoidcli.formats.header import read_json
from avoidcli.util.fileio import check_file_hashes, write_json
from avoidcli.util.paths import SUMMARY

EVAL_FORMAT, EVAL_VERSION = "avoid.eval", 1


class GroupStats(TypedDict):
    """Success over a group of flights (``util.stats.group_stats``)."""

    worlds: int
    successes: int
    success_rate: float
    ci95: list[float]  # Wilson, 95%
    crashes: int
    mean_progress_frac: float
    mean_crash_progress_m: float | None
    mean_min_clearance_m: float


class EvalSummary(TypedDict):
    format: str
    version: int
    checkpoint: dict
    worlds: list[dict]
    policies: dict[str, dict[str, GroupStats]]
    offline: dict | None
    forensics: CrashShares
    paper: dict
    compute: dict | list | None
    files: dict[str, str]


@dataclass(frozen=True)
class ClosedLoop:
    """How an eval's closed loop ran: ``decisions`` and ``elapsed_s`` where it flew in this process
    (and its workers), ``shares`` where it flew as shares on a cluster."""

    decisions: int | None = None
    elapsed_s: float | None = None
    shares: int | None = None

    def describe(self) -> str:
        """', N network decisions/s', ', flown as N shares on the cluster', or nothing."""
        if self.shares is not None:
            return f", flown as {self.shares} shares on the cluster"
        if self.decisions is not None and self.elapsed_s is not None:
            return f", {self.decisions / max(self.elapsed_s, 1e-9):.0f} network decisions/s"
        return ""


@dataclass(frozen=True)
class EvalRun:
    """An eval's result as its caller gets it: the summary written, the folder it lies in, how it ran.
    A shard (``avoid eval --shard K/N``) writes no summary (``avoid merge`` does): ``summary`` is None,
    ``shard`` is (K, N) and ``flights`` counts its flights."""

    summary: EvalSummary | None
    out: Path
    closed_loop: ClosedLoop
    shard: tuple[int, int] | None = None
    flights: int = 0


def write_summary(out: Path, summary: EvalSummary) -> None:
    """``<out>/summary.json``: written last, so an eval folder with one is a finished one."""
    write_json(Path(out) / SUMMARY, summary)


def load_summary(path: str | Path) -> EvalSummary:
    """An eval folder's summary.json, checked for format, version and the files it lists."""
    path = Path(path)
    fix = f"run 'avoid eval --out {path.parent}' again"
    summary = read_json(path, EVAL_FORMAT, EVAL_VERSION, fix)
    check_file_hashes(path.parent, summary.get("files"), path, fix)
    return summary
