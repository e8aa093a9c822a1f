"""avoid fly: the terminal front end driven through a pseudo-terminal, the synthetic human-like
pilot, and exact replay of what they write."""

import os
import select
import subprocess
import sys
import time

import numpy as np
from conftest import REPO, tiny_config

from avoidcli import RIGHT
from avoidcli.formats.episode import load_episode
from avoidcli.formats.keys import load_keys
from avoidcli.stages import record
from avoidcli.util.paths import episode_file

WORLD = REPO / "worlds" / "train_arena_000.yaml"


def _replay(tmp_path, keys_file):
    record.run(tiny_config(tmp_path), REPO / "worlds", tmp_path / "replay", keys_files=[str(keys_file)], progress=False)
    return load_episode(tmp_path / "replay" / episode_file(0))


def test_the_terminal_front_end_flies_and_its_file_replays_exactly(tmp_path):
    kf = tmp_path / "flight.keys"
    master, slave = os.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "avoidcli.cli", "fly", "--world", str(WORLD), "--out", str(kf),
                             "--slowmo", "0.1", "--countdown", "0", "--pilot", "tester"],
                            stdin=slave, stdout=slave, stderr=slave, close_fds=True, cwd=tmp_path)
    os.close(slave)
    screen, presses, t0, drew_grey = b"", 0, time.monotonic(), False
    try:
        while proc.poll() is None and time.monotonic() - t0 < 120:
            if select.select([master], [], [], 0.05)[0]:
                try:
                    screen = (screen + os.read(master, 1 << 16))[-200_000:]
                    drew_grey = drew_grey or b"\x1b[48;5;2" in screen  # grey half-blocks (palette 232-255)
                except OSError:
                    break
            if b"heading" in screen and presses < 6:  # flying: hold right for a while
                os.write(master, b"d")
                presses += 1
            if b"crashed: r to restart" in screen:
                os.write(master, b"q")
                screen = b""
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    assert proc.returncode == 0 and kf.is_file()
    keys = load_keys(kf)
    assert keys.pilot == "tester" and not keys.synthetic and keys.fingerprint
    assert any(key == "right" for _, kind, key in keys.events if kind == "down")  # the presses reached the file
    ep = _replay(tmp_path, kf)  # record checks the fingerprint: it raises if the flight differs
    assert len(ep["poses"]) == keys.fingerprint_ticks and RIGHT in set(ep["labels"].tolist())
    assert drew_grey


def test_the_synthetic_humanlike_pilot_writes_labelled_files_that_replay(tmp_path):
    from avoidcli.config import Config
    from avoidcli.stages import fly

    a = fly.run(Config(), WORLD, tmp_path / "a.keys", synthetic="humanlike", seed=1, log=lambda m: None)
    b = fly.run(Config(), WORLD, tmp_path / "b.keys", synthetic="humanlike", seed=1, log=lambda m: None)
    assert (tmp_path / "a.keys").read_text() == (tmp_path / "b.keys").read_text()  # seeded
    keys = load_keys(tmp_path / "a.keys")
    assert keys.synthetic.startswith("humanlike pilot") and keys.pilot == "synthetic-humanlike"
    ep = _replay(tmp_path, tmp_path / "a.keys")
    assert ep["meta"]["outcome"] == a["outcome"] and ep["meta"]["synthetic"] == keys.synthetic
    assert len(ep["poses"]) == a["ticks"] == b["ticks"]
    assert np.isfinite(ep["poses"]).all()


def test_the_window_front_end_starts_under_a_virtual_display(tmp_path):
    import shutil

    import pytest

    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed here (apt install xvfb): the window front end needs a display")
    display = f":{100 + os.getpid() % 400}"
    xvfb = subprocess.Popen(["Xvfb", display, "-screen", "0", "800x600x24"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        kf = tmp_path / "window.keys"
        r = subprocess.run([sys.executable, "-m", "avoidcli.cli", "fly", "--world", str(WORLD), "--out", str(kf),
                            "--front-end", "window", "--countdown", "0", "--slowmo", "0.05", "--on-crash", "save",
                            "--pilot", "window"], env={**os.environ, "DISPLAY": display}, capture_output=True,
                           text=True, timeout=120, cwd=tmp_path)
        assert r.returncode == 0, r.stdout + r.stderr
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=10)
    keys = load_keys(kf)
    assert keys.pilot == "window" and keys.fingerprint  # no key pressed: it flew straight
    ep = _replay(tmp_path, kf)
    assert len(ep["poses"]) == keys.fingerprint_ticks
