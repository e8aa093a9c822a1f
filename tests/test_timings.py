"""python -m tools results timings: the table from each run's own file, the 'not run' rows, and the test run's
record."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from typer.testing import CliRunner

from avoidcli.formats.header import read_json
from avoidcli.util.fileio import write_json
from tools import docs_check, timings
from tools.__main__ import app

REPO = Path(__file__).resolve().parent.parent
MACHINE = {"cpu": "Test CPU", "cpu_id": "x", "cores": 2, "gpu": None, "torch": "2.x", "cpu_capability": "AVX2"}


def _commits() -> list[str]:
    """This repository's two newest commits, newest first (one in a clone with a single commit)."""
    out = subprocess.run(["git", "rev-list", "--max-count=2", "HEAD"], capture_output=True, text=True, cwd=REPO)
    return out.stdout.split()


def _report(path: Path, commit: str, elapsed: float) -> None:
    write_json(
        path,
        {
            "format": "avoid.report",
            "version": 1,
            "code": {"commit": commit, "dirty": False},
            "machine": MACHINE,
            "rows": [{"variant": "bc", "elapsed_s": 60.5}, {"variant": "baseline: straight"}],
            "elapsed_s": elapsed,
            "gen_world_s": 3.2,
        },
    )


def _hand_made_runs(root: Path, new: str, old: str) -> None:
    """Minimal files of each row's kind, as their commands write them (old: the demo's and the bench's commit)."""
    venv = root / ".venv"
    venv.mkdir()
    lines = [  # an earlier set-up, then the last one (the Makefile writes seconds as milliseconds e-3)
        '{"step": "venv", "seconds": 99e-3, "finished": "2024-01-01T00:00:00Z"}',
        '{"step": "venv", "seconds": 2500e-3, "finished": "2024-02-01T10:00:00Z"}',
        '{"step": "pip", "seconds": 4000e-3, "finished": "2024-02-01T10:00:04Z"}',
        '{"step": "install", "seconds": 180000e-3, "finished": "2024-02-01T10:03:04Z", "machine": %s}'
        % json.dumps(MACHINE),  # the install step's line names the machine
    ]
    (venv / "setup-times.jsonl").write_text("\n".join(lines) + "\n")
    _report(root / timings.QUICK_REPORT, old, 256.7)
    _report(root / timings.ABLATION_RUNS / "photometric" / "report.json", new, 500.0)
    test = timings.tests_record(412.0, {"passed": 600, "skipped": 3}, "python -m pytest", 0)
    write_json(root / timings.TEST_TIMING, {**test, "code": {"commit": new, "dirty": False}, "machine": MACHINE})
    repro = timings.repro_record(
        75.0, [{"name": "a", "workers": 1, "seconds": 30}, {"name": "b", "workers": 2, "seconds": 25}]
    )
    write_json(root / timings.REPRO_TIMING, {**repro, "code": {"commit": new, "dirty": False}, "machine": MACHINE})
    docs = timings.docs_record(1500.0, [("demo", 300.0), ("realism", 1000.0), ("test", 160.0), ("repro", 40.0)])
    write_json(root / timings.DOCS_TIMING, {**docs, "code": {"commit": new, "dirty": False}, "machine": MACHINE})
    suite = {
        "format": "avoid.suite-report",
        "version": 1,
        "code": {"commit": new, "dirty": False},
        "split": "test",
        "checkpoints": [{"label": "ck", "path": "models/ck.pt", "flights": "flown"}],
        "families": [{"name": "in_distribution"}],
        "elapsed_s": 1800.0,
    }
    write_json(root / timings.DEFAULT_SUITE / "suite.json", suite)
    bench_machine = {"processor": "Test CPU", "cpus": 2, "onednn_isa": "AVX2", "torch": "2.x"}
    write_json(root / timings.BENCH_JSON, {"machine": {**bench_machine, "code": {"commit": old}}, "rows": []})


def test_the_block_reads_each_rows_time_from_its_file_and_names_the_oldest_commit(tmp_path):
    commits = _commits()
    new, old = commits[0], commits[-1]
    _hand_made_runs(tmp_path, new, old)
    block = timings.timings_block(tmp_path)
    rows = {line.split(" | ")[0].lstrip("| "): line for line in block.splitlines() if line.startswith("| ")}
    assert block.startswith("<!-- timings:begin -->\n<!-- avoid:provenance run=" + old[:12])
    assert block.rstrip().endswith("<!-- timings:end -->")
    assert "<!-- avoid:volatile -->" in block and "<!-- /avoid:volatile -->" in block
    # the last set-up only: 2.5 + 4 + 180 s
    assert "3 min 07 s (venv 2.5 s, pip 4.0 s, install 3 min 00 s)" in rows["set-up"]
    assert "2024-02-01 10:03 UTC, commit not recorded | A |" in rows["set-up"]
    assert "4 min 17 s (gen-world 3.2 s; bc 1 min 01 s)" in rows["demo: the quick pipeline"]
    assert f"commit {old[:7]}" in rows["demo: the quick pipeline"]
    assert "6 min 52 s (600 passed, 3 skipped)" in rows["tests"]
    assert "run a (1 worker) 30.0 s, run b (2 workers) 25.0 s" in rows["reproducibility"]
    front = rows["the front door: every block the README shows"]
    assert "25 min 00 s (demo 5 min 00 s, realism 16 min 40 s, test 2 min 40 s, repro 40.0 s; then" in front
    assert "not run on this machine: `make paper`" in rows["the paper's pipeline"]
    assert "--only photometric" in rows["a lever's pipeline (photometric, the newest)"]
    assert "30 min 00 s" in rows["robustness suite"] and "ck flown" in rows["robustness suite"]
    assert "avoid suite --checkpoint models/ck.pt --label ck --out runs/suite/standard-test" in rows["robustness suite"]
    # bench.json keeps no total time: the row says so, with no number
    assert "not recorded: `bench-results/bench.json` keeps no total time" in rows["benchmarks"]
    assert "Machine A: Test CPU (x), 2 CPU cores" in block
    assert "Machine B" not in block  # one machine: every row names A


def test_a_missing_file_names_the_command_that_makes_it_never_a_number(tmp_path):
    (tmp_path / "runs" / "repro" / "a").mkdir(parents=True)  # repro ran before it kept its time
    (tmp_path / "runs" / "repro" / "a" / "report.json").write_text("{}")
    block = timings.timings_block(tmp_path)
    rows = [line for line in block.splitlines() if line.startswith("| ") and not line.startswith("| what")]
    assert len(rows) == 11
    for command in (
        "make setup",
        "make docs",
        "make human",
        "make machines",
        "make demo",
        "make test",
        "make paper",
        "make ablation",
        "make suite",
        "make bench",
    ):
        assert f"not run on this machine: `{command}`" in block
    assert "not recorded: `runs/repro` has no `timing.json` (made before it was kept): `make repro`" in block
    assert not any(ch.isdigit() for r in rows for ch in r.split(" | ")[2]), rows
    assert "run=unknown" in block.splitlines()[1]  # no row gives a number: no commit to name


def test_the_command_writes_the_block_between_its_markers_and_says_why_not(tmp_path, monkeypatch):
    _report(tmp_path / timings.QUICK_REPORT, _commits()[0], 100.0)
    target = tmp_path / "doc.md"
    target.write_text("# Doc\n\n<!-- timings:begin -->\nbefore-now\n<!-- timings:end -->\n\nafter\n")
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(app, ["results", "timings", "--into", str(target), "--allow-dirty"])
    assert r.exit_code == 0, r.output
    text = target.read_text()
    assert "before-now" not in text and "1 min 40 s" in text and text.endswith("<!-- timings:end -->\n\nafter\n")
    (tmp_path / "bare.md").write_text("# no markers\n")
    r = CliRunner().invoke(app, ["results", "timings", "--into", str(tmp_path / "bare.md"), "--allow-dirty"])
    assert r.exit_code == 1 and "timings:begin" in r.output


def _pytest(folder: Path, *args: str, dest: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST_", "AVOID_"))}
    env["AVOID_TEST_TIMING"] = str(dest)
    # the conftest hook writes the record with tools/timings.py: the repository's, never installed
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args]
    return subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.e2e  # five pytest runs in fresh interpreters (~10 s): make test-e2e
def test_the_conftest_hook_records_a_whole_run_and_no_selected_one(tmp_path):
    """The project's own conftest.py on a tiny test folder: a whole default run writes the record
    (avoid.test-timing v1); selecting runs (-k, a file) leave it as it is; an unwritable place is a warning."""
    # the project's own ini selects with -m (the Ray and end-to-end tests have targets of their own):
    # that -m is the whole default run's, any other a selection
    (tmp_path / "pytest.ini").write_text('[pytest]\ntestpaths = tests\naddopts = -m "not slow"\nmarkers = slow\n')
    (tmp_path / "tests").mkdir()
    shutil.copy(REPO / "tests" / "conftest.py", tmp_path / "tests" / "conftest.py")
    (tmp_path / "tests" / "test_tiny.py").write_text(
        "import pytest\n\ndef test_one():\n    pass\n\ndef test_two():\n    pass\n\n"
        "@pytest.mark.skip(reason='a skip')\ndef test_three():\n    pass\n"
    )
    dest = tmp_path / "out" / "test.json"
    r = _pytest(tmp_path, dest=dest)
    assert r.returncode == 0, r.stdout + r.stderr
    rec = read_json(dest, timings.TEST_TIMING_FORMAT, timings.TEST_TIMING_VERSION, "-")
    assert rec["whole"] is True and rec["exit_status"] == 0
    assert rec["counts"] == {
        "passed": 2,
        "failed": 0,
        "skipped": 1,
        "errors": 0,
        "deselected": 0,
        "xfailed": 0,
        "xpassed": 0,
    }
    assert rec["command"] == "python -m pytest -q -p no:cacheprovider"
    assert rec["seconds"] >= 0 and rec["finished"].endswith("Z")
    assert set(rec["code"]) == {"commit", "dirty"} and "cpu" in rec["machine"]
    before = dest.read_bytes()
    for selection in (["-k", "one"], ["tests/test_tiny.py"], ["-m", "slow or not slow"]):
        r = _pytest(tmp_path, *selection, dest=dest)
        assert r.returncode == 0, r.stdout + r.stderr
        assert dest.read_bytes() == before, selection
    (tmp_path / "a-file").write_text("")
    r = _pytest(tmp_path, dest=tmp_path / "a-file" / "test.json")  # a folder that cannot be made
    assert r.returncode == 0, r.stdout + r.stderr
    assert "warning: the test timing was not written" in r.stdout


def test_an_xdist_worker_never_writes_the_record():
    import conftest  # tests/conftest.py, as pytest imported it

    worker = SimpleNamespace(config=SimpleNamespace(workerinput={"workerid": "gw0"}))
    assert conftest.whole_default_run(worker, 0) is False


@pytest.mark.parametrize("seconds,text", [(4.25, "4.2 s"), (59.9, "59.9 s"), (61, "1 min 01 s"), (3725, "1 h 02 min")])
def test_durations_read_as_people_say_them(seconds, text):
    assert timings.duration(seconds) == text


def test_the_records_carry_their_header(tmp_path):
    path = timings.write_record(tmp_path / "t.json", timings.tests_record(1.0, None, "python -m pytest", 1))
    rec = json.loads(path.read_text())
    assert (rec["format"], rec["version"], rec["counts"], rec["exit_status"]) == ("avoid.test-timing", 1, None, 1)


def test_docs_check_knows_what_the_timings_depend_on():
    """Each row's own inputs (the block's row-inputs line), none for the block as a whole."""
    extra, regenerate = docs_check.DEPENDS[timings.BLOCK]
    assert regenerate == "make timings-docs" and extra == ()
    inputs = {r.what: r.inputs for r in timings.rows(REPO)}
    assert all("constraints.txt" in i for i in inputs.values())
    assert "configs/paper.yaml" in inputs["the paper's pipeline"]
    assert "configs/demo.yaml" in inputs["demo: the quick pipeline"]
    assert "configs/demo.yaml" not in inputs["the paper's pipeline"]
    line = timings.row_inputs_line(timings.rows(REPO))
    assert timings.parse_row_inputs([line]) == [
        (timings._commit(r.code)[0][:12], r.inputs) for r in timings.rows(REPO) if r.seconds is not None
    ]
