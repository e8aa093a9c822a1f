"""avoid fly --input gamepad and --calibrate without a device: joystick events posted to pygame's
own event queue (SDL's dummy drivers), read by the real front end, flown by the real simulator and
network, written as a keystroke file that avoid record replays."""

from __future__ import annotations

import os

import numpy as np
import pytest
from typer.testing import CliRunner

from avoidcli import LEFT, STRAIGHT
from avoidcli.cli import app
from avoidcli.errors import AvoidError
from avoidcli.formats.episode import load_episode
from avoidcli.formats.keys import load_keys
from avoidcli.human import fly, gamepad
from avoidcli.stages import record

os.environ["SDL_VIDEODRIVER"] = "dummy"  # no window, no display needed
os.environ["SDL_AUDIODRIVER"] = "dummy"
pygame = pytest.importorskip("pygame", reason="the gamepad extra: pip install -e '.[gamepad]'")


def post_at(monkeypatch, schedule: dict[int, list]):
    """GamepadFrontEnd.read posts ``schedule[k]`` (event type, fields) to pygame's queue on its k-th
    call (tick k of the flight), then reads the queue as it always does."""
    real, calls = gamepad.GamepadFrontEnd.read, {"n": 0}

    def read(self):
        for kind, fields in schedule.get(calls["n"], []):
            pygame.event.post(pygame.event.Event(getattr(pygame, kind), **fields))
        calls["n"] += 1
        return real(self)

    monkeypatch.setattr(gamepad.GamepadFrontEnd, "read", read)


def mapping_file(tmp_path, **fields):
    path = tmp_path / "gamepad.yaml"
    path.write_text(gamepad.mapping_text(gamepad.GamepadMapping(device="test pad", **fields)))
    return path


def axis(value, axis=0):
    return ("JOYAXISMOTION", {"joy": 0, "instance_id": 0, "axis": axis, "value": value})


def button(kind, b=5):
    return (kind, {"joy": 0, "instance_id": 0, "button": b})


def test_a_held_trigger_takes_over_and_hands_back_and_the_file_replays(data, tmp_path, monkeypatch):
    """The network flies; at tick 5 the trigger is pressed and the stick pushed left (takeover, left),
    at 12 the stick eases to -0.3 (between dead zone and threshold: left holds), at 14 it is let go
    (straight), at 20 the trigger is released (hand-back). The keystroke file says exactly that, and
    avoid record --keys replays it, its fingerprint checked, into the episode of that flight."""
    cfg, trained = data
    world = sorted((trained / "worlds").glob("train*.yaml"))[0]
    post_at(
        monkeypatch,
        {5: [button("JOYBUTTONDOWN"), axis(-0.9)], 12: [axis(-0.3)], 14: [axis(0.05)], 20: [button("JOYBUTTONUP")]},
    )
    opts = fly.FlyOptions(
        input="gamepad",
        mapping=str(mapping_file(tmp_path, takeover_button=5)),
        no_device=True,
        checkpoint=str(trained / "train" / "checkpoint.pt"),
        countdown_s=0,
        slowmo=0.01,
        on_crash="save",
    )
    out = tmp_path / "pad.keys"
    r = fly.run(cfg, world, out, opts)
    assert r["ticks"] > 21, r
    assert (r["takeovers"], r["person_ticks"]) == (1, 15)
    keys = load_keys(out)
    rate = cfg.sim.control_hz
    assert [(round(t * rate), kind) for t, kind in keys.control] == [(5, "takeover"), (20, "handback")]
    held = keys.commands(rate)
    assert list(held[:21]) == [STRAIGHT] * 5 + [LEFT] * 9 + [STRAIGHT] * 7
    record.run(cfg, trained / "worlds", tmp_path / "demos", keys_files=[str(out)], progress=False)
    episode = load_episode(tmp_path / "demos" / "episode_00000.npz")
    assert len(episode["actions"]) == r["ticks"]
    person = np.flatnonzero(episode["controller"] == 0)
    assert person.tolist() == list(range(5, 20))  # the person flew exactly while the trigger was held
    assert episode["actions"][5:14].tolist() == [LEFT] * 9


def test_an_unplugged_device_ends_the_flight_with_the_file_of_what_was_flown(data, tmp_path, monkeypatch):
    cfg, trained = data
    world = sorted((trained / "worlds").glob("train*.yaml"))[0]
    post_at(monkeypatch, {3: [axis(0.9)], 8: [("JOYDEVICEREMOVED", {"instance_id": 0})]})
    opts = fly.FlyOptions(
        input="gamepad", mapping=str(mapping_file(tmp_path)), no_device=True, countdown_s=0, slowmo=0.01
    )
    out = tmp_path / "cut.keys"
    r = fly.run(cfg, world, out, opts)
    assert (r["outcome"], r["ticks"]) == ("ended", 8)
    record.run(cfg, trained / "worlds", tmp_path / "demos", keys_files=[str(out)], progress=False)
    assert load_episode(tmp_path / "demos" / "episode_00000.npz")["meta"]["outcome"] == "ended"


def test_calibrate_finds_the_steering_axis_its_direction_and_the_takeover(tmp_path):
    pygame.display.init()
    pygame.joystick.init()  # SDL drops joystick events posted before its joystick subsystem is up
    for e in [axis(-0.95, 1), axis(0.02, 1), button("JOYBUTTONDOWN", 7)]:
        pygame.event.post(pygame.event.Event(getattr(pygame, e[0]), **e[1]))
    lines = []
    m = gamepad.calibrate(tmp_path / "m.yaml", log=lines.append, step_s=5, allow_no_device=True, optional_s=0.3)
    assert (m.axis, m.invert, m.takeover_button, m.takeover_axis) == (1, False, 7, None)
    assert (m.restart_button, m.quit_button) == (None, None)  # not pressed: the keyboard's r and q
    assert gamepad.load_mapping(tmp_path / "m.yaml") == m
    pygame.display.init()
    pygame.joystick.init()
    for e in [axis(0.9, 0), axis(0.0, 0), axis(0.95, 4)]:  # left is positive here; an analog trigger
        pygame.event.post(pygame.event.Event(getattr(pygame, e[0]), **e[1]))
    m = gamepad.calibrate(tmp_path / "t.yaml", log=lines.append, step_s=5, allow_no_device=True, optional_s=0.3)
    assert (m.axis, m.invert, m.takeover_button, m.takeover_axis) == (0, True, None, 4)
    assert any("push the steering stick fully LEFT" in line for line in lines)


def test_calibrate_takes_buttons_for_restart_and_quit_and_the_window_reads_them_as_r_and_q(tmp_path):
    """Steps 4 and 5 take the buttons for the keyboard's r and q (the takeover button pressed again
    does not count); in a flight's window a press of either is that key, so after a crash the person
    restarts or saves without letting go of the gamepad."""
    pygame.display.init()
    pygame.joystick.init()
    held = [axis(-0.95, 0), axis(0.0, 0), button("JOYBUTTONDOWN", 5), button("JOYBUTTONUP", 5)]
    for e in [*held, button("JOYBUTTONDOWN", 5), button("JOYBUTTONDOWN", 3), button("JOYBUTTONDOWN", 2)]:
        pygame.event.post(pygame.event.Event(getattr(pygame, e[0]), **e[1]))
    m = gamepad.calibrate(tmp_path / "m.yaml", log=[].append, step_s=5, allow_no_device=True, optional_s=2)
    assert (m.takeover_button, m.restart_button, m.quit_button) == (5, 3, 2)
    assert gamepad.load_mapping(tmp_path / "m.yaml") == m
    with gamepad.GamepadFrontEnd(m, allow_no_device=True) as ui:
        pygame.joystick.init()
        for b, key in ((3, "r"), (2, "q")):
            pygame.event.post(pygame.event.Event(pygame.JOYBUTTONDOWN, joy=0, instance_id=0, button=b))
            assert ui.wait_for("rq") == key
        ui.message("crashed: r to restart, q to save this flight and quit")  # names the buttons, draws


def test_without_a_device_fly_says_none_was_found_in_one_line(tmp_path):
    from conftest import REPO

    args = ["fly", "--world", str(REPO / "worlds" / "train_arena_000.yaml"), "--out", str(tmp_path / "x.keys")]
    got = CliRunner().invoke(app, [*args, "--input", "gamepad"])
    assert got.exit_code == 1 and "no gamepad or joystick found" in got.output
    assert "ls /dev/input/js" in got.output and len(got.output.strip().splitlines()) == 1


def test_a_bad_mapping_file_is_one_line_naming_the_field(tmp_path):
    path = mapping_file(tmp_path)
    path.write_text(path.read_text().replace("dead_zone: 0.2", "dead_zone: lots"))
    with pytest.raises(AvoidError, match="field 'dead_zone'"):
        gamepad.load_mapping(path)
    path.write_text(path.read_text().replace("dead_zone: lots", "dead_zone: 0.7"))
    with pytest.raises(AvoidError, match="dead_zone 0.7 and threshold 0.5"):
        gamepad.load_mapping(path)
    fixed = path.read_text().replace("dead_zone: 0.7", "dead_zone: 0.2")
    path.write_text(fixed.replace("quit_button: null", "quit_button: 0"))
    with pytest.raises(AvoidError, match="share a button"):  # the takeover's button 0 as quit too
        gamepad.load_mapping(path)


def test_a_version_1_mapping_still_loads_without_restart_and_quit_buttons(tmp_path):
    text = mapping_file(tmp_path).read_text()
    v1 = [line for line in text.splitlines() if not line.startswith(("restart_button", "quit_button"))]
    (tmp_path / "v1.yaml").write_text("\n".join(v1).replace("version: 2", "version: 1") + "\n")
    m = gamepad.load_mapping(tmp_path / "v1.yaml")
    assert (m.restart_button, m.quit_button, m.takeover_button) == (None, None, 0)
