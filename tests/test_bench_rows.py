"""The bench's rows: every target names its bound and stays within it; rows a CPU machine cannot
measure keep their place; the docs table shows the bound and the target as a share of it."""

from __future__ import annotations

import sys
from dataclasses import asdict
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"
sys.path.insert(0, str(BENCH))

import bench_docs  # noqa: E402
from common import make_row, not_measured  # noqa: E402


def test_a_target_names_its_bound_and_never_asks_past_it():
    with pytest.raises(ValueError, match="a target needs its bound"):
        make_row("record, 2 workers", 1.5, "1 worker", 1.0, "frames/s", ">= 1.8")
    with pytest.raises(ValueError, match=r"target >= 5.0 is past its bound 2.0"):
        make_row("lockstep", 1.5, "one at a time", 1.0, "decisions/s", ">= 5.0", "two cores", 2.0)
    with pytest.raises(ValueError, match=r"target <= 0.5 is past its bound 1.0"):
        make_row("cost", 1.1, "short map", 1.0, "ms", "<= 0.5", "the same cost", 1.0)
    row = make_row("record, 2 workers", 1.5, "1 worker", 1.0, "frames/s", ">= 1.8", "a linear speed-up", 2.0)
    assert row.passed is False and row.target_of_bound() == "0.90 of 2.00"
    ok = make_row("record", 0.9, "raw renderer", 1.0, "frames/s", ">= 0.85", "the raw renderer", 1.0)
    assert ok.passed is True
    # a reference row names its limit in words and checks only its target
    ref = make_row("train", 1.9, "plain loop", 1.0, "clips/s", ">= 1.2", "reference, not a limit")
    assert ref.passed is True and ref.target_of_bound() == ""


def test_a_row_not_measured_here_keeps_its_place_in_the_docs_table():
    rows = [
        make_row("record, 2 workers", 1.5, "1 worker", 1.0, "frames/s", ">= 1.8", "a linear speed-up", 2.0),
        not_measured("train step on CUDA", "the CPU's step", "steps/s", "", "reference", None, "a GPU machine"),
    ]
    assert rows[1].passed is None and rows[1].value is None
    data = {
        "machine": {"processor": "Test CPU", "cpus": 2, "platform": "x", "code": {"commit": "0" * 40}},
        "rows": [{**asdict(r), "ratio": None if r.value is None else r.ratio} for r in rows],
    }
    table = bench_docs.table(data)
    assert "| record, 2 workers | 1.5 frames/s | 1 worker: 1.0 frames/s | 1.50 | 2.00: a linear speed-up |" in table
    assert ">= 1.8 (0.90 of the bound) (not met) |" in table
    assert "| train step on CUDA | not measured here (a GPU machine) | the CPU's step: - | - | reference |" in table


def test_the_device_rows_say_not_measured_here_without_a_gpu():
    torch = pytest.importorskip("torch")
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU: its rows are measured (make bench-device)")
    import bench_device

    rows = bench_device.run(quick=True)
    assert [r.value for r in rows] == [None, None]
    assert all("make bench-device" in r.note and r.bound for r in rows)
