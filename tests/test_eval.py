"""avoid eval on a tiny run: lockstep flights, video, shards and merge, canonical maps, reused
baselines, error paths."""

import copy
import json

import numpy as np
import pytest
from conftest import TINY_TRAIN, tiny_config
from typer.testing import CliRunner

from avoidcli.cli import app
from avoidcli.flights import baselines
from avoidcli.stages import eval as evaluate  # eval is a builtin's name
from avoidcli.stages import preprocess

runner = CliRunner()


def test_eval_lockstep_does_not_depend_on_batch_size(data, tmp_path):
    cfg, tmp = data
    cfg = copy.deepcopy(cfg)  # the module's fixture stays as it was, whatever the test order
    ck = tmp / "train" / "checkpoint.pt"
    outs = {}
    for bs, workers in ((1, 1), (3, 2)):
        cfg.eval.batch_size, cfg.eval.workers = bs, workers
        s = evaluate.run(
            cfg, ck, tmp_path / f"b{bs}", clips_dir=tmp / "clips", world_sources=[str(tmp / "worlds")], progress=False
        ).summary
        outs[bs] = [json.loads(line) for line in (tmp_path / f"b{bs}" / "results.jsonl").read_text().splitlines()]
    assert outs[1] == outs[3]  # neither the batch size nor the worker processes change a flight
    rows = outs[1]
    assert {r["policy"] for r in rows} == {"network", "straight", "scripted"}
    assert len(rows) == 3 * len(s["worlds"])
    assert all(r["success"] for r in rows if r["policy"] == "scripted")  # the ceiling
    pol = s["policies"]["network"]["all"]
    from avoidcli.util.stats import wilson_interval

    network = [r for r in rows if r["policy"] == "network"]
    k = sum(r["outcome"] == "success" for r in network)
    assert (pol["successes"], pol["worlds"], pol["success_rate"]) == (k, len(network), k / len(network))
    assert pol["ci95"] == list(wilson_interval(k, len(network)))
    assert pol["crashes"] == sum(r["outcome"] == "crash" for r in network)
    assert set(s["offline"]) >= {"train", "test"} and len(s["offline"]["test"]["confusion"]) == 3
    import cv2

    # the canonical maps' pictures stacked (here, without canonical maps, the first worlds'), each its paths drawn
    pics = [cv2.imread(str(tmp_path / "b1" / "trajectories" / f"{w['name']}.png")) for w in s["worlds"][:3]]
    whole = cv2.imread(str(tmp_path / "b1" / "trajectories.png"))
    assert whole.shape[0] == sum(p.shape[0] + 6 for p in pics) and whole.shape[1] == max(p.shape[1] for p in pics)
    assert np.array_equal(whole[: pics[0].shape[0], : pics[0].shape[1]], pics[0])
    from avoidcli.formats.world import load_world
    from avoidcli.util.plots import trajectories_figure

    bare = trajectories_figure(load_world(tmp / "worlds" / f"{s['worlds'][0]['name']}.yaml"), [])
    assert bare.shape == pics[0].shape and (bare != pics[0]).any()  # the flown paths are on it
    traj = np.load(tmp_path / "b1" / "trajectories.npz")
    assert traj[f"network/{rows[0]['world']}"].shape[1] == 2


def test_video(data, tmp_path):
    cfg, tmp = data
    evaluate.run(
        cfg,
        tmp / "train" / "checkpoint.pt",
        tmp_path / "v",
        world_sources=[str(tmp / "worlds")],
        video=True,
        progress=False,
    )
    vids = list((tmp_path / "v").glob("video_*.mp4"))
    assert len(vids) == 1
    import cv2

    name = vids[0].stem[len("video_") :]
    rows = [json.loads(line) for line in (tmp_path / "v" / "results.jsonl").read_text().splitlines()]
    assert name == rows[0]["world"]  # the default film: the run's first world
    ticks = next(r["steps"] for r in rows if r["world"] == name and r["policy"] == "network")
    cap = cv2.VideoCapture(str(vids[0]))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    assert len(frames) == ticks and frames[0].std() > 10  # one frame per decision, and not a blank one
    assert not np.array_equal(frames[0], frames[-1])  # the view and the map move


def test_sharded_eval_plus_merge_equals_one_run(data, tmp_path):
    cfg, tmp = data
    ck = tmp / "train" / "checkpoint.pt"
    src = [str(tmp / "worlds")]
    # with --video: every shard films the world one run films (the run's first), not its own first
    evaluate.run(cfg, ck, tmp_path / "whole", clips_dir=tmp / "clips", world_sources=src, progress=False, video=True)
    for k in range(2):
        evaluate.run(
            cfg,
            ck,
            tmp_path / f"e{k}",
            clips_dir=tmp / "clips",
            world_sources=src,
            progress=False,
            shard=(k, 2),
            video=True,
        )
    r = runner.invoke(app, ["merge", str(tmp_path / "e0"), str(tmp_path / "e1"), "--out", str(tmp_path / "merged")])
    assert r.exit_code == 0, r.output
    whole = sorted(str(p.relative_to(tmp_path / "whole")) for p in (tmp_path / "whole").rglob("*") if p.is_file())
    merged = sorted(str(p.relative_to(tmp_path / "merged")) for p in (tmp_path / "merged").rglob("*") if p.is_file())
    assert whole == merged and len([f for f in whole if f.startswith("video_")]) == 1  # diff -r: the same files ...
    for f in whole:  # ... with the same bytes
        assert (tmp_path / "whole" / f).read_bytes() == (tmp_path / "merged" / f).read_bytes(), f


def test_a_canonical_map_listed_twice_is_flown_once_as_canonical(tmp_path):
    # `avoid eval --worlds worlds` lists the repository's canonical maps a second time
    from avoidcli.stages.eval import gather_worlds
    from avoidcli.util.paths import REPO_WORLDS

    cfg = tiny_config(tmp_path)
    worlds, canonical = gather_worlds(cfg, tmp_path, [str(REPO_WORLDS)])
    names = [w.name for w in worlds]
    assert len(names) == len(set(names)) == 3  # the test-kind worlds of worlds/ are the canonical maps
    assert all(canonical)


def test_reused_baseline_flights_give_the_same_bytes(data, tmp_path, monkeypatch):
    cfg, tmp = data
    ck, src = tmp / "train" / "checkpoint.pt", [str(tmp / "worlds")]
    files = ("summary.json", "results.jsonl", "trajectories.npz", "trajectories.png")
    evaluate.run(cfg, ck, tmp_path / "plain", clips_dir=tmp / "clips", world_sources=src, progress=False)
    cache = tmp_path / "baselines"
    evaluate.run(
        cfg, ck, tmp_path / "first", clips_dir=tmp / "clips", world_sources=src, progress=False, baseline_cache=cache
    )
    n_worlds = len(json.loads((tmp_path / "plain" / "summary.json").read_text())["worlds"])
    assert len(list(cache.glob("straight-*.json"))) == len(list(cache.glob("scripted-*.json"))) == n_worlds

    def no_flying(*a, **k):
        raise AssertionError("a baseline was flown again although its flight was stored")

    monkeypatch.setattr(baselines, "fly_baseline", no_flying)
    evaluate.run(
        cfg, ck, tmp_path / "reused", clips_dir=tmp / "clips", world_sources=src, progress=False, baseline_cache=cache
    )
    for f in files:
        assert (
            (tmp_path / "plain" / f).read_bytes()
            == (tmp_path / "reused" / f).read_bytes()
            == (tmp_path / "first" / f).read_bytes()
        ), f
    # another simulator config is another key: flown anew, not reused
    other = tiny_config(tmp, *TINY_TRAIN, "sim.speed_mps=2.5")
    with pytest.raises(AssertionError, match="flown again"):
        evaluate.run(
            other,
            ck,
            tmp_path / "other",
            clips_dir=tmp / "clips",
            world_sources=src,
            progress=False,
            baseline_cache=cache,
        )
    # other code on the baselines' path (the simulator, the pilot, fly_baseline): flown anew too
    monkeypatch.setattr(baselines, "_baseline_code", lambda: "0" * 64)
    with pytest.raises(AssertionError, match="flown again"):
        evaluate.run(
            cfg,
            ck,
            tmp_path / "newcode",
            clips_dir=tmp / "clips",
            world_sources=src,
            progress=False,
            baseline_cache=cache,
        )


def test_cli_error_paths(data, tmp_path):
    cfg, tmp = data
    r = runner.invoke(app, ["eval", "--checkpoint", str(tmp_path / "none.pt"), "--out", str(tmp_path / "e")])
    assert r.exit_code == 1 and "checkpoint not found" in r.output and "Traceback" not in r.output
    # checkpoint / data mismatch in clip length
    other = tiny_config(tmp_path, "preprocess.clip_length=6")
    preprocess.run(other, [tmp / "demos"], tmp_path / "clips6", progress=False)
    r = runner.invoke(
        app,
        [
            "eval",
            "--checkpoint",
            str(tmp / "train" / "checkpoint.pt"),
            "--clips",
            str(tmp_path / "clips6"),
            "--worlds",
            str(tmp / "worlds"),
            "--no-canonical",
            "--out",
            str(tmp_path / "e"),
        ],
    )
    assert r.exit_code == 1 and "clip_length 4 but the clips have 6" in r.output
    other = tiny_config(tmp_path, "preprocess.image_size=[20,20]")
    preprocess.run(other, [tmp / "demos"], tmp_path / "clips20", progress=False)
    r = runner.invoke(
        app,
        [
            "train",
            "--clips",
            str(tmp_path / "clips20"),
            "--out",
            str(tmp_path / "t"),
            "--set",
            f"train.init_from={tmp / 'train' / 'checkpoint.pt'}",
        ],
    )
    assert r.exit_code == 1 and "image_size [16, 16] but the clips have [20, 20]" in r.output
    r = runner.invoke(app, ["train", "--clips", str(tmp_path / "nope"), "--out", str(tmp_path / "t")])
    assert r.exit_code == 1 and "clips folder not found" in r.output


def test_eval_flies_in_chunks_with_the_same_results(data, tmp_path, monkeypatch):
    # Worlds fly LIVE_WORLDS at a time (memory); a world's flight must not depend on the chunking
    from avoidcli.stages import eval as evaluate

    cfg, tmp = data
    ck = tmp / "train" / "checkpoint.pt"
    whole = evaluate.run(cfg, ck, tmp_path / "whole", world_sources=[str(tmp / "worlds")], progress=False).summary
    monkeypatch.setattr(evaluate, "LIVE_WORLDS", 1)
    chunked = evaluate.run(cfg, ck, tmp_path / "chunked", world_sources=[str(tmp / "worlds")], progress=False).summary
    assert (tmp_path / "whole" / "results.jsonl").read_bytes() == (tmp_path / "chunked" / "results.jsonl").read_bytes()
    assert whole["policies"] == chunked["policies"] and whole["forensics"] == chunked["forensics"]


@pytest.mark.parametrize("backend", ["shares", "pipelined"])
def test_each_lockstep_backend_flies_the_worlds_as_one_process_does(data, backend):
    """Every backend of sim.lockstep (the worlds shared out with the network rebuilt in each worker;
    the environments in workers with the network here, pipelined) flies exactly what ``together``
    flies in one process: the same rows, paths, commands and kept views."""
    from avoidcli.formats.world import load_worlds
    from avoidcli.learn.policies import NetworkPolicy
    from avoidcli.sim import lockstep

    cfg, tmp = data
    net = NetworkPolicy(tmp / "train" / "checkpoint.pt")

    class InMemory:  # what a caller's own policy object looks like: no file a worker could load
        clip_length, image_size = net.clip_length, net.image_size
        heading_input = getattr(net, "heading_input", False)
        calls = 0

        def act(self, clips, heading=None):
            InMemory.calls += 1  # decided here, in the main process
            return net.act(clips, heading)

    worlds = load_worlds(tmp / "worlds", kind="test") + load_worlds(tmp / "worlds", kind="train")
    assert lockstep.choose_backend(InMemory(), 2) == "pipelined" and lockstep.choose_backend(net, 2) == "shares"
    assert lockstep.choose_backend(net, 1) == "together"
    alone, _ = lockstep.fly_lockstep(net, worlds, cfg.sim, batch_size=4, progress=False, backend="together")
    policy = InMemory() if backend == "pipelined" else net
    other, stats = lockstep.fly_lockstep(
        policy, worlds, cfg.sim, batch_size=4, progress=False, workers=2, backend=backend
    )
    dt = 1.0 / cfg.sim.control_hz
    assert [r.row(dt) for r in other] == [r.row(dt) for r in alone]
    assert [r.xy for r in other] == [r.xy for r in alone] and [r.actions for r in other] == [r.actions for r in alone]
    assert [r.poses for r in other] == [r.poses for r in alone]
    assert all(np.array_equal(np.stack(a.views), np.stack(b.views)) for a, b in zip(other, alone))
    assert stats["decisions"] == sum(len(r.actions) for r in alone)
    assert (InMemory.calls > 0) == (backend == "pipelined")  # the pipelined network decides here
