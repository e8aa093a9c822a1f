"""Killed mid-run with SIGKILL, then run again: record keeps every finished episode and ends
byte-identical to an uninterrupted run; train resumes from its last checkpoint and ends with
the weights of an uninterrupted run."""

import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import set_args, tiny_config

from avoidcli.formats.checkpoint import load_checkpoint
from avoidcli.formats.episode import read_manifest
from avoidcli.stages import gen_world
from avoidcli.stages.train import weights_digest

TINY = [
    "gen_world.train_count=2",
    "gen_world.test_count=0",
    "gen_world.train.length_m=20",
    "gen_world.train.width_m=8",
    "sim.camera.width=32",
    "sim.camera.height=32",
    "preprocess.clip_length=4",
    "preprocess.image_size=[16,16]",
]


def _avoid(*args) -> list[str]:
    return [sys.executable, "-m", "avoidcli.cli", *args]


def _kill_when(cmd: list[str], ready, timeout_s: float = 120, then_s: float = 0.0) -> None:
    """Start ``cmd``, SIGKILL it ``then_s`` after ``ready()`` holds (it must not have finished)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    while not ready():
        assert proc.poll() is None, "finished before it could be killed; make the run longer"
        assert time.monotonic() - t0 < timeout_s
        time.sleep(0.01)
    time.sleep(then_s)
    assert proc.poll() is None, "finished before it could be killed; make the run longer"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.mark.e2e  # a real kill and rerun of record (~15 s): make test-e2e
def test_record_killed_then_rerun_is_byte_identical(tmp_path):
    sets = set_args([f"run_dir={tmp_path}", *TINY, "record.episodes=12", "record.workers=1"])
    gen_world.run(tiny_config(tmp_path, *TINY), tmp_path / "worlds", progress=False)
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    subprocess.run(
        _avoid("record", "--worlds", str(tmp_path / "worlds"), "--out", str(whole), "--no-progress", *sets),
        check=True,
        capture_output=True,
    )
    cmd = _avoid("record", "--worlds", str(tmp_path / "worlds"), "--out", str(killed), "--no-progress", *sets)
    # at a random moment (seeded: the same delay every run) after the third episode is written
    import random

    _kill_when(cmd, lambda: len(list(killed.glob("episode_*.npz"))) >= 3, then_s=random.Random(7).uniform(0.0, 0.3))
    kept = {p.name: (p.read_bytes(), p.stat().st_ino, p.stat().st_mtime_ns) for p in killed.glob("episode_*.npz")}
    rerun = subprocess.run(cmd, check=True, capture_output=True, text=True)
    assert _files(killed) == _files(whole)  # every file, no leftovers
    # the finished episodes were reused, not recorded again: the same files (an episode written
    # again goes to a new file, renamed over the old one: another inode), and record says so
    for name, (data, inode, mtime) in kept.items():
        st = (killed / name).stat()
        assert (killed / name).read_bytes() == data and (st.st_ino, st.st_mtime_ns) == (inode, mtime), name
    row = next(ln for ln in rerun.stdout.splitlines() if "scripted" in ln)
    cells = [c.strip() for c in row.strip("│ ").split("│")]  # pilot, episodes, frames, recorded, reused, ...
    assert int(cells[4]) == len(kept) and int(cells[3]) == 12 - len(kept), row


@pytest.mark.e2e  # a real kill and resume of training (~40 s): make test-e2e
def test_train_killed_then_resumed_ends_with_the_same_weights(tmp_path):
    sets = set_args(
        [
            f"run_dir={tmp_path}",
            *TINY,
            "record.episodes=6",
            "train.epochs=6",
            "train.eval_every=4",
            "train.threads=1",
            "train.batch_size=16",
        ]
    )
    cfg = tiny_config(tmp_path, *TINY, "record.episodes=6")
    gen_world.run(cfg, tmp_path / "worlds", progress=False)
    subprocess.run(_avoid("record", "--no-progress", *sets), check=True, capture_output=True)
    subprocess.run(_avoid("preprocess", "--no-progress", *sets), check=True, capture_output=True)
    whole = tmp_path / "whole"
    subprocess.run(_avoid("train", "--out", str(whole), "--no-progress", *sets), check=True, capture_output=True)
    killed = tmp_path / "killed"
    cmd = _avoid("train", "--out", str(killed), "--no-progress", *sets)

    def has_checkpoint():
        try:
            return load_checkpoint(killed / "checkpoint.pt")["step"] >= 8
        except Exception:
            return False

    _kill_when(cmd, has_checkpoint)
    saved = load_checkpoint(killed / "checkpoint.pt")["step"]
    out = subprocess.run(cmd + ["--resume"], check=True, capture_output=True, text=True).stdout
    # it went on from the saved step: a resume that started from 0 ends with the same weights too
    assert f"resumed from step {saved} of " in out, out
    a, b = load_checkpoint(whole / "checkpoint.pt"), load_checkpoint(killed / "checkpoint.pt")
    assert a["step"] == b["step"] and weights_digest(a["model_state"]) == weights_digest(b["model_state"])
    assert not list(killed.glob(".*.tmp"))


def test_a_truncated_episode_and_a_swapped_checkpoint_are_refused_by_name(tmp_path):
    import pytest

    from avoidcli.errors import AvoidError
    from avoidcli.stages import preprocess, record, train

    cfg = tiny_config(tmp_path, *TINY, "record.episodes=3", "train.epochs=1", "train.threads=1")
    gen_world.run(cfg, tmp_path / "worlds", progress=False)
    record.run(cfg, tmp_path / "worlds", tmp_path / "demos", progress=False)
    ep = tmp_path / "demos" / "episode_00001.npz"
    data = ep.read_bytes()
    ep.write_bytes(data[: len(data) // 2])  # truncated
    with pytest.raises(AvoidError, match=r"episode_00001.npz: does not match its entry in .*manifest.json"):
        preprocess.run(cfg, [tmp_path / "demos"], tmp_path / "clips", progress=False)
    ep.write_bytes(data)
    preprocess.run(cfg, [tmp_path / "demos"], tmp_path / "clips", progress=False)
    for name in ("a", "b"):
        cfg.train.seed = {"a": 0, "b": 1}[name]
        train.run(cfg, tmp_path / "clips", tmp_path / name, progress=False)
    load_checkpoint(tmp_path / "a" / "checkpoint.pt")  # its own: fine
    (tmp_path / "a" / "checkpoint.pt").write_bytes((tmp_path / "b" / "checkpoint.pt").read_bytes())  # swapped
    with pytest.raises(
        AvoidError, match=r"a/checkpoint.pt: does not match .*manifest.json \(sha256\): the checkpoint was swapped"
    ):
        load_checkpoint(tmp_path / "a" / "checkpoint.pt")


def test_inputs_of_an_unknown_format_version_are_refused(tmp_path):
    import json

    import pytest

    from avoidcli.errors import AvoidError
    from avoidcli.formats.clips import ClipData
    from avoidcli.stages import preprocess, record

    cfg = tiny_config(tmp_path, *TINY, "record.episodes=2")
    gen_world.run(cfg, tmp_path / "worlds", progress=False)
    record.run(cfg, tmp_path / "worlds", tmp_path / "demos", progress=False)
    preprocess.run(cfg, [tmp_path / "demos"], tmp_path / "clips", progress=False)
    for path, fmt, load, reads in (
        (tmp_path / "demos" / "manifest.json", "avoid.demos", lambda: read_manifest(tmp_path / "demos"), "1"),
        (tmp_path / "clips" / "meta.json", "avoid.clips", lambda: ClipData(tmp_path / "clips"), "1, 2"),
    ):
        good = path.read_text()
        path.write_text(json.dumps({**json.loads(good), "version": 7}))
        with pytest.raises(AvoidError, match=rf"{path.name}: {fmt} version 7 is not one this avoid reads \({reads}\)"):
            load()
        path.write_text(good[: len(good) // 2])  # torn
        with pytest.raises(AvoidError, match=rf"{path.name}: line \d+: not valid JSON \(truncated or edited\?\)"):
            load()
        path.write_text(good)


def test_a_torn_last_metrics_line_is_redone_on_resume(tmp_path):
    from avoidcli.stages.train import read_metrics

    path = tmp_path / "metrics.jsonl"
    path.write_text('{"step": 4, "train/loss": 1.0}\n{"step": 8, "train/loss": 0.9}\n{"step": 12, "tra')
    assert [m["step"] for m in read_metrics(path, 8)] == [4, 8]
    path.write_text('{"step": 4, "tra\n{"step": 8, "train/loss": 0.9}\n')
    import pytest

    from avoidcli.errors import AvoidError

    with pytest.raises(AvoidError, match="metrics.jsonl: line 1 is not JSON"):
        read_metrics(path, 8)


def test_a_run_that_would_not_fit_the_free_disk_is_refused_before_it_starts(tmp_path, monkeypatch):
    import shutil
    from collections import namedtuple

    import pytest

    from avoidcli.errors import AvoidError
    from avoidcli.experiments import pipeline
    from avoidcli.stages import preprocess, record

    cfg = tiny_config(tmp_path, *TINY, "record.episodes=2")
    gen_world.run(cfg, tmp_path / "worlds", progress=False)
    need = record.estimate_bytes(cfg, record.episode_specs(cfg, tmp_path / "worlds", None))
    assert 0.5e6 < need < 20e6  # two ~15 s episodes of 32x32 RGB frames at 15 Hz
    real = shutil.disk_usage
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**12, 10**12 - 100_000, 100_000))
    with pytest.raises(
        AvoidError, match=r"demos: recording 2 episodes needs about 0.0\d GB, but only 0.00 GB is free there"
    ):
        record.run(cfg, tmp_path / "worlds", tmp_path / "demos", progress=False)
    assert not list((tmp_path / "demos").glob("episode_*"))
    with pytest.raises(AvoidError, match=r"this pipeline run needs about"):
        pipeline.run(cfg, progress=False, log=lambda m: None)
    monkeypatch.setattr(shutil, "disk_usage", real)
    record.run(cfg, tmp_path / "worlds", tmp_path / "demos", progress=False)
    frames = sum(e["length"] for e in read_manifest(tmp_path / "demos")["episodes"])
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**12, 10**12 - 1000, 1000))
    with pytest.raises(AvoidError, match=rf"clips: preprocessing {frames} frames at 16x16 needs about"):
        preprocess.run(cfg, [tmp_path / "demos"], tmp_path / "clips", progress=False)
