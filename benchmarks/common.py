"""Shared benchmark plumbing: a row is (figure, value, baseline, ratio, bound, target).

Every row with a target says what limits it (``bound``, in words) and, where the limit is a
ratio, the ratio it reaches at that limit (``bound_ratio``). Examples: record against the raw
renderer cannot pass 1.0, and 2 workers against 1 cannot pass 2.0 on 2 cores. A target is then a
stated fraction of that bound. ``make_row`` refuses a target past its bound: a bar that no code
could reach says nothing. A row whose baseline is another way of doing the same work (a
reference, not a limit) names the limit in words and has no ``bound_ratio``. A row measured
only on a machine this one is not (a GPU's) keeps its place with ``value`` None: "not measured
here", and its ``note`` says where it would be measured.
"""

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
    bound: str = ""  # what limits the ratio, in words (every row with a target names one)
    bound_ratio: float | None = None  # the ratio at that limit (None: a reference, the limit in words only)
    note: str = ""  # how it was measured where it was not measured here

    @property
    def ratio(self) -> float:
        if self.value is None or self.baseline is None or not self.baseline:
            return float("nan")
        return self.value / self.baseline

    def target_of_bound(self) -> str:
        """The target as a fraction of the bound, e.g. '0.90 of 2.00' ('' without both)."""
        share = target_share(self.target, self.bound_ratio)
        return "" if share is None else f"{share:.2f} of {self.bound_ratio:.2f}"


def target_share(target: str, bound_ratio: float | None) -> float | None:
    """A target's bar as a share of its bound's ratio (None without a target or a nonzero bound)."""
    return float(target.split()[1]) / bound_ratio if target and bound_ratio else None


def check(ratio: float, target: str) -> bool:
    op, num = target.split()
    return ratio >= float(num) if op == ">=" else ratio <= float(num)


def make_row(figure, value, baseline_name, baseline, unit, target, bound="", bound_ratio=None, note="") -> Row:
    """One row; ValueError where a target names no bound, or asks for more than its bound allows."""
    if target and not bound:
        raise ValueError(f"bench row {figure!r}: a target needs its bound (what limits the ratio)")
    if target and bound_ratio is not None:
        op, num = target.split()
        past = float(num) > bound_ratio if op == ">=" else float(num) < bound_ratio
        if past:
            raise ValueError(f"bench row {figure!r}: target {target} is past its bound {bound_ratio} ({bound})")
    r = Row(figure, value, baseline_name, baseline, unit, target, None, bound, bound_ratio, note)
    r.passed = check(r.ratio, target) if target and value is not None else None
    return r


def not_measured(figure, baseline_name, unit, target, bound, bound_ratio, note) -> Row:
    """A row this machine cannot measure (no GPU, say): its place, its bound, and where it is measured."""
    return make_row(figure, None, baseline_name, None, unit, target, bound, bound_ratio, note)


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
    if r.value is None:
        return f"  {r.figure}: not measured here ({r.note})"
    return (
        f"  {r.figure}: {r.value:,.1f} {r.unit} against {r.baseline_name} {r.baseline:,.1f} {r.unit}: "
        f"ratio {r.ratio:.2f} (target {r.target or '-'}: {ok})"
    )


def write_results(rows: list[Row], path: Path, elapsed_s: float | None = None) -> None:
    """bench.json: the machine, every row, and the whole run's wall time (the timings table reads it)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"machine": machine(), "rows": [{**asdict(r), "ratio": None if r.value is None else r.ratio} for r in rows]}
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
    for c in ("figure", "value", "baseline", "ratio", "bound", "target", "ok"):
        t.add_column(c, justify="left" if c in ("figure", "baseline", "bound") else "right")
    for r in rows:
        t.add_row(
            r.figure,
            value_text(r),
            f"{r.baseline_name}: {baseline_text(r)}",
            "-" if r.value is None else f"{r.ratio:.2f}",
            bound_text(r),
            (r.target + (f" ({r.target_of_bound()})" if r.target_of_bound() else "")) if r.target else "-",
            {True: "yes", False: "NO", None: "-"}[r.passed],
        )
    Console(width=160).print(t)


def value_text(r) -> str:
    """A row's value with its unit, or 'not measured here' (rows as Row or as bench.json dicts)."""
    d = r if isinstance(r, dict) else asdict(r)
    return "not measured here" if d["value"] is None else f"{d['value']:,.1f} {d['unit']}"


def baseline_text(r) -> str:
    d = r if isinstance(r, dict) else asdict(r)
    return "-" if d["baseline"] is None else f"{d['baseline']:,.1f} {d['unit']}"


def bound_text(r) -> str:
    """The bound as the table shows it: its ratio, then what it is ('-' for a row without one)."""
    d = r if isinstance(r, dict) else asdict(r)
    bound, ratio = d.get("bound") or "", d.get("bound_ratio")
    if not bound:
        return "-"
    return f"{ratio:.2f}: {bound}" if ratio is not None else bound
