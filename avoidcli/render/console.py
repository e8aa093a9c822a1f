"""The records of formats/ on the terminal: rich tables, each record's one console renderer
(the words and shares come from render/markdown.py's shared helpers)."""

from __future__ import annotations

import sys
from pathlib import Path

from rich.console import Console
from rich.table import Table

from avoidcli.formats.eval_summary import ClosedLoop, EvalSummary
from avoidcli.formats.suite_report import SuiteReport, labels
from avoidcli.render.markdown import forensics_text, percent
from avoidcli.util.stats import format_group

# Wide enough for the summary tables when output goes to a file or CI log.
console = Console(width=None if sys.stdout.isatty() else 120)
LEFT_COLUMNS = ("name", "kind", "world", "split", "outcome")


def table(title: str, columns: list[str], rows: list[list]) -> None:
    console.print(f"[bold]{title}[/]", highlight=False)
    table_plain(columns, rows)


def table_plain(columns: list[str], rows: list[list]) -> None:
    t = Table()
    for c in columns:
        t.add_column(c, justify="right" if c not in LEFT_COLUMNS else "left")
    for r in rows:
        t.add_row(*[f"{v:.3f}" if isinstance(v, float) else str(v) for v in r])
    console.print(t)


def eval_summary(summary: EvalSummary, out: Path, closed_loop: ClosedLoop | None = None) -> None:
    """avoid eval's (and merge's, and each DAgger round's) table: every policy's success, the offline
    accuracy beside the paper's, the network's crash forensics, where the files are."""
    rows = [
        [
            p,
            format_group(groups.get("unseen")),
            format_group(groups.get("canonical")),
            f"{groups['all']['mean_progress_frac']:.2f}",
            f"{groups['all']['mean_min_clearance_m']:.2f}",
        ]
        for p, groups in summary["policies"].items()
    ]
    speed = closed_loop.describe() if closed_loop is not None else ""
    console.print(
        f"[bold]eval: closed loop on {len(summary['worlds'])} worlds (success, 95% Wilson interval{speed})[/]",
        highlight=False,
    )
    table_plain(["policy", "unseen worlds", "canonical maps", "mean progress", "mean min clearance (m)"], rows)
    off = summary.get("offline")
    if off:
        table_plain(
            ["split", "clips", "accuracy", "paper"],
            [
                [s, off[s]["clips"], percent(off[s]["accuracy"], 1), percent(off[s]["paper_accuracy"])]
                for s in ("train", "test")
            ],
        )
    fx = summary.get("forensics")
    if fx and fx["crashes"]:
        console.print(
            f"crash forensics ({fx['crashes']} crashes of the network, {out / 'crashes'}/): {forensics_text(fx)}",
            highlight=False,
        )
    console.print(
        f"pictures: {out / 'trajectories.png'} and {out / 'trajectories'}/; "
        f"results: {out / 'summary.json'}, {out / 'results.jsonl'}"
    )


def leaderboard(report: SuiteReport) -> None:
    """avoid suite's table (worlds crossed per family and policy) and each checkpoint's crash forensics."""
    lbs = labels(report)
    cols = [*lbs, "scripted", "straight"]
    title = f"suite {report['suite']['name']} ({report['split']} seeds): worlds crossed, 95% Wilson interval"
    console.print(f"[bold]{title}[/]", highlight=False)
    rows = [
        [
            f["name"],
            f["worlds"],
            *[format_group(f["policies"][c]) for c in cols],
            percent(f["ceiling"]["raw_success_rate"]),
        ]
        for f in report["families"]
    ]
    table_plain(["family", "worlds", *cols, "scripted ceiling (raw draws)"], rows)
    for f in report["families"]:
        if f["name"] != "all":
            continue
        for lb in lbs:
            fx = f["forensics"][lb]
            if fx["crashes"]:
                console.print(f"{lb}: {fx['crashes']} crashes; {forensics_text(fx)}", highlight=False)


def pipeline_report(report: dict, seconds: float, report_md: Path) -> None:
    """avoid pipeline's table: each variant's data, offline accuracy and closed-loop success; the final network."""
    console.print(
        f"[bold]pipeline: closed-loop success on the same unseen worlds (95% Wilson interval), {seconds:.0f} s[/]",
        highlight=False,
    )
    table_plain(
        ["variant", "train clips", "test acc (paper 81%)", "train acc (paper 96%)", "unseen worlds", "canonical maps"],
        [
            [
                r["variant"],
                r.get("train_clips", "-"),
                percent(r.get("test_acc"), 1),
                percent(r.get("train_acc"), 1),
                format_group(r["unseen"]),
                format_group(r["canonical"]),
            ]
            for r in report["rows"]
        ],
    )
    final = report["final"]
    console.print(
        f"final network: {final['variant']}; trajectories: {final['eval_dir']}/trajectories.png; "
        f"curves: {Path(final['eval_dir']).parent / 'train' / 'curves.png'}; report: {report_md}"
    )
