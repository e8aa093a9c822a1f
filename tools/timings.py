"""`python -m tools results timings`: how long things take, one table generated from the latest runs' own files.

Each row is read from the file its command writes, relative to the repository root; a row whose
file is missing says "not run on this machine" and names the command, never a number::

    set-up      make setup       .venv/setup-times.jsonl               (the Makefile, below)
    demo        make demo        runs/quick/report.json                (avoid.report: elapsed_s, gen_world_s,
                                                                        each variant's elapsed_s)
    front door  make docs        runs/timings/docs.json                (avoid.docs-timing, below)
    tests       make test        runs/timings/test.json                (avoid.test-timing, below)
    repro       make repro       runs/repro/timing.json                (avoid.repro-timing, below)
    paper       make paper       runs/paper/report.json                (avoid.report)
    human       make human       runs/human/report.json                (avoid.report)
    machines    make machines    runs/quick-kernels/report.json        (avoid.report: its pipeline)
    a lever     make ablation    the newest runs/ablation/<lever>/report.json (avoid.report)
    suite       make suite       <suite dir>/suite.json                (its elapsed_s, where it has one)
    benchmarks  make bench       bench-results/bench.json              (its elapsed_s, where it has one)

File ``.venv/setup-times.jsonl`` (the Makefile's set-up; the venv step starts it anew, each step
appends one JSON object as a line when it is done)::

    {"step": "venv" | "pip" | "install", "seconds": float, "finished": ISO 8601 UTC, "commit": sha (optional)}

File ``runs/timings/test.json``, format ``avoid.test-timing`` version 1 (tests/conftest.py, at the
end of a whole default pytest run; a run that selects tests, by file, -k, -m, --deselect, --lf and
the like, writes nothing, so it never replaces a whole run's record)::

    format, version
    command      the invocation: 'python -m pytest' and its arguments
    whole        true: the default test paths, nothing deselected, run to the end
    seconds      wall time from pytest's session start to its end
    finished     ISO 8601 UTC
    exit_status  pytest's (0: all passed, 1: some failed)
    counts       {passed, failed, skipped, errors, deselected, xfailed, xpassed}, as pytest's summary
                 line counts them (null where its terminal reporter was off)
    code         util.provenance.code_provenance(): {commit, dirty}
    machine      learn.hardware.machine_info()

File ``runs/timings/docs.json``, format ``avoid.docs-timing`` version 1 (``python -m tools
record-time``, which the Makefile's ``docs`` target calls once its runs are done, before it writes
the blocks)::

    format, version, seconds (make docs's runs, from its start), finished, code, machine (as above)
    steps        [{"target": "demo" | "realism" | "test" | "repro", "seconds": float}], in order

File ``runs/repro/timing.json``, format ``avoid.repro-timing`` version 1 (tests/repro.py, once the
check passed)::

    format, version, seconds (the whole check), finished, code, machine (as above)
    runs         [{"name": "a" | "b", "workers": int, "seconds": float}]: the two tiny pipelines
"""

from __future__ import annotations

import datetime
import json
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

from avoidcli.errors import AvoidError
from avoidcli.formats.header import read_json
from avoidcli.formats.pipeline_report import REPORT_FORMAT, REPORT_VERSION
from avoidcli.formats.suite_report import load_report
from avoidcli.learn.hardware import machine_info
from avoidcli.util.fileio import write_json
from avoidcli.util.paths import REPORT_JSON, SUITE_JSON
from avoidcli.util.provenance import code_provenance, describe_code
from tools.blocks import suite_command
from tools.docblocks import DEFAULT_MODEL, describe_machine, dirty_note, provenance_line

BLOCK = "timings"
TEST_TIMING = Path("runs/timings/test.json")  # tests/conftest.py (AVOID_TEST_TIMING puts it elsewhere)
TEST_TIMING_FORMAT, TEST_TIMING_VERSION = "avoid.test-timing", 1
REPRO_TIMING = Path("runs/repro/timing.json")  # tests/repro.py
DOCS_TIMING = Path("runs/timings/docs.json")  # python -m tools record-time, from make docs
DOCS_TIMING_FORMAT, DOCS_TIMING_VERSION = "avoid.docs-timing", 1
REPRO_TIMING_FORMAT, REPRO_TIMING_VERSION = "avoid.repro-timing", 1
SETUP_TIMES = Path(".venv/setup-times.jsonl")  # the Makefile's set-up
SETUP_STEPS = ("venv", "pip", "install")
QUICK_REPORT = Path("runs/quick") / REPORT_JSON
PAPER_REPORT = Path("runs/paper") / REPORT_JSON
HUMAN_REPORT = Path("runs/human") / REPORT_JSON
KERNELS_REPORT = Path("runs/quick-kernels") / REPORT_JSON  # make machines' pipeline on other kernels
ABLATION_RUNS = Path("runs/ablation")  # ablations/quick.yaml's runs_dir
DEFAULT_SUITE = Path("runs/suite/standard-test")  # make suite's folder
BENCH_JSON = Path("bench-results/bench.json")
COUNTS = ("passed", "failed", "skipped", "errors", "deselected", "xfailed", "xpassed")


# ------------------------------------------------------------------ the records this module defines
def now_utc() -> str:
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def tests_record(seconds: float, counts: dict | None, command: str, exit_status: int) -> dict:
    """The record of a whole default pytest run (format above; ``counts`` None: pytest's terminal
    reporter was off, -p no:terminal)."""
    return {
        "format": TEST_TIMING_FORMAT,
        "version": TEST_TIMING_VERSION,
        "command": command,
        "whole": True,
        "seconds": round(seconds, 1),
        "finished": now_utc(),
        "exit_status": int(exit_status),
        "counts": None if counts is None else {k: int(counts.get(k, 0)) for k in COUNTS},
        "code": code_provenance(),
        "machine": machine_info(),
    }


def docs_record(seconds: float, steps: list[tuple[str, float]]) -> dict:
    """The record of make docs's runs (format above): each step's wall time and the whole."""
    return {
        "format": DOCS_TIMING_FORMAT,
        "version": DOCS_TIMING_VERSION,
        "seconds": round(seconds, 1),
        "finished": now_utc(),
        "code": code_provenance(),
        "machine": machine_info(),
        "steps": [{"target": t, "seconds": round(s, 1)} for t, s in steps],
    }


def repro_record(seconds: float, runs: list[dict]) -> dict:
    """The record of a passed make repro (format above)."""
    return {
        "format": REPRO_TIMING_FORMAT,
        "version": REPRO_TIMING_VERSION,
        "seconds": round(seconds, 1),
        "finished": now_utc(),
        "runs": [{"name": r["name"], "workers": int(r["workers"]), "seconds": round(r["seconds"], 1)} for r in runs],
        "code": code_provenance(),
        "machine": machine_info(),
    }


def write_record(path: Path, record: dict) -> Path:
    write_json(path, record)  # atomic: a killed run leaves the previous record, never a torn one
    return path


# ------------------------------------------------------------------ the rows
@dataclass
class Row:
    """One line of the table: what ran, how to run it, and what its file says."""

    what: str
    command: str  # markdown: the command in backticks
    source: Path  # the file it comes from, relative to the root
    seconds: float | None = None
    detail: str = ""  # what the time is made of
    missing: str = ""  # why there is no number, when there is none
    code: dict | str | None = None
    machine: str = ""  # the machine, in words
    finished: str = ""  # when, UTC
    inputs: tuple[str, ...] = ()  # besides the code: the files whose change makes this row's time an old one


# what each row's time depends on besides the code (docs-check reads them per row from ROW_INPUTS' line): a
# paper run stays current when make demo's config changes, and the other way round
DEPS = "constraints.txt"
INPUTS = {
    "set-up": (DEPS,),
    "the front door": ("configs", "suites", DEPS),
    "demo: the quick pipeline": ("configs/quick.yaml", "configs/demo.yaml", DEPS),
    "tests": (DEPS,),
    "reproducibility": ("configs/tiny.yaml", DEPS),
    "the paper's pipeline": ("configs/paper.yaml", DEPS),
    "the human path": ("configs/human.yaml", DEPS),
    "the machines comparison": ("configs/quick.yaml", "configs/demo.yaml", DEPS),
    "a lever's pipeline": ("ablations/quick.yaml", "ablations/quick-base.yaml", "configs", DEPS),
    "robustness suite": ("suites", "configs/quick.yaml", DEFAULT_MODEL, DEPS),  # TIMINGS_SUITE: the default's
    "benchmarks": ("benchmarks", DEPS),
}
ROW_INPUTS = re.compile(r"<!--\s*avoid:row-inputs\s+(.*?)\s*-->")


def row_inputs_comment(runs: list[tuple[object, tuple[str, ...]]]) -> str:
    """``<!-- avoid:row-inputs <commit>=<path>,<path> ... -->`` for a block made from several runs: each run's
    code (a ``code_provenance`` dict or an older report's string) and the files its numbers depend on."""
    pairs = [f"{commit[:12]}={','.join(paths)}" for code, paths in runs if (commit := _commit(code)[0])]
    return f"<!-- avoid:row-inputs {' '.join(pairs)} -->"


def row_inputs_line(table: list[Row]) -> str:
    """The timings block's row-inputs line: each timed row's commit and its inputs."""
    return row_inputs_comment([(r.code, r.inputs) for r in table if r.seconds is not None])


def parse_row_inputs(lines: list[str]) -> list[tuple[str, tuple[str, ...]]] | None:
    """The (commit, inputs) of each row from a block's lines, or None for a block written before they were kept."""
    for line in lines:
        m = ROW_INPUTS.search(line)
        if m:
            pairs = (kv.split("=", 1) for kv in m.group(1).split() if "=" in kv)
            return [(commit, tuple(p for p in paths.split(",") if p)) for commit, paths in pairs]
    return None


def duration(seconds: float) -> str:
    """'42.1 s', '4 min 17 s', '1 h 02 min'."""
    s = int(seconds + 0.5)  # half up: 186.5 s is 3 min 07 s
    if seconds < 60:
        return f"{seconds:.1f} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def _mtime(path: Path) -> str:
    """When the file was written (UTC): for report files that keep no date of their own."""
    stamp = datetime.datetime.fromtimestamp(path.stat().st_mtime, datetime.timezone.utc)
    return stamp.strftime("%Y-%m-%dT%H:%M:%SZ")


def _machine(m: dict | None) -> str:
    """A file's machine in words ('' where it recorded none: the row says 'not recorded'), without the
    thread count: the test suite runs torch on one thread, the pipeline on two, on the same machine."""
    return describe_machine(m, threads=False) if m else ""


def _not_run(row: Row, command: str, root: Path, again: str | None = None) -> Row:
    """The row of a missing file: not run here, or (its folder is here) run before it kept its time;
    ``again``: the command that writes it then, where not ``command``."""
    folder = root / row.source.parent
    if folder != root and folder.is_dir() and any(folder.iterdir()):
        where = f"`{row.source.parent}` has no `{row.source.name}`"
        row.missing = f"not recorded: {where} (made before it was kept): `{again or command}`"
    else:
        row.missing = f"not run on this machine: `{command}`"
    return row


def _jsonl(path: Path) -> list[dict]:
    try:
        return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    except (OSError, ValueError) as e:
        raise AvoidError(f"{path}: not JSON lines ({type(e).__name__}); run make setup again") from None


def setup_row(root: Path) -> Row:
    """The set-up's steps from the Makefile's JSON lines: the last set-up's (from its last venv step)."""
    row = Row("set-up", "`make setup`", SETUP_TIMES)
    path = root / SETUP_TIMES
    if not path.is_file():
        return _not_run(row, "make setup", root, again=f"rm {SETUP_TIMES.parent}/.installed && make setup")
    lines = _jsonl(path)
    starts = [i for i, s in enumerate(lines) if s.get("step") == SETUP_STEPS[0]]
    steps = {s.get("step"): s for s in lines[starts[-1] if starts else 0 :]}
    if not steps or any(not isinstance(s.get("seconds"), (int, float)) for s in steps.values()):
        row.missing = f"not recorded: `{SETUP_TIMES}` has no step with its seconds; run `make setup` again"
        return row
    row.seconds = sum(s["seconds"] for s in steps.values())
    row.detail = ", ".join(f"{name} {duration(s['seconds'])}" for name, s in steps.items())
    if absent := [s for s in SETUP_STEPS if s not in steps]:
        row.detail += f"; no line for {', '.join(absent)} (an interrupted set-up?)"
    last = list(steps.values())[-1]
    row.finished = last.get("finished", "")
    row.code = last.get("commit")
    row.machine = _machine(last.get("machine"))  # the install step's line names it; older set-ups none
    return row


def report_row(root: Path, what: str, command: str, source: Path, make: str) -> Row:
    """A pipeline run's wall time (make demo, make paper, a lever) from its report.json."""
    row = Row(what, command, source)
    path = root / source
    if not path.is_file():
        return _not_run(row, make, root)
    report = read_json(path, REPORT_FORMAT, REPORT_VERSION, f"run '{make}' again")
    row.code, row.machine, row.finished = report.get("code"), _machine(report.get("machine")), _mtime(path)
    if not isinstance(report.get("elapsed_s"), (int, float)):
        row.missing = f"not recorded: `{source}` keeps no elapsed_s (an older report); run `{make}` again"
        return row
    row.seconds = report["elapsed_s"]
    parts = [f"{r['variant']} {duration(r['elapsed_s'])}" for r in report.get("rows", []) if "elapsed_s" in r]
    gen = report.get("gen_world_s")
    row.detail = "; ".join(([f"gen-world {duration(gen)}"] if gen is not None else []) + [", ".join(parts)])
    return row


def lever_row(root: Path) -> Row:
    """The newest lever run's pipeline (avoid ablation runs each lever as a whole pipeline)."""
    reports = [p for p in (root / ABLATION_RUNS).glob(f"*/{REPORT_JSON}") if not p.parent.name.endswith(".replaced")]
    if not reports:
        return _not_run(
            Row("a lever's pipeline", "`make ablation`", ABLATION_RUNS / "LEVER" / REPORT_JSON), "make ablation", root
        )
    newest = max(reports, key=lambda p: (p.stat().st_mtime, str(p)))
    lever = newest.parent.name
    command = f"`avoid ablation ablations/quick.yaml --only {lever}`"
    row = report_row(
        root, f"a lever's pipeline ({lever}, the newest)", command, newest.relative_to(root), "make ablation"
    )
    row.detail += "; its suite flights not included"
    return row


def _timing_record(root: Path, row: Row, fmt: str, version: int, command: str) -> dict | None:
    """A timing record (test or repro) read into ``row``'s time, code and machine; None where it is missing
    (``row`` then says so)."""
    path = root / row.source
    if not path.is_file():
        _not_run(row, command, root)
        return None
    rec = read_json(path, fmt, version, f"run '{command}' again")
    row.seconds, row.finished, row.code = rec["seconds"], rec.get("finished", ""), rec.get("code")
    row.machine = _machine(rec.get("machine"))
    return rec


def tests_row(root: Path) -> Row:
    row = Row("tests", "`make test` (its pytest)", TEST_TIMING)
    rec = _timing_record(root, row, TEST_TIMING_FORMAT, TEST_TIMING_VERSION, "make test")
    if rec is None:
        return row
    counts = rec.get("counts") or {}
    row.detail = ", ".join(f"{counts[k]} {k}" for k in COUNTS if counts.get(k)) or "counts not recorded"
    if rec.get("command") not in (None, "python -m pytest"):
        row.detail += f"; as `{rec['command']}`"
    return row


def docs_row(root: Path) -> Row:
    row = Row("the front door: every block the README shows", "`make docs` (its runs)", DOCS_TIMING)
    rec = _timing_record(root, row, DOCS_TIMING_FORMAT, DOCS_TIMING_VERSION, "make docs")
    if rec is None:
        return row
    row.detail = (
        ", ".join(f"{s['target']} {duration(s['seconds'])}" for s in rec.get("steps", [])) + "; then the blocks"
    )
    return row


def repro_row(root: Path) -> Row:
    row = Row("reproducibility", "`make repro`", REPRO_TIMING)
    rec = _timing_record(root, row, REPRO_TIMING_FORMAT, REPRO_TIMING_VERSION, "make repro")
    if rec is None:
        return row
    runs = [
        f"run {r['name']} ({r['workers']} worker{'s' * (r['workers'] != 1)}) {duration(r['seconds'])}"
        for r in rec.get("runs", [])
    ]
    row.detail = ", ".join(runs) + "; then the comparisons"
    return row


def suite_row(root: Path, suite_dir: Path) -> Row:
    make = "make suite" if Path(suite_dir) == DEFAULT_SUITE else f"avoid suite --checkpoint CK --out {suite_dir}"
    row = Row("robustness suite", f"`{make}`", Path(suite_dir) / SUITE_JSON)
    path = root / suite_dir / SUITE_JSON
    if not path.is_file():
        return _not_run(row, make, root)
    report = load_report(path, f"run '{make}' again")
    row.command = f"`{suite_command(report, Path(suite_dir))}`"
    row.code, row.finished = report.get("code"), _mtime(path)
    row.machine = _machine(report.get("machine"))
    flights = ", ".join(f"{c['label']} {c.get('flights', '?')}" for c in report.get("checkpoints", []))
    row.detail = f"{report['split']} seeds, {len(report.get('families', []))} rows; flights: {flights}"
    if not isinstance(report.get("elapsed_s"), (int, float)):
        row.missing = f"not recorded: `{suite_dir / SUITE_JSON}` keeps no wall time"
    else:
        row.seconds = report["elapsed_s"]
    return row


def _bench_machine(m: dict) -> str:
    """bench.json's machine (benchmarks/common.machine) in words, as bench-docs writes it."""
    if not m.get("onednn_isa"):
        return f"{m.get('cpus')} CPUs, {m.get('processor') or m.get('platform')}"
    return (
        f"{m['processor']} ({m.get('cpu_id') or '?'}), {m['cpus']} CPU cores; kernels: ATen {m.get('aten_isa')}, "
        f"oneDNN {m.get('onednn_isa')}, {m.get('threads')} threads; torch {m['torch']}"
    )


def bench_row(root: Path) -> Row:
    row = Row("benchmarks", "`make bench`", BENCH_JSON)
    path = root / BENCH_JSON
    if not path.is_file():
        return _not_run(row, "make bench", root)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        raise AvoidError(f"{path}: not JSON; run 'make bench' again") from None
    m = data.get("machine", {})
    row.code, row.machine, row.finished = m.get("code", m.get("commit")), _bench_machine(m), _mtime(path)
    row.detail = f"{len(data.get('rows', []))} figures"
    if isinstance(data.get("elapsed_s"), (int, float)):
        row.seconds = data["elapsed_s"]
    else:
        row.missing = f"not recorded: `{BENCH_JSON}` keeps no total time (benchmarks/run_all.py prints it only)"
    return row


def rows(root: Path = Path("."), suite_dir: Path = DEFAULT_SUITE) -> list[Row]:
    table = _rows(Path(root), suite_dir)
    for r in table:
        r.inputs = next(v for k, v in INPUTS.items() if r.what.startswith(k))
    return table


def _rows(root: Path, suite_dir: Path) -> list[Row]:
    return [
        setup_row(root),
        docs_row(root),
        report_row(root, "demo: the quick pipeline", "`make demo`", QUICK_REPORT, "make demo"),
        tests_row(root),
        repro_row(root),
        report_row(root, "the paper's pipeline", "`make paper` (its pipeline)", PAPER_REPORT, "make paper"),
        report_row(root, "the human path", "`make human`", HUMAN_REPORT, "make human"),
        report_row(root, "the machines comparison", "`make machines` (its pipeline)", KERNELS_REPORT, "make machines"),
        lever_row(root),
        suite_row(root, suite_dir),
        bench_row(root),
    ]


# ------------------------------------------------------------------ the block
def _commit(code) -> tuple[str | None, bool | None]:
    """A row's code as (commit, dirty): from code_provenance's dict or an older report's string."""
    if isinstance(code, dict) and code.get("commit") not in (None, "", "unknown"):
        return code["commit"], code.get("dirty")
    if isinstance(code, str) and code not in ("", "unknown"):
        return code.split("+")[0], code.endswith("+changes")
    return None, None


def _commit_time(commit: str) -> tuple[int, int] | None:
    """The commit's committer time (seconds) and its depth (the commits it has: two commits made in one
    second, a cherry-pick's, still sort by history), or None where this repository does not have it."""
    try:
        out = subprocess.run(
            ["git", "log", "-1", "--format=%ct", f"{commit}^{{commit}}"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).parent,
        ).stdout.strip()
        depth = subprocess.run(
            ["git", "rev-list", "--count", f"{commit}^{{commit}}"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).parent,
        ).stdout.strip()
        return int(out), int(depth)
    except (subprocess.CalledProcessError, ValueError, OSError):
        return None


def oldest_code(table: list[Row]) -> dict | None:
    """The code of the oldest commit among the rows that give a number, for the block's provenance.

    ``python -m tools docs-check`` calls a block stale when a commit after its run touches the code its numbers
    depend on. The rows come from different commits; naming the oldest makes the block stale as
    soon as any of its numbers is, where the newest would hide an old row behind a fresh one. Rows
    without a number (missing, or no time recorded) have nothing to be stale; rows whose commit
    this repository does not have (another clone's) come after the ones it can date."""
    found = []
    for r in table:
        commit, dirty = _commit(r.code) if r.seconds is not None else (None, None)
        if commit is not None:
            when = _commit_time(commit)
            found.append((when is None, when or (0, 0), {"commit": commit, "dirty": dirty}))
    return min(found, key=lambda f: f[:2])[2] if found else None


def _when(r: Row) -> str:
    finished = r.finished.replace("T", " ").removesuffix("Z")[:16] + " UTC" if r.finished else "date not recorded"
    return f"{finished}, {describe_code(r.code) if _commit(r.code)[0] else 'commit not recorded'}"


def timings_block(root: Path = Path("."), suite_dir: Path = DEFAULT_SUITE) -> str:
    """The block ``timings``, between its markers: every row of ``rows``, the machines below it."""
    table = rows(root, suite_dir)
    code = oldest_code(table)
    machines = list(dict.fromkeys(r.machine for r in table if r.machine and r.seconds is not None))
    letter = {m: chr(ord("A") + i) for i, m in enumerate(machines)}
    note = dirty_note(code)
    lines = [
        f"<!-- {BLOCK}:begin -->",
        provenance_line(code),
        row_inputs_line(table),
        "How long things take: each row read from the file its command wrote last, in this checkout "
        "(`python -m tools results timings`; the block names the oldest of their commits); a row without its file "
        "names the command that makes it." + (f" {note}" if note else ""),
        "",
        # wall times differ from run to run by nature: marked as the pipeline's report.md marks them
        "<!-- avoid:volatile -->",
        "| what | command | wall time | finished, code | machine | from |",
        "|---|---|---|---|---|---|",
    ]
    for r in table:
        if r.seconds is None:
            when = _when(r) if r.finished or r.code else "-"
            lines.append(f"| {r.what} | {r.command} | {r.missing} | {when} | - | `{r.source}` |")
            continue
        wall = duration(r.seconds) + (f" ({r.detail})" if r.detail else "")
        lines.append(
            f"| {r.what} | {r.command} | {wall} | {_when(r)} | {letter.get(r.machine, 'not recorded')} | `{r.source}` |"
        )
    lines += [
        "",
        *(f"Machine {letter[m]}: {m}." for m in machines),
        "<!-- /avoid:volatile -->",
        f"<!-- {BLOCK}:end -->",
    ]
    return "\n".join(lines) + "\n"
