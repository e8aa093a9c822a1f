"""Physical nonsense is refused with a message that says what to change (the fuzz tests in
tests/test_fuzz.py check the general property; these pin the messages of the named cases)."""

from __future__ import annotations

import pytest
import yaml
from conftest import REPO, tiny_config

from avoidcli.config import ConfigError, load_config
from avoidcli.errors import AvoidError
from avoidcli.formats.world import WorldError, world_from_dict
from avoidcli.stages import gen_world, preprocess, record

WORLD = yaml.safe_load((REPO / "worlds" / "canonical_000.yaml").read_text())


def refused(data, match):
    with pytest.raises(WorldError, match=match):
        world_from_dict(data, "bad.yaml")


def edited(**changes):
    import copy

    d = copy.deepcopy(WORLD)
    for path, value in changes.items():
        node = d
        *parents, last = path.split("__")
        for p in parents:
            node = node[int(p)] if p.isdigit() else node[p]
        node[int(last) if last.isdigit() else last] = value
    return d


def test_negative_sizes_are_refused_by_field():
    refused(edited(obstacles__0__radius_m=-0.4), r"bad.yaml: field 'obstacles\[0\].radius_m' must be > 0")
    refused(edited(arena__width_m=-10), r"field 'arena.width_m' must be > 0")
    with pytest.raises(
        ConfigError, match=r"'gen_world\.train\.cylinder_radius_m' must be \[low, high\] with 0 <= low <= high"
    ):
        load_config(None, ["gen_world.train.cylinder_radius_m=[-0.3, 0.6]"])
    with pytest.raises(ConfigError, match=r"'sim.altitude_m' must be > 0"):
        load_config(None, ["sim.altitude_m=-1"])


def test_an_obstacle_on_the_start_pose_is_refused_naming_it():
    o = WORLD["obstacles"][2]
    refused(
        edited(start__x_m=o["x_m"], start__y_m=o["y_m"]),
        r"the start pose .* lies inside obstacles\[2\]; keep at least 0.5 m clear around it \(move the start or the "
        r"obstacle\)",
    )
    refused(edited(start__y_m=4.8), r"is 0.20 m from a wall")


def test_a_goal_behind_the_start_is_refused():
    refused(edited(goal_x_m=1.0), r"field 'goal_x_m' \(1\) must lie ahead of the start \(start.x_m = 2\)")
    refused(edited(goal_x_m=150.0), r"and before the end wall \(arena.length_m = 100\); move the goal")


def test_a_model_that_cannot_take_the_clip_is_refused_at_load():
    with pytest.raises(ConfigError, match=r"'preprocess.clip_length' is 2, but model.kind cnn3d pools time twice"):
        load_config(None, ["preprocess.clip_length=2"])
    assert load_config(None, ["preprocess.clip_length=2", "model.kind=cnn2d_frame"]).preprocess.clip_length == 2
    with pytest.raises(ConfigError, match=r"image_size' each side in \[4, 512\]"):
        load_config(None, ["preprocess.image_size=[2, 32]"])


def test_a_clip_longer_than_every_episode_is_refused(tmp_path):
    cfg = tiny_config(tmp_path, "record.episodes=2", "preprocess.clip_length=1000")
    gen_world.run(cfg, tmp_path / "worlds", kinds=("train",), count=1, progress=False)
    record.run(cfg, tmp_path / "worlds", tmp_path / "demos", progress=False)
    with pytest.raises(
        AvoidError,
        match=r"preprocess.clip_length=1000 frames is longer than every episode in .*demos "
        r"\(the longest has \d+\); lower preprocess.clip_length",
    ):
        preprocess.run(cfg, [tmp_path / "demos"], tmp_path / "clips", progress=False)
    assert not (tmp_path / "clips").exists()  # refused before anything is written


def test_unreadable_text_is_refused_by_name(tmp_path):
    from avoidcli.formats.keys import load_keys
    from avoidcli.formats.world import load_world

    bad = tmp_path / "w.yaml"
    bad.write_bytes(b"format: avoid.world\n\xff\xfe")
    with pytest.raises(AvoidError, match=r"w.yaml: byte 20 is not UTF-8 text, so this is not a world file"):
        load_world(bad)
    with pytest.raises(AvoidError, match=r"w.yaml: byte 20 is not UTF-8 text, so this is not a keystroke file"):
        load_keys(bad)
    with pytest.raises(AvoidError, match=r"w.yaml: byte 20 is not UTF-8 text, so this is not a config file"):
        load_config(bad)


HUGE_INT = "7" * 5000
DEEP_LIST = "[" * 5000 + "]" * 5000


@pytest.mark.parametrize(
    "what, edit",
    [
        ("a 5,000-digit integer", lambda text: text.replace("speed_mps: 2.0", f"speed_mps: {HUGE_INT}")),
        ("a list nested 5,000 deep", lambda text: text.replace("speed_mps: 2.0", f"speed_mps: {DEEP_LIST}")),
        (
            "block items nested 5,000 deep",
            lambda text: text.replace("speed_mps: 2.0", "speed_mps:\n" + "- " * 5000 + "1"),
        ),
    ],
)
def test_python_limits_in_a_config_end_in_one_line_naming_the_file(tmp_path, what, edit):
    from typer.testing import CliRunner

    from avoidcli.cli import app

    text = (REPO / "configs" / "quick.yaml").read_text()
    assert "speed_mps: 2.0" in text
    bad = tmp_path / "bad.yaml"
    bad.write_text(edit(text))
    for cmd in (["config"], ["gen-world", "--out", str(tmp_path / "w")], ["record", "--out", str(tmp_path / "d")]):
        r = CliRunner().invoke(app, [*cmd, "--config", str(bad)])
        assert r.exit_code == 1 and "Traceback" not in r.output, (what, cmd, r.output[-500:])
        assert len(r.stderr.strip().splitlines()) == 1 and f"{bad}: line" in r.stderr, (what, cmd, r.stderr[:300])
        assert not (tmp_path / "w").exists() and not (tmp_path / "d").exists()


@pytest.mark.parametrize(
    "edit", [lambda text: text.replace("seed: ", f"seed: {HUGE_INT}", 1), lambda text: text + f"notes: {DEEP_LIST}\n"]
)
def test_python_limits_in_a_world_end_in_one_line_naming_the_file(tmp_path, edit):
    from typer.testing import CliRunner

    from avoidcli.cli import app

    bad = tmp_path / "w.yaml"
    bad.write_text(edit((REPO / "worlds" / "canonical_000.yaml").read_text()))
    r = CliRunner().invoke(app, ["record", "--worlds", str(bad), "--out", str(tmp_path / "d")])
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert len(r.stderr.strip().splitlines()) == 1 and f"{bad}: line" in r.stderr, r.stderr[:300]
    assert not (tmp_path / "d").exists()


def test_json_manifests_and_keystroke_files_past_python_limits_are_refused_by_name(tmp_path):
    from avoidcli.formats.header import read_json
    from avoidcli.formats.keys import parse_keys

    (tmp_path / "m.json").write_text('{"format": "avoid.demos", "version": ' + HUGE_INT + "}")
    with pytest.raises(AvoidError, match=r"m.json: cannot be parsed as JSON \(ValueError: Exceeds the limit"):
        read_json(tmp_path / "m.json", "avoid.demos", 7, "record again")
    # refused before json.loads: a RecursionError caught in Python 3.11 can break a later
    # np.load (its header parse) with 'AST constructor recursion depth mismatch'
    (tmp_path / "m.json").write_text('{"format": ' + DEEP_LIST + "}")
    with pytest.raises(AvoidError, match=r"m.json: nested more than 32 levels deep"):
        read_json(tmp_path / "m.json", "avoid.demos", 7, "record again")
    import numpy as np

    np.save(tmp_path / "a.npy", np.arange(3))
    assert np.load(tmp_path / "a.npy").tolist() == [0, 1, 2]
    with pytest.raises(AvoidError, match=r"k.keys: line 3: a number of 5,000 digits"):
        parse_keys(f"avoid-keys 2\nworld w sha256:a\nfingerprint sha256:a ticks {HUGE_INT} sim sha256:b\n", "k.keys")
    with pytest.raises(AvoidError, match=r"k.keys: line 3: a number of 5,000 digits"):
        parse_keys(f"avoid-keys 2\nworld w sha256:a\n{HUGE_INT} down left\n", "k.keys")


def test_a_config_above_a_sane_size_is_refused_before_it_is_parsed(tmp_path):
    bad = tmp_path / "big.yaml"
    bad.write_text("# padding\n" * 500_000)  # 5 MB of comments
    with pytest.raises(
        AvoidError, match=r"big.yaml: 5,000,000 bytes is too big for a config file \(at most 4,194,304\)"
    ):
        load_config(bad)
