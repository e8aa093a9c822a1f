"""avoid fly: the terminal front end driven through a pseudo-terminal, the synthetic human-like
pilot, and exact replay of what they write."""

import os
import select
import subprocess
import sys
import time

import numpy as np
import pytest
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


@pytest.mark.e2e  # a real-time flight through a pty (~6 s): make test-e2e
def test_the_terminal_front_end_flies_and_its_file_replays_exactly(tmp_path):
    kf = tmp_path / "flight.keys"
    master, slave = os.openpty()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "avoidcli.cli",
            "fly",
            "--world",
            str(WORLD),
            "--out",
            str(kf),
            "--slowmo",
            "0.1",
            "--countdown",
            "0",
            "--pilot",
            "tester",
        ],
        stdin=slave,
        stdout=slave,
        stderr=slave,
        close_fds=True,
        cwd=tmp_path,
    )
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
    from avoidcli.human import fly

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
    xvfb = subprocess.Popen(
        ["Xvfb", display, "-screen", "0", "800x600x24"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        time.sleep(1.0)
        kf = tmp_path / "window.keys"
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "avoidcli.cli",
                "fly",
                "--world",
                str(WORLD),
                "--out",
                str(kf),
                "--front-end",
                "window",
                "--countdown",
                "0",
                "--slowmo",
                "0.05",
                "--on-crash",
                "save",
                "--pilot",
                "window",
            ],
            env={**os.environ, "DISPLAY": display},
            capture_output=True,
            text=True,
            timeout=120,
            cwd=tmp_path,
        )
        assert r.returncode == 0, r.stdout + r.stderr
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=10)
    keys = load_keys(kf)
    assert keys.pilot == "window" and keys.fingerprint  # no key pressed: it flew straight
    ep = _replay(tmp_path, kf)
    assert len(ep["poses"]) == keys.fingerprint_ticks


CHECKPOINT = REPO / "models" / "quick_dagger4.pt"  # a shipped network, so the takeover has something to correct


def _full_camera(tmp_path):
    # a network's commands depend on the pictures: replay at the camera it was flown with (the default)
    return tiny_config(tmp_path, "sim.camera.width=64", "sim.camera.height=64")


@pytest.mark.e2e  # a real-time flight through a pty (~10 s): make test-e2e
def test_a_takeover_through_the_terminal_front_end_replays_exactly(tmp_path):
    # the network flies; steering keys take over (HG-DAgger); idling hands back; the file replays
    kf = tmp_path / "takeover.keys"
    master, slave = os.openpty()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "avoidcli.cli",
            "fly",
            "--world",
            str(WORLD),
            "--out",
            str(kf),
            "--slowmo",
            "0.1",
            "--countdown",
            "0",
            "--pilot",
            "tester",
            "--checkpoint",
            str(CHECKPOINT),
            "--handback-idle",
            "0.5",
            "--on-crash",
            "save",
        ],
        stdin=slave,
        stdout=slave,
        stderr=slave,
        close_fds=True,
        cwd=tmp_path,
    )
    os.close(slave)
    screen, presses, t0, saw_network, saw_you = b"", 0, time.monotonic(), False, False
    try:
        while proc.poll() is None and time.monotonic() - t0 < 120:
            if select.select([master], [], [], 0.05)[0]:
                try:
                    screen = (screen + os.read(master, 1 << 16))[-200_000:]
                except OSError:
                    break
            saw_network = saw_network or b"[network flying" in screen
            saw_you = saw_you or b"[YOU flying" in screen
            if saw_network and presses < 4:  # the network flies: take over with a few presses of right
                os.write(master, b"d")
                presses += 1
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    assert proc.returncode == 0 and kf.is_file() and saw_network and saw_you
    keys = load_keys(kf)
    assert keys.version == 3 and keys.checkpoint_sha256 and keys.fingerprint
    kinds = [kind for _, kind in keys.control]
    assert kinds[:2] == ["takeover", "handback"]  # pressed, then idle for 0.5 s
    rec = record.run(_full_camera(tmp_path), REPO / "worlds", tmp_path / "replay", keys_files=[str(kf)], progress=False)
    ep = load_episode(tmp_path / "replay" / episode_file(0))  # record checked the fingerprint: the same flight
    assert len(ep["poses"]) == keys.fingerprint_ticks and rec["frames_recorded"] == len(ep["poses"])
    assert ep["is_intervention"].any() and (ep["controller"][ep["is_intervention"]] == 0).all()
    assert (ep["labelled"] == ep["is_intervention"]).all()  # the person's ticks are the labels


@pytest.mark.e2e  # real-time flights (~18 s): make test-e2e
def test_the_gated_stand_in_takes_over_and_its_file_replays_byte_for_byte_or_is_refused(tmp_path):
    from avoidcli.config import Config
    from avoidcli.errors import AvoidError
    from avoidcli.human import fly
    from avoidcli.stages import preprocess
    from avoidcli.util.fileio import sha256_file

    world = REPO / "worlds" / "canonical_001.yaml"
    a = fly.run(
        Config(),
        world,
        tmp_path / "a.keys",
        synthetic="humanlike",
        checkpoint=str(CHECKPOINT),
        seed=4,  # a seed whose DART burst lands while the network flies, so a flown command differs from its label
        noise_prob=0.02,
        log=lambda m: None,
    )
    fly.run(
        Config(),
        world,
        tmp_path / "b.keys",
        synthetic="humanlike",
        checkpoint=str(CHECKPOINT),
        seed=4,
        noise_prob=0.02,
        log=lambda m: None,
    )
    assert (tmp_path / "a.keys").read_text() == (tmp_path / "b.keys").read_text()  # seeded
    keys = load_keys(tmp_path / "a.keys")
    assert keys.synthetic.startswith("humanlike pilot gating a network") and a["takeovers"] >= 1
    cfg = _full_camera(tmp_path)
    record.run(cfg, REPO / "worlds", tmp_path / "r1", keys_files=[str(tmp_path / "a.keys")], progress=False)
    record.run(cfg, REPO / "worlds", tmp_path / "r2", keys_files=[str(tmp_path / "b.keys")], progress=False)
    assert sha256_file(tmp_path / "r1" / episode_file(0)) == sha256_file(tmp_path / "r2" / episode_file(0))
    ep = load_episode(tmp_path / "r1" / episode_file(0))
    assert ep["is_intervention"].sum() == a["person_ticks"] and (ep["actions"] != ep["labels"]).any() == bool(
        keys.noise
    )
    # labels from the person's ticks only by default; passed_weight keeps the network's, weighted
    only = preprocess.run(cfg, [tmp_path / "r1"], tmp_path / "c1", progress=False)
    assert only["counts"]["train"]["clips"] + only["counts"]["test"]["clips"] == a["person_ticks"]
    both = preprocess.run(
        tiny_config(tmp_path, "sim.camera.width=64", "sim.camera.height=64", "preprocess.passed_weight=0.25"),
        [tmp_path / "r1"],
        tmp_path / "c2",
        progress=False,
    )
    assert both["counts"]["train"]["clips"] + both["counts"]["test"]["clips"] == a["ticks"] and both["label_weights"]
    # another checkpoint, or an edited file, is refused with one line naming the file
    other = REPO / "models" / "paper_3dcnn.pt"
    with pytest.raises(AvoidError, match=r"a.keys: was flown with the network of weights sha256"):
        record.run(
            tiny_config(tmp_path, "sim.camera.width=64", "sim.camera.height=64", f"record.checkpoint={other}"),
            REPO / "worlds",
            tmp_path / "r3",
            keys_files=[str(tmp_path / "a.keys")],
            progress=False,
        )
    text = (tmp_path / "a.keys").read_text().replace(" takeover\n", " takeover\n", 1)
    t, _ = next((line.split()[0], line) for line in text.splitlines() if line.endswith(" handback"))
    (tmp_path / "c.keys").write_text(text.replace(f"{t} handback\n", "", 1))  # one hand-back less
    with pytest.raises(AvoidError, match=r"c.keys: the replay does not reproduce the recorded flight"):
        record.run(cfg, REPO / "worlds", tmp_path / "r4", keys_files=[str(tmp_path / "c.keys")], progress=False)
