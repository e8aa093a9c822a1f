"""avoid export --format lerobot: the demonstrations load back in LeRobot frame for frame.

LeRobot lives in its own environment (make compat-lerobot); in avoid's own the test is skipped."""

import json

import numpy as np
import pytest

from avoidcli.formats.episode import load_episode, read_manifest


def scalar(value):
    """A (1,)-shaped feature as LeRobot hands it back (a 0-d or 1-element tensor) as a Python number."""
    return value.reshape(-1)[0].item()


def test_a_lerobot_export_loads_back_and_matches_the_demos(data, tmp_path):
    pytest.importorskip("lerobot")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from avoidcli.integrations import lerobot_export

    cfg, tmp = data
    r = lerobot_export.run(tmp / "demos", tmp / "worlds", "avoid/tiny", root=tmp_path, progress=False)
    manifest = read_manifest(tmp / "demos")
    dataset = LeRobotDataset("avoid/tiny", root=tmp_path / "avoid/tiny")
    demos = [load_episode(tmp / "demos" / row["file"]) for row in manifest["episodes"]]
    demos = [d for d in demos if len(d["actions"])]
    assert r["episodes"] == dataset.meta.total_episodes == len(demos)
    assert dataset.fps == round(cfg.sim.control_hz)
    assert dataset.num_frames == sum(len(d["actions"]) for d in demos)
    side = json.loads((tmp_path / "avoid/tiny" / lerobot_export.SIDE_FILE).read_text())
    start = 0
    for i, demo in enumerate(demos):
        n = len(demo["actions"])
        # the episode's boundaries, as LeRobot's own index gives them
        ep_meta = dataset.meta.episodes[i]
        assert (ep_meta["dataset_from_index"], ep_meta["dataset_to_index"]) == (start, start + n)
        assert side["episodes"][i]["world_sha256"] == demo["meta"]["world_sha256"]
        items = [dataset[j] for j in range(start, start + n)]
        assert all(scalar(it["episode_index"]) == i for it in items)
        assert [scalar(it["frame_index"]) for it in items] == list(range(n))
        # frames byte for byte: LeRobot hands images back as float CHW in [0, 1]
        frames = np.stack([np.round(it["observation.image"].numpy().transpose(1, 2, 0) * 255) for it in items])
        assert np.array_equal(frames.astype(np.uint8), demo["frames"])
        assert np.array_equal(np.array([scalar(it["action"]) for it in items]), demo["actions"])
        assert np.array_equal(np.array([scalar(it["teacher_command"]) for it in items]), demo["labels"])
        done = np.array([bool(scalar(it["next.done"])) for it in items])
        assert not done[:-1].any() and done[-1] == (demo["meta"]["outcome"] in ("crash", "success"))
        assert np.allclose(np.stack([it["observation.state"].numpy() for it in items]), demo["poses"], atol=1e-6)
        assert all(it["task"] == lerobot_export.TASK for it in items)
        start += n


def test_without_lerobot_the_export_says_where_it_lives(data, tmp_path, monkeypatch):
    """In avoid's own environment (no lerobot) the export fails in one line naming make compat-lerobot."""
    import sys

    from typer.testing import CliRunner

    from avoidcli.cli import app

    monkeypatch.setitem(sys.modules, "lerobot", None)  # as if not installed, in either environment
    monkeypatch.setitem(sys.modules, "lerobot.datasets.lerobot_dataset", None)
    _, tmp = data
    r = CliRunner().invoke(
        app,
        [
            "export",
            str(tmp / "demos"),
            "--worlds",
            str(tmp / "worlds"),
            "--format",
            "lerobot",
            "--out",
            "avoid/tiny",
            "--root",
            str(tmp_path),
        ],
    )
    assert r.exit_code != 0 and "make compat-lerobot" in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(
        app, ["export", str(tmp / "demos"), "--worlds", str(tmp / "worlds"), "--format", "rlds", "--out", "avoid/tiny"]
    )
    assert r.exit_code != 0 and "use minari or lerobot" in r.output
