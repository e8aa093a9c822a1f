"""Shared fixtures: tiny configs and worlds built in tmp_path."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest
from hypothesis import settings

from avoidcli.config import Config, apply_overrides, from_dict

REPO = Path(__file__).resolve().parent.parent


def tiny_config(tmp_path: Path, *overrides: str) -> Config:
    """A config sized for tests: short worlds, small camera, few episodes."""
    base = [
        f"run_dir={tmp_path / 'run'}",
        "gen_world.train_count=2",
        "gen_world.test_count=2",
        "gen_world.train.length_m=20",
        "gen_world.train.width_m=8",
        "gen_world.test.length_m=30",
        "gen_world.test.width_m=8",
        "sim.camera.width=32",
        "sim.camera.height=32",
        "record.episodes=4",
        "preprocess.clip_length=4",
        "preprocess.image_size=[16,16]",
        # in-process: two tiny worlds gain nothing from env processes (tests name workers where they test them)
        "eval.workers=1",
    ]
    return from_dict(Config, apply_overrides({}, base + list(overrides)), "tiny test config")


def set_args(cfg_overrides: list[str]) -> list[str]:
    out = []
    for o in cfg_overrides:
        out += ["--set", o]
    return out


TINY_TRAIN = [
    "train.epochs=1",
    "train.batch_size=32",
    "train.eval_every=5",
    "train.threads=1",
    "eval.canonical=false",
    "eval.batch_size=4",
]


@pytest.fixture(scope="session")
def data(tmp_path_factory):
    """A tiny trained run, shared by the train, eval and dagger tests (none of them changes it):
    worlds, demos, clips and a checkpoint under one folder."""
    from avoidcli.stages import gen_world, preprocess, record, train

    tmp = tmp_path_factory.mktemp("tiny")
    cfg = tiny_config(tmp, *TINY_TRAIN)
    gen_world.run(cfg, tmp / "worlds", progress=False)
    record.run(cfg, tmp / "worlds", tmp / "demos", progress=False)
    preprocess.run(cfg, [tmp / "demos"], tmp / "clips", progress=False)
    train.run(cfg, tmp / "clips", tmp / "train", progress=False)
    return cfg, tmp


@pytest.fixture(scope="session")
def tiny_pipeline(tmp_path_factory):
    """The whole quick pipeline (bc, noise, one DAgger round) on a tiny config, shared by the
    pipeline, studies and results tests: (config, run folder, report)."""
    from avoidcli.experiments import pipeline

    tmp = tmp_path_factory.mktemp("pipeline")
    cfg = tiny_config(
        tmp,
        *TINY_TRAIN,
        "record.episodes=3",
        "dagger.rounds=1",
        "dagger.episodes=2",
        "dagger.epochs=1",
        "gen_world.test_count=2",
        "train.keep_checkpoints=true",
    )
    report = pipeline.run(cfg, progress=False, log=lambda m: None)
    return cfg, tmp / "run", report


@pytest.fixture
def tiny(tmp_path):
    return tiny_config(tmp_path)


# ---------------------------------------------------------------- fuzzing (tests/test_fuzz.py)
# 'ci' (make test): a bounded, derandomised run, the same inputs every time; 'fuzz' (make fuzz):
# many more inputs from a fresh random seed. No example database: nothing is written to the repo.
settings.register_profile("ci", max_examples=150, derandomize=True, deadline=None, database=None, print_blob=True)
settings.register_profile(
    "fuzz",
    max_examples=int(os.environ.get("AVOID_FUZZ_EXAMPLES", "3000")),
    deadline=None,
    database=None,
    print_blob=True,
)
settings.load_profile(os.environ.get("AVOID_FUZZ_PROFILE", "ci"))
FUZZ_STATS: dict[str, dict[str, int]] = {}  # loader -> tried, loaded, refused, failed


def pytest_terminal_summary(terminalreporter):
    if not FUZZ_STATS:
        return
    tr = terminalreporter
    profile = os.environ.get("AVOID_FUZZ_PROFILE", "ci")
    tr.section(f"fuzzing (hypothesis profile '{profile}')")
    tr.write_line(f"{'loader':<22}{'inputs tried':>14}{'loaded':>10}{'refused':>10}{'failures':>10}")
    total = {"tried": 0, "loaded": 0, "refused": 0, "failed": 0}
    for name, s in FUZZ_STATS.items():
        tr.write_line(f"{name:<22}{s['tried']:>14}{s['loaded']:>10}{s['refused']:>10}{s['failed']:>10}")
        total = {k: total[k] + s[k] for k in total}
    tr.write_line(f"{'all':<22}{total['tried']:>14}{total['loaded']:>10}{total['refused']:>10}{total['failed']:>10}")
    tr.write_line("failures count every failing input, hypothesis's shrinking steps included; 0 means none found")


# ---------------------------------------------------------------- the test run's time (python -m tools results timings)
# A whole default run (make test: the test paths, nothing selected, run to the end) leaves its wall
# time, counts, commit and machine in runs/timings/test.json (format avoid.test-timing, documented in
# tools/timings.py). A run that selects tests writes nothing: a targeted run never
# replaces the whole run's record. AVOID_TEST_TIMING=PATH writes it there instead; set empty, nowhere.
# Writing it never fails the run: a problem is one line of warning.
SELECTING_OPTIONS = ("keyword", "markexpr", "deselect", "ignore", "ignore_glob", "lf", "stepwise", "collectonly")
_SESSION_START: list[float] = []


def pytest_sessionstart(session):
    _SESSION_START[:] = [time.perf_counter()]


def default_markexpr(config) -> str | None:
    """The -m of the ini's addopts (the Ray and end-to-end tests left to their own targets), the
    selection of a plain ``make test``: a run with that -m and nothing else selected is a whole one."""
    args = config.getini("addopts")
    return next((args[i + 1] for i, a in enumerate(args[:-1]) if a == "-m"), None)


def whole_default_run(session, exitstatus) -> bool:
    """Whether this session ran the whole default selection to its end (pytest's exit 0 or 1)."""
    config = session.config
    if hasattr(config, "workerinput"):  # a pytest-xdist worker: its controller writes the record
        return False
    if config.args_source != pytest.Config.ArgsSource.TESTPATHS:  # files, folders or node ids named
        return False
    if any(config.getoption(name, None) for name in SELECTING_OPTIONS if name != "markexpr"):
        return False
    if (config.getoption("markexpr", None) or None) != default_markexpr(config):  # the ini's -m selects the default set
        return False
    if os.environ.get("AVOID_FUZZ_PROFILE", "ci") != "ci":  # make fuzz's input counts take other times
        return False
    return int(exitstatus) in (0, 1) and not session.shouldstop and not session.shouldfail


def _test_counts(reporter) -> dict | None:
    """passed, failed, ... as pytest's summary line counts them (None without the terminal reporter)."""
    if reporter is None:
        return None
    kinds = {"passed": "passed", "failed": "failed", "skipped": "skipped", "errors": "error"}
    kinds |= {"deselected": "deselected", "xfailed": "xfailed", "xpassed": "xpassed"}
    return {
        k: sum(1 for r in reporter.stats.get(v, []) if getattr(r, "count_towards_summary", True))
        for k, v in kinds.items()
    }


def pytest_sessionfinish(session, exitstatus):
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    say = reporter.write_line if reporter is not None else lambda line: print(line, file=sys.stderr)
    try:
        dest = os.environ.get("AVOID_TEST_TIMING")
        if dest == "" or not _SESSION_START or not whole_default_run(session, exitstatus):
            return
        from tools import timings  # imports torch: only at the end of a whole run

        seconds = time.perf_counter() - _SESSION_START[0]
        command = " ".join(["python -m pytest", *session.config.invocation_params.args])
        record = timings.tests_record(seconds, _test_counts(reporter), command, exitstatus)
        path = timings.write_record(Path(dest) if dest else REPO / timings.TEST_TIMING, record)
        say(f"test timing: {seconds:.0f} s, written to {path} (python -m tools results timings reads it)")
    except Exception as e:  # a read-only checkout, a full disk: the tests' result stands as it is
        say(f"warning: the test timing was not written ({type(e).__name__}: {e})")
