"""Shared benchmark plumbing: a row is (figure, value, baseline, ratio, target, note)."""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import asdict, dataclass
from pathlib import Path


@dataclass
class Row:
    figure: str  # what is measured
    value: float  # the measurement
    baseline_name: str  # what it is compared with, measured in the same run
    baseline: float
    unit: str
    target: str  # the bar, as a ratio, e.g. '>= 0.70'
    passed: bool | None = None

    @property
    def ratio(self) -> float:
        return self.value / self.baseline if self.baseline else float("nan")


def check(ratio: float, target: str) -> bool:
    op, num = target.split()
    return ratio >= float(num) if op == ">=" else ratio <= float(num)


def make_row(figure, value, baseline_name, baseline, unit, target) -> Row:
    r = Row(figure, value, baseline_name, baseline, unit, target)
    r.passed = check(r.ratio, target) if target else None
    return r


def timer() -> float:
    return time.perf_counter()


def machine() -> dict:
    from avoidcli.learn.hardware import machine_info
    from avoidcli.util.provenance import code_provenance

    m = machine_info()
    return {
        "platform": platform.platform(),
        "processor": m["cpu"],
        "cpu_id": m["cpu_id"],
        "cpu_isa": m["cpu_isa"],
        "aten_isa": m["cpu_capability"],
        "onednn_isa": m["onednn_isa"],
        "threads": m["threads"],
        **({"pins": m["pins"]} if m.get("pins") else {}),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "torch": m["torch"],
        "code": code_provenance(),
    }


def describe(m: dict) -> str:
    """The benchmark machine in one line: processor, its numbers, and the kernels' instruction sets."""
    return (
        f"{m['processor']} ({m.get('cpu_id') or '?'}), {m['cpus']} cores; kernels: ATen {m.get('aten_isa')}, "
        f"oneDNN {m.get('onednn_isa')}, {m.get('threads')} threads; torch {m['torch']}"
    )


def row_line(r: Row) -> str:
    """One finished row, printed as it comes (the table follows at the end)."""
    ok = {True: "ok", False: "NOT MET", None: "-"}[r.passed]
    return (
        f"  {r.figure}: {r.value:,.1f} {r.unit} against {r.baseline_name} {r.baseline:,.1f} {r.unit}: "
        f"ratio {r.ratio:.2f} (target {r.target or '-'}: {ok})"
    )


def write_results(rows: list[Row], path: Path, elapsed_s: float | None = None) -> None:
    """bench.json: the machine, every row, and the whole run's wall time (the timings table reads it)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"machine": machine(), "rows": [{**asdict(r), "ratio": r.ratio} for r in rows]}
    if elapsed_s is not None:
        data["elapsed_s"] = round(elapsed_s, 1)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)


def print_table(rows: list[Row], machine_line: str | None = None) -> None:
    from rich.console import Console
    from rich.table import Table

    title = "avoid benchmarks (ratios against baselines measured in the same run)"
    t = Table(title=title + (f"\non {machine_line}" if machine_line else ""), title_justify="left")
    for c in ("figure", "value", "baseline", "ratio", "target", "ok"):
        t.add_column(c, justify="left" if c in ("figure", "baseline") else "right")
    for r in rows:
        t.add_row(
            r.figure,
            f"{r.value:,.1f} {r.unit}",
            f"{r.baseline_name}: {r.baseline:,.1f} {r.unit}",
            f"{r.ratio:.2f}",
            r.target or "-",
            {True: "yes", False: "NO", None: "-"}[r.passed],
        )
    Console(width=160).print(t)
