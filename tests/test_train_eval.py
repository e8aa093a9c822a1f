"""train and eval on a tiny run: determinism, resume, checkpoints, lockstep, error paths."""

import copy
import json

import numpy as np
import pytest
import torch
from conftest import set_args, tiny_config
from typer.testing import CliRunner

from avoidcli.cli import app
from avoidcli.errors import AvoidError
from avoidcli.formats.checkpoint import load_checkpoint
from avoidcli.formats.clips import ClipData
from avoidcli.formats.episode import load_episode
from avoidcli.learn.batches import Batches
from avoidcli.learn.models import NetworkPolicy
from avoidcli.learn.transforms import ClipBuffer
from avoidcli.stages import eval as evaluate
from avoidcli.stages import gen_world, record, train
from avoidcli.stages import preprocess as clips
from avoidcli.stages.train import weights_digest

TINY_TRAIN = ["train.epochs=1", "train.batch_size=32", "train.eval_every=5", "train.threads=1",
              "eval.canonical=false", "eval.batch_size=4"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tiny")
    cfg = tiny_config(tmp, *TINY_TRAIN)
    gen_world.run(cfg, tmp / "worlds", progress=False)
    record.run(cfg, tmp / "worlds", tmp / "demos", progress=False)
    clips.run(cfg, [tmp / "demos"], tmp / "clips", progress=False)
    train.run(cfg, tmp / "clips", tmp / "train", progress=False)
    return cfg, tmp


def test_checkpoint_describes_itself(data):
    cfg, tmp = data
    ck = load_checkpoint(tmp / "train" / "checkpoint.pt")
    assert ck["data"]["clip_length"] == 4 and ck["data"]["image_size"] == [16, 16]
    assert ck["data"]["class_names"] == ["left", "right", "straight"]
    assert ck["config"]["train"]["lr"] == 0.001 and ck["model_config"]["channels"] == [8, 16, 32, 32]
    assert ck["step"] > 0 and "test/acc" in ck["metrics"]
    # a policy is rebuilt from the checkpoint alone
    pol = NetworkPolicy(tmp / "train" / "checkpoint.pt")
    assert pol.act(np.zeros((2, 4, 16, 16), np.uint8)).shape == (2,)
    lines = [json.loads(l) for l in (tmp / "train" / "metrics.jsonl").read_text().splitlines()]
    assert lines[-1]["step"] == ck["step"] and {"train/loss", "test/loss", "train/acc", "test/acc"} <= set(lines[-1])
    assert (tmp / "train" / "curves.png").stat().st_size > 1000


def test_same_seed_same_weights(data, tmp_path):
    cfg, tmp = data
    train.run(cfg, tmp / "clips", tmp_path / "again", progress=False)
    a = torch.load(tmp / "train" / "checkpoint.pt", weights_only=False)["model_state"]
    b = torch.load(tmp_path / "again" / "checkpoint.pt", weights_only=False)["model_state"]
    assert weights_digest(a) == weights_digest(b)


def test_resume_gives_the_uninterrupted_weights(data, tmp_path):
    cfg, tmp = data
    full = torch.load(tmp / "train" / "checkpoint.pt", weights_only=False)
    train.run(cfg, tmp / "clips", tmp_path / "r", progress=False, max_steps=5)  # 'interrupted' at step 5
    assert load_checkpoint(tmp_path / "r" / "checkpoint.pt")["step"] == 5
    r = train.run(cfg, tmp / "clips", tmp_path / "r", resume=True, progress=False)
    # it went on from the saved step (a resume that started again from 0 would end with the
    # same weights, training being deterministic, and fail here)
    assert r["resumed_from_step"] == 5 and r["steps_run"] == full["step"] - 5
    resumed = torch.load(tmp_path / "r" / "checkpoint.pt", weights_only=False)
    assert resumed["step"] == full["step"]
    lines = [json.loads(l) for l in (tmp_path / "r" / "metrics.jsonl").read_text().splitlines()]
    assert lines[0]["step"] == 5  # the interrupted run's line, kept
    assert weights_digest(resumed["model_state"]) == weights_digest(full["model_state"])


def test_class_weights_option(data):
    from avoidcli.stages.train import class_weights

    labels = np.array([0] * 10 + [1] * 10 + [2] * 80)
    w = class_weights(labels, "balanced")
    assert w[2] < w[0] and torch.isclose(w[0], w[1])
    assert class_weights(labels, "none") is None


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


def test_dagger_record_labels_what_the_network_flies(data, tmp_path):
    cfg, tmp = data
    c = tiny_config(tmp_path, *TINY_TRAIN, "record.pilot=network", f"record.checkpoint={tmp / 'train' / 'checkpoint.pt'}",
                    "record.beta=0.0", "record.episodes=2")
    record.run(c, tmp / "worlds", tmp_path / "dg", progress=False)
    assert load_episode(tmp_path / "dg" / "episode_00000.npz")["meta"]["labeller"] == "scripted"
    policy = NetworkPolicy(tmp / "train" / "checkpoint.pt")
    differ = 0
    for i in range(2):
        ep = load_episode(tmp_path / "dg" / f"episode_{i:05d}.npz")
        assert ep["meta"]["pilot"] == "network"
        # the network flew every tick (beta 0): each flown command is the network's on the clip
        # of the frames seen so far, assembled as in eval
        buf = ClipBuffer(policy.clip_length, policy.image_size)
        flown = [int(policy.act(buf.push(f)[None])[0]) for f in ep["frames"]]
        assert flown == ep["actions"].tolist(), i
        differ += int((ep["labels"] != ep["actions"]).sum())
        assert ep["meta"]["relabelled"] == bool((ep["labels"] != ep["actions"]).any())
    # the labels are the scripted pilot's, not the network's: they differ somewhere
    assert differ > 0


runner = CliRunner()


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


def test_all_five_stages_end_to_end_through_the_cli(tmp_path):
    s = set_args([f"run_dir={tmp_path / 'run'}", "gen_world.train_count=1", "gen_world.test_count=2",
                  "gen_world.train.length_m=20", "gen_world.test.length_m=30", "sim.camera.width=32",
                  "sim.camera.height=32", "record.episodes=3", "preprocess.clip_length=4",
                  "preprocess.image_size=[16,16]", *TINY_TRAIN])
    for cmd in ("gen-world", "record", "preprocess", "train", "eval"):
        r = runner.invoke(app, [cmd, *s, "--no-progress"])
        assert r.exit_code == 0, (cmd, r.output)
    assert "network" in r.output and "scripted" in r.output and "straight" in r.output
    summary = json.loads((tmp_path / "run" / "eval" / "summary.json").read_text())
    assert summary["format"] == "avoid.eval" and set(summary["policies"]) == {"network", "straight", "scripted"}
    # Every stage's manifest lists the content hash of what it wrote; readers check them
    from avoidcli.formats.summaries import load_summary

    run = tmp_path / "run"
    assert set(summary["files"]) >= {"results.jsonl", "trajectories.npz", "trajectories.png", "config.yaml"}
    assert set(json.loads((run / "clips" / "meta.json").read_text())["files"]) == {"frames.npy", "index.npz", "config.yaml"}
    load_summary(run / "eval" / "summary.json")
    results = run / "eval" / "results.jsonl"
    results.write_text(results.read_text().replace('"success"', '"crash"', 1))
    with pytest.raises(AvoidError, match=r"eval/results.jsonl: does not match its sha256 in .*summary.json"):
        load_summary(run / "eval" / "summary.json")
    frames = run / "clips" / "frames.npy"
    frames.write_bytes(frames.read_bytes()[:-100])  # truncated
    r = runner.invoke(app, ["train", *s, "--no-progress"])
    assert r.exit_code == 1 and "clips/frames.npy: does not match its sha256 in" in r.output and "Traceback" not in r.output


def test_pipeline_and_dagger_on_a_tiny_config(tmp_path):
    # The whole quick pipeline (bc, noise, one DAgger round), shrunk to seconds.
    from avoidcli.experiments import pipeline

    cfg = tiny_config(tmp_path, *TINY_TRAIN, "record.episodes=3", "dagger.rounds=1", "dagger.episodes=2",
                      "dagger.epochs=1", "gen_world.test_count=2", "train.keep_checkpoints=true")
    report = pipeline.run(cfg, progress=False, log=lambda m: None)
    names = [r["variant"] for r in report["rows"]]
    assert names == ["bc", "noise", "dagger1", "baseline: straight", "baseline: scripted"]
    for r in report["rows"][:3]:
        assert r["unseen"]["worlds"] == 2 and 0 <= r["unseen"]["success_rate"] <= 1 and r["test_acc"] is not None
    run = tmp_path / "run"
    assert (run / "report.md").is_file() and (run / "dagger1" / "train" / "checkpoint.pt").is_file()
    ep = load_episode(run / "dagger1" / "demos" / "episode_00000.npz")
    assert ep["meta"]["pilot"] == "network"
    meta = json.loads((run / "dagger1" / "clips" / "meta.json").read_text())
    assert len(meta["sources"]) == 2  # the noise demos and the round's demos, aggregated
    ck = load_checkpoint(run / "dagger1" / "train" / "checkpoint.pt")
    assert ck["config"]["train"]["init_from"].endswith("noise/train/checkpoint.pt")  # warm-started
    assert report["rows"][0]["stages_s"].keys() == {"record", "preprocess", "train", "eval"}
    # each baseline flew each world once, for all three variants' evals
    assert len(list((run / "baselines").glob("*.json"))) == 2 * len(report["worlds"])

    # The studies of docs/RESULTS.md on this run, then the report itself
    from avoidcli.experiments import results, studies

    cfg.study.worlds_per_point, cfg.study.densities = 1, (1.0, 2.0)
    dens = studies.run(cfg, "density", run, progress=False, log=lambda m: None)
    assert {(r["density"], r["policy"]) for r in dens["rows"]} == {(d, p) for d in (1.0, 2.0) for p in ("network", "straight", "scripted")}
    kept = sorted((run / "bc" / "train" / "checkpoints").glob("step_*.pt"))
    assert kept and kept[-1].read_bytes() == (run / "bc" / "train" / "checkpoint.pt").read_bytes()
    cks = studies.run(cfg, "checkpoints", run, progress=False, log=lambda m: None)
    assert [r["checkpoint"] for r in cks["rows"]] == [p.name for p in kept]
    split = studies.run(cfg, "split", run, progress=False, log=lambda m: None)
    by = {r["split"]: r for r in split["rows"]}
    assert by["episode"]["test_overlapping_train"] == 0.0 < by["clip"]["test_overlapping_train"]
    cfg.study.model_kinds, cfg.study.model_epochs, cfg.study.data_minutes = ("mlp_frame", "cnn_gru"), 1, (0.1,)
    mods = studies.run(cfg, "models", run, progress=False, log=lambda m: None)
    assert [(r["kind"], r["data"]) for r in mods["rows"]] == [(k, d) for d in ("bc", "dagger1") for k in ("mlp_frame", "cnn_gru")]
    assert load_checkpoint(run / "studies" / "models" / "bc" / "cnn_gru" / "train" / "checkpoint.pt")["model_config"]["kind"] == "cnn_gru"
    data = studies.run(cfg, "data", run, progress=False, log=lambda m: None)
    assert data["rows"][0]["episodes"] == 2 and 0 <= data["rows"][0]["test_acc"] <= 1
    for name in ("density", "checkpoints", "split", "models", "data"):
        assert (run / "studies" / name / "study.png").stat().st_size > 1000
    doc = results.write(run, tmp_path / "docs" / "RESULTS.md", ship_to=tmp_path / "models" / "shipped.pt")
    text = doc.read_text()
    assert "## 4. Harder than the paper: obstacle density" in text and "_Not run yet._" in text  # appearance was not run
    assert (tmp_path / "docs" / "images" / "results" / "study_split.png").is_file()
    shipped = load_checkpoint(tmp_path / "models" / "shipped.pt")
    assert "optimizer_state" not in shipped and shipped["model_state"].keys() == ck["model_state"].keys()
    assert_report_sentences_follow_the_files(run, tmp_path, text)


def assert_report_sentences_follow_the_files(run, tmp_path, text):
    """The results report's words come from the run's files: change the numbers, the words follow."""
    import re

    import yaml

    from avoidcli.experiments import results
    from avoidcli.util.provenance import describe_machine, machine_info

    assert f"Machine (from `report.json`): {describe_machine(machine_info())}." in text
    assert "training density: 2 per 100 m²" in text and "at 15 fps" in text
    split = json.loads((run / "studies" / "split" / "study.json").read_text())
    m = re.search(r"The split by clip reads ([+-]\d+\.\d) points", text)
    by = {r["split"]: r for r in split["rows"]}
    assert m and float(m.group(1)) == round(100 * (by["clip"]["test_acc"] - by["episode"]["test_acc"]), 1)

    def regenerate(**edits) -> str:
        for name, edit in edits.items():
            path = {"report": run / "report.json", "split": run / "studies" / "split" / "study.json"}.get(name)
            if path:
                d = json.loads(path.read_text())
                edit(d)
                path.write_text(json.dumps(d))
            else:  # the run's resolved config
                d = yaml.safe_load((run / "config.yaml").read_text())
                edit(d)
                (run / "config.yaml").write_text(yaml.safe_dump(d))
        return results.write(run, tmp_path / "docs" / "RESULTS.md", ship_to=tmp_path / "models" / "shipped.pt").read_text()

    def set_split(episode_acc, clip_acc, n=1000):
        def edit(d):
            for r in d["rows"]:
                r["test_acc"], r["test_clips"] = (episode_acc if r["split"] == "episode" else clip_acc), n
        return edit

    def machine(d):
        d["machine"] = {"cpu": "Test CPU 9000", "cores": 64, "gpu": "Test GPU", "torch": "9.9", "python": "3.99"}

    def config(d):
        d["gen_world"]["train"]["obstacle_density"], d["sim"]["control_hz"] = 3.5, 30
        d["preprocess"]["clip_length"] = 8
    text = regenerate(split=set_split(0.50, 0.90), report=machine, config=config)
    assert "The split by clip reads +40.0 points" in text and "outside that spread" in text and "overstates" in text
    assert "Test CPU 9000, 64 CPU cores, GPU Test GPU, torch 9.9" in text and "on 64 cores | not on 2 cores" in text
    assert "training density: 3.5 per 100 m²" in text and "at 30 fps" in text
    text = regenerate(split=set_split(0.80, 0.81))
    assert "The split by clip reads +1.0 points" in text and "The gap is inside that spread" in text
    text = regenerate(split=set_split(0.90, 0.60))
    assert "The split by clip reads -30.0 points" in text and "reads lower, outside that spread" in text
    assert "stays small here because" not in text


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


def test_dagger_episodes_follow_the_checkpoints_weights_not_its_bytes(data, tmp_path):
    # A checkpoint holds wall-clock metrics and paths besides its weights: the same weights in
    # another file, at another path, must leave a DAgger episode's spec (and so its file and
    # the reuse of finished episodes) unchanged
    import copy

    from avoidcli.util.fileio import torch_bytes

    cfg, tmp = data
    c = copy.deepcopy(cfg)
    c.record.pilot, c.record.checkpoint = "network", str(tmp / "train" / "checkpoint.pt")
    before = record.episode_specs(c, tmp / "worlds", None)[0].sha256()
    state = torch.load(tmp / "train" / "checkpoint.pt", weights_only=False)
    assert torch_bytes(state) == (tmp / "train" / "checkpoint.pt").read_bytes()  # equal contents, equal bytes
    state["metrics"]["test/acc"] += 0.5  # not the weights
    ck = tmp_path / "elsewhere" / "checkpoint.pt"
    ck.parent.mkdir()
    ck.write_bytes(torch_bytes(state))
    c.record.checkpoint = str(ck)
    assert ck.read_bytes() != (tmp / "train" / "checkpoint.pt").read_bytes()
    assert record.episode_specs(c, tmp / "worlds", None)[0].sha256() == before
    next(iter(state["model_state"].values())).add_(1.0)  # other weights (with their digest): another spec
    state["weights_sha256"] = weights_digest(state["model_state"])
    torch.save(state, ck)
    assert record.episode_specs(c, tmp / "worlds", None)[0].sha256() != before


def test_training_reads_frames_through_the_memory_map_and_exact_statistics(data):
    # paper-scale memory stays flat: frames are gathered from frames.npy's map per batch, never
    # loaded whole, and the normalisation statistics are exact integer sums over chunks
    cfg, tmp = data
    d = ClipData(tmp / "clips")
    b = Batches(d, 0, 8, True)
    assert isinstance(b.frames, np.memmap)
    idx = np.unique(d.windows(d.clips("train")))
    x = np.asarray(d.frames[idx], dtype=np.float64)
    mean, std = train.frame_statistics(d.frames, idx)
    assert abs(mean - x.mean()) < 1e-9 and abs(std - x.std() - 1e-6) < 1e-6
    assert train.frame_statistics(d.frames, idx, chunk=7) == (mean, std)  # whatever the chunking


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
