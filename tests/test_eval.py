"""avoid eval on a tiny run: lockstep flights, video, shards and merge, canonical maps, reused baselines, error paths."""

import copy
import json

import numpy as np
import pytest
from conftest import TINY_TRAIN, tiny_config
from typer.testing import CliRunner

from avoidcli.cli import app
from avoidcli.stages import eval as evaluate
from avoidcli.stages import preprocess as clips

runner = CliRunner()


def test_eval_lockstep_does_not_depend_on_batch_size(data, tmp_path):
    cfg, tmp = data
    cfg = copy.deepcopy(cfg)  # the module's fixture stays as it was, whatever the test order
    ck = tmp / "train" / "checkpoint.pt"
    outs = {}
    for bs, workers in ((1, 1), (3, 2)):
        cfg.eval.batch_size, cfg.eval.workers = bs, workers
        s = evaluate.run(cfg, ck, tmp_path / f"b{bs}", clips_dir=tmp / "clips", world_sources=[str(tmp / "worlds")], progress=False)
        outs[bs] = [json.loads(l) for l in (tmp_path / f"b{bs}" / "results.jsonl").read_text().splitlines()]
    assert outs[1] == outs[3]  # neither the batch size nor the worker processes change a flight
    rows = outs[1]
    assert {r["policy"] for r in rows} == {"network", "straight", "scripted"}
    assert len(rows) == 3 * len(s["worlds"])
    assert all(r["success"] for r in rows if r["policy"] == "scripted")  # the ceiling
    pol = s["policies"]["network"]["all"]
    assert 0 <= pol["ci95"][0] <= pol["success_rate"] <= pol["ci95"][1] <= 1
    assert set(s["offline"]) >= {"train", "test"} and len(s["offline"]["test"]["confusion"]) == 3
    assert (tmp_path / "b1" / "trajectories.png").stat().st_size > 1000
    traj = np.load(tmp_path / "b1" / "trajectories.npz")
    assert traj[f"network/{rows[0]['world']}"].shape[1] == 2


def test_video(data, tmp_path):
    cfg, tmp = data
    evaluate.run(cfg, tmp / "train" / "checkpoint.pt", tmp_path / "v", world_sources=[str(tmp / "worlds")],
                 video=True, progress=False)
    vids = list((tmp_path / "v").glob("video_*.mp4"))
    assert len(vids) == 1 and vids[0].stat().st_size > 10_000


def test_sharded_eval_plus_merge_equals_one_run(data, tmp_path):
    cfg, tmp = data
    ck = tmp / "train" / "checkpoint.pt"
    src = [str(tmp / "worlds")]
    evaluate.run(cfg, ck, tmp_path / "whole", clips_dir=tmp / "clips", world_sources=src, progress=False)
    for k in range(2):
        evaluate.run(cfg, ck, tmp_path / f"e{k}", clips_dir=tmp / "clips", world_sources=src, progress=False, shard=(k, 2))
    r = runner.invoke(app, ["merge", str(tmp_path / "e0"), str(tmp_path / "e1"), "--out", str(tmp_path / "merged")])
    assert r.exit_code == 0, r.output
    for f in ("summary.json", "results.jsonl", "trajectories.npz", "trajectories.png", "config.yaml"):
        assert (tmp_path / "whole" / f).read_bytes() == (tmp_path / "merged" / f).read_bytes(), f
    for p in (tmp_path / "whole" / "trajectories").iterdir():
        assert p.read_bytes() == (tmp_path / "merged" / "trajectories" / p.name).read_bytes()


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
    evaluate.run(cfg, ck, tmp_path / "first", clips_dir=tmp / "clips", world_sources=src, progress=False,
                 baseline_cache=cache)
    n_worlds = len(json.loads((tmp_path / "plain" / "summary.json").read_text())["worlds"])
    assert len(list(cache.glob("straight-*.json"))) == len(list(cache.glob("scripted-*.json"))) == n_worlds

    def no_flying(*a, **k):
        raise AssertionError("a baseline was flown again although its flight was stored")
    monkeypatch.setattr(evaluate, "fly_baseline", no_flying)
    evaluate.run(cfg, ck, tmp_path / "reused", clips_dir=tmp / "clips", world_sources=src, progress=False,
                 baseline_cache=cache)
    for f in files:
        assert (tmp_path / "plain" / f).read_bytes() == (tmp_path / "reused" / f).read_bytes() \
            == (tmp_path / "first" / f).read_bytes(), f
    # another simulator config is another key: flown anew, not reused
    other = tiny_config(tmp, *TINY_TRAIN, "sim.speed_mps=2.5")
    with pytest.raises(AssertionError, match="flown again"):
        evaluate.run(other, ck, tmp_path / "other", clips_dir=tmp / "clips", world_sources=src, progress=False,
                     baseline_cache=cache)


def test_cli_error_paths(data, tmp_path):
    cfg, tmp = data
    r = runner.invoke(app, ["eval", "--checkpoint", str(tmp_path / "none.pt"), "--out", str(tmp_path / "e")])
    assert r.exit_code == 1 and "checkpoint not found" in r.output and "Traceback" not in r.output
    # checkpoint / data mismatch in clip length
    other = tiny_config(tmp_path, "preprocess.clip_length=6")
    clips.run(other, [tmp / "demos"], tmp_path / "clips6", progress=False)
    r = runner.invoke(app, ["eval", "--checkpoint", str(tmp / "train" / "checkpoint.pt"), "--clips", str(tmp_path / "clips6"),
                            "--worlds", str(tmp / "worlds"), "--no-canonical", "--out", str(tmp_path / "e")])
    assert r.exit_code == 1 and "clip_length 4 but the clips have 6" in r.output
    other = tiny_config(tmp_path, "preprocess.image_size=[20,20]")
    clips.run(other, [tmp / "demos"], tmp_path / "clips20", progress=False)
    r = runner.invoke(app, ["train", "--clips", str(tmp_path / "clips20"), "--out", str(tmp_path / "t"),
                            "--set", f"train.init_from={tmp / 'train' / 'checkpoint.pt'}"])
    assert r.exit_code == 1 and "image_size [16, 16] but the clips have [20, 20]" in r.output
    r = runner.invoke(app, ["train", "--clips", str(tmp_path / "nope"), "--out", str(tmp_path / "t")])
    assert r.exit_code == 1 and "clips folder not found" in r.output


def test_eval_flies_in_chunks_with_the_same_results(data, tmp_path, monkeypatch):
    # Worlds fly LIVE_WORLDS at a time (memory); a world's flight must not depend on the chunking
    from avoidcli.stages import eval as evaluate

    cfg, tmp = data
    ck = tmp / "train" / "checkpoint.pt"
    whole = evaluate.run(cfg, ck, tmp_path / "whole", world_sources=[str(tmp / "worlds")], progress=False)
    monkeypatch.setattr(evaluate, "LIVE_WORLDS", 1)
    chunked = evaluate.run(cfg, ck, tmp_path / "chunked", world_sources=[str(tmp / "worlds")], progress=False)
    assert (tmp_path / "whole" / "results.jsonl").read_bytes() == (tmp_path / "chunked" / "results.jsonl").read_bytes()
    assert whole["policies"] == chunked["policies"] and whole["forensics"] == chunked["forensics"]
