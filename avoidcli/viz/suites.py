"""A suite report (suite.json, as `avoid suite` writes it) as one recording: every family's success
per checkpoint and baseline on the ``family`` timeline (family i of the report at i) and as bar
charts, and each checkpoint's flights beside it, world by world, so that a family's crashes are one
click away (``flights/<label>/<folder>/map/crash``)."""

from __future__ import annotations

from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from avoidcli.errors import AvoidError
from avoidcli.formats.suite_report import SUITE_REPORT_FORMAT
from avoidcli.formats.world import World
from avoidcli.util.fileio import loads_json

from . import evals

BASELINES = ("scripted", "straight")


def read_report(path: Path) -> dict:
    report = loads_json(path.read_text(), path)
    if not isinstance(report, dict) or report.get("format") != SUITE_REPORT_FORMAT:
        raise AvoidError(f"{path}: not a suite report ({SUITE_REPORT_FORMAT}); pass the suite.json avoid suite wrote")
    return report


def flight_folders(report_path: Path, label: str) -> list[Path]:
    """A checkpoint's eval folders in the suite's output: its label folder (the families without
    simulator settings) and each ``sim-<family>`` folder in it."""
    top = report_path.parent / label
    return [f for f in [top, *sorted(top.glob("sim-*"))] if (f / "results.jsonl").is_file()]


def log_suite(rec: rr.RecordingStream, report_path: Path, worlds: dict[str, World]) -> dict:
    """The leaderboard and every checkpoint's flights (see the module docstring); what was logged."""
    report = read_report(report_path)
    families = [f for f in report["families"] if f["name"] != "all"]
    labels = [c["label"] for c in report["checkpoints"]]
    for i, fam in enumerate(families):
        rec.set_time("family", sequence=i)
        for label in (*labels, *BASELINES):
            st = fam["policies"].get(label)
            if st is None:
                continue
            rec.log(f"leaderboard/{label}", rr.Scalars(float(st["success_rate"])))
            lo, hi = (round(100 * v) for v in st["ci95"])
            text = f"{fam['name']}: {label} {st['successes']}/{st['worlds']} (95% CI {lo}-{hi}%)"
            rec.log("events", rr.TextLog(text, level="INFO" if st["successes"] == st["worlds"] else "WARN"))
    for label in (*labels, *BASELINES):
        rates = [f["policies"].get(label, {}).get("success_rate", 0.0) for f in families]
        rec.log(f"families/{label}", rr.BarChart(rates), static=True)
    rec.log(
        "families/names", rr.TextDocument("\n".join(f"{i}: {f['name']}" for i, f in enumerate(families))), static=True
    )
    flights = 0
    for label in labels:
        start = 0
        for folder in flight_folders(report_path, label):
            prefix = f"flights/{label}/{'plain' if folder.name == label else folder.name}/"
            done = evals.log_eval(rec, folder, worlds, prefix, start)
            start, flights = start + done["worlds"], flights + done["flights"]
    return {"families": len(families), "checkpoints": len(labels), "flights": flights}


def blueprint(labels: list[str]) -> rrb.Blueprint:
    """The leaderboard over the families, the bar charts, and each checkpoint's flights on a map."""
    maps = [rrb.Spatial2DView(origin=f"flights/{label}", name=f"{label}: flights") for label in labels]
    bars = [rrb.BarChartView(origin=f"families/{label}", name=label) for label in (*labels, *BASELINES)]
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(rrb.TimeSeriesView(origin="leaderboard", name="success per family"), *maps),
            rrb.Horizontal(
                rrb.Grid(*bars),
                rrb.TextDocumentView(origin="families/names", name="families"),
                rrb.TextLogView(origin="events", name="events"),
            ),
        ),
        collapse_panels=True,
    )
