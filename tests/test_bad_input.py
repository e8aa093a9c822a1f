"""Physical nonsense is refused with a message that says what to change (the fuzz tests in
tests/test_fuzz.py check the general property; these pin the messages of the named cases)."""

from __future__ import annotations

import pytest
import yaml

from avoidcli import clips, gen_world, record
from avoidcli.config import ConfigError, load_config
from avoidcli.errors import AvoidError
from avoidcli.world import WorldError, world_from_dict
from conftest import REPO, tiny_config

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
    with pytest.raises(ConfigError, match=r"'cylinder_radius_m' must be \[low, high\] with 0 <= low <= high"):
        load_config(None, ["gen_world.train.cylinder_radius_m=[-0.3, 0.6]"])
    with pytest.raises(ConfigError, match=r"'sim.altitude_m' must be > 0"):
        load_config(None, ["sim.altitude_m=-1"])


def test_an_obstacle_on_the_start_pose_is_refused_naming_it():
    o = WORLD["obstacles"][2]
    refused(edited(start__x_m=o["x_m"], start__y_m=o["y_m"]),
            r"the start pose .* lies inside obstacles\[2\]; keep at least 0.5 m clear around it \(move the start or the obstacle\)")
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
    with pytest.raises(AvoidError, match=r"preprocess.clip_length=1000 frames is longer than every episode in .*demos "
                                         r"\(the longest has \d+\); lower preprocess.clip_length"):
        clips.run(cfg, [tmp_path / "demos"], tmp_path / "clips", progress=False)
    assert not (tmp_path / "clips").exists()  # refused before anything is written


def test_unreadable_text_is_refused_by_name(tmp_path):
    from avoidcli.keys import load_keys
    from avoidcli.world import load_world

    bad = tmp_path / "w.yaml"
    bad.write_bytes(b"format: avoid.world\n\xff\xfe")
    with pytest.raises(AvoidError, match=r"w.yaml: byte 20 is not UTF-8 text, so this is not a world file"):
        load_world(bad)
    with pytest.raises(AvoidError, match=r"w.yaml: byte 20 is not UTF-8 text, so this is not a keystroke file"):
        load_keys(bad)
    with pytest.raises(AvoidError, match=r"w.yaml: byte 20 is not UTF-8 text, so this is not a config file"):
        load_config(bad)
