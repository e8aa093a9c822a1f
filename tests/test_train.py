"""avoid train on a tiny run: self-describing checkpoints, determinism, resume, class weights, memory-mapped batches."""

import json

import numpy as np
import pytest
import torch
from conftest import TINY_TRAIN, tiny_config

from avoidcli.errors import AvoidError
from avoidcli.formats.checkpoint import load_checkpoint
from avoidcli.formats.clips import ClipData
from avoidcli.learn import objective
from avoidcli.learn.batches import Batches
from avoidcli.learn.offline import offline_accuracy
from avoidcli.learn.policies import NetworkPolicy
from avoidcli.stages import train
from avoidcli.stages.train import weights_digest


def test_a_network_policy_leaves_the_process_as_it_was(data):
    """Building a NetworkPolicy (an SB3 script, a notebook) sets neither torch's threads nor malloc's
    settings: the stages set theirs (hardware.torch_threads, keep_freed_buffers) for their own work."""
    import subprocess
    import sys

    ck = data[1] / "train" / "checkpoint.pt"
    probe = (
        "import torch; torch.set_num_threads(3); from avoidcli.learn.policies import NetworkPolicy; "
        f"from avoidcli.learn import hardware; p = NetworkPolicy({str(ck)!r}); "
        "print(torch.get_num_threads(), hardware.buffers_kept())"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["3", "False"]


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
    lines = [json.loads(line) for line in (tmp / "train" / "metrics.jsonl").read_text().splitlines()]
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
    lines = [json.loads(line) for line in (tmp_path / "r" / "metrics.jsonl").read_text().splitlines()]
    assert lines[0]["step"] == 5  # the interrupted run's line, kept
    assert weights_digest(resumed["model_state"]) == weights_digest(full["model_state"])


def test_class_weights_option(data):
    from avoidcli.stages.train import class_weights

    labels = np.array([0] * 10 + [1] * 10 + [2] * 80)
    w = class_weights(labels, "balanced")
    assert w[2] < w[0] and torch.isclose(w[0], w[1])
    assert class_weights(labels, "none") is None


def test_training_reads_frames_through_the_memory_map_and_exact_statistics(data):
    # paper-scale memory stays flat: frames are gathered from frames.npy's map per batch, never
    # loaded whole, and the normalisation statistics are exact integer sums over chunks
    cfg, tmp = data
    d = ClipData(tmp / "clips")
    b = Batches(d, seed=0, batch_size=8, flip=True)
    assert isinstance(b.frames, np.memmap)
    idx = np.unique(d.windows(d.clips("train")))
    x = np.asarray(d.frames[idx], dtype=np.float64)
    mean, std = objective.frame_statistics(d.frames, idx)
    assert abs(mean - x.mean()) < 1e-9 and abs(std - x.std() - 1e-6) < 1e-6
    assert objective.frame_statistics(d.frames, idx, chunk=7) == (mean, std)  # whatever the chunking


def test_depth_head_trains_on_the_renderers_depth_scan_and_flies_from_frames_alone(data, tmp_path):
    # episodes carry the renderer's depth scan; preprocess.depth_bins pools it into the clips
    # (format v2); train.depth_weight adds the auxiliary head; the checkpoint flies from frames alone
    from avoidcli.formats.episode import load_episode
    from avoidcli.learn.policies import NetworkPolicy
    from avoidcli.stages import preprocess

    cfg, tmp = data
    ep = load_episode(sorted((tmp / "demos").glob("episode_*.npz"))[0])
    scan = ep["depth_scan_m"]
    assert scan.shape == (len(ep["labels"]), cfg.sim.camera.width)
    assert (scan > 0).all() and (scan <= cfg.sim.camera.far_m * 1.001).all()
    assert ClipData(tmp / "clips").depth is None  # default: the clips of before, no depth
    dcfg = tiny_config(tmp_path, *TINY_TRAIN, "preprocess.depth_bins=8", "train.depth_weight=1.0")
    meta = preprocess.run(dcfg, [tmp / "demos"], tmp_path / "clips", progress=False)
    assert meta["version"] == 2 and meta["depth_bins"] == 8
    d = ClipData(tmp_path / "clips")
    assert d.depth.shape == (meta["frames"], 8)
    np.testing.assert_allclose(d.depth[: len(scan), 0], scan[:, :4].min(axis=1), rtol=1e-3)  # leftmost bin
    b = Batches(d, seed=0, batch_size=8, flip=True)
    x, y = b.batch(0)
    assert b.last_depth.shape == (len(y), 8)
    out = train.run(dcfg, tmp_path / "clips", tmp_path / "train", progress=False)
    lines = [json.loads(s) for s in (tmp_path / "train" / "metrics.jsonl").read_text().splitlines()]
    assert all("train/depth_loss" in m for m in lines)
    assert lines[-1]["train/depth_loss"] < lines[0]["train/depth_loss"]  # the head learns
    policy = NetworkPolicy(out["checkpoint"])
    assert policy.model.depth_head is not None

    off = offline_accuracy(out["checkpoint"], tmp_path / "clips", "cpu")  # scoring never reads the head
    assert 0 <= off["test"]["accuracy"] <= 1
    dagger_like = tiny_config(tmp_path, *TINY_TRAIN, "preprocess.depth_bins=8", f"train.init_from={out['checkpoint']}")
    with pytest.raises(AvoidError, match="checkpoint has a depth head of 8 bins, this training 0"):
        train.run(dagger_like, tmp_path / "clips", tmp_path / "train3", progress=False)
    assert policy.act(np.zeros((2, 4, 16, 16), np.uint8)).shape == (2,)
    # without depth targets the head cannot be trained: one line naming the folder and the fix
    with pytest.raises(AvoidError, match="preprocess.depth_bins"):
        train.run(dcfg, tmp / "clips", tmp_path / "train2", progress=False)


def test_heading_input_is_read_beside_the_clip_and_mirrored_with_it(data, tmp_path):
    # preprocess.heading keeps each frame's heading; model.heading_input feeds it to the hidden
    # layer; a flipped clip has its heading negated; the policy needs it and eval passes it
    from avoidcli.stages import eval as evaluate
    from avoidcli.stages import preprocess

    cfg, tmp = data
    hcfg = tiny_config(tmp_path, *TINY_TRAIN, "preprocess.heading=true", "model.heading_input=true")
    meta = preprocess.run(hcfg, [tmp / "demos"], tmp_path / "clips", progress=False)
    assert meta["version"] == 2 and meta["heading"] is True and "depth_bins" not in meta
    d = ClipData(tmp_path / "clips")
    first = sorted((tmp / "demos").glob("episode_*.npz"))[0]
    np.testing.assert_array_equal(d.heading[:5], np.load(first)["poses"][:5, 2])
    b = Batches(d, seed=0, batch_size=64, flip=True)
    x, y = b.batch(0)
    ends = np.random.default_rng([0, 0]).permutation(d.clips("train"))[:64]  # step 0's clips (Batches' order)
    raw = torch.from_numpy(d.heading[ends])
    flipped = (x != torch.from_numpy(np.asarray(d.frames[d.windows(ends)]))).flatten(1).any(1)
    assert torch.equal(b.last_heading[flipped], -raw[flipped]) and torch.equal(b.last_heading[~flipped], raw[~flipped])
    out = train.run(hcfg, tmp_path / "clips", tmp_path / "train", progress=False)
    policy = NetworkPolicy(out["checkpoint"])
    assert policy.heading_input
    clip = np.zeros((2, 4, 16, 16), np.uint8)
    with pytest.raises(AvoidError, match="reads the drone's heading"):
        policy.act(clip)
    assert policy.act(clip, np.array([0.5, -0.5], np.float32)).shape == (2,)
    summary = evaluate.run(
        hcfg,
        out["checkpoint"],
        tmp_path / "eval",
        clips_dir=tmp_path / "clips",
        world_sources=[str(tmp / "worlds")],
        progress=False,
    ).summary
    assert summary["policies"]["network"]["all"]["worlds"] == len(summary["worlds"]) >= 1
    # clips without headings cannot train it: one line with the fix
    with pytest.raises(AvoidError, match="preprocess.heading=true"):
        train.run(hcfg, tmp / "clips", tmp_path / "train2", progress=False)


def test_tensorboard_logs_every_metrics_line_under_namespaced_tags_and_changes_no_weight(data, tmp_path):
    import copy

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cfg, tmp = data
    c = copy.deepcopy(cfg)
    c.train.tensorboard = True
    train.run(c, tmp / "clips", tmp_path / "tb", progress=False)
    a = torch.load(tmp / "train" / "checkpoint.pt", weights_only=False)["model_state"]
    b = torch.load(tmp_path / "tb" / "checkpoint.pt", weights_only=False)["model_state"]
    assert weights_digest(a) == weights_digest(b)
    lines = [json.loads(line) for line in (tmp_path / "tb" / "metrics.jsonl").read_text().splitlines()]
    events = EventAccumulator(str(tmp_path / "tb" / "tensorboard"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"loss/train", "loss/test", "acc/train", "acc/test", "perf/clips_per_s", "progress/epoch"} <= tags
    for tag, key in (("acc/test", "test/acc"), ("loss/train", "train/loss")):
        logged = [(e.step, e.value) for e in events.Scalars(tag)]
        assert [s for s, _ in logged] == [m["step"] for m in lines]
        np.testing.assert_allclose([v for _, v in logged], [m[key] for m in lines], rtol=1e-6)
    # its wall-clock event files are not among the run's reproducible artifacts
    from avoidcli.experiments.manifest import artifacts

    assert not [p for p in artifacts(tmp_path / "tb") if "tensorboard" in p.parts]


def test_checkpoint_manifest_and_eval_say_where_and_in_what_precision_they_ran(data, tmp_path):
    """Issue 26: the resolved precision (train.precision), the CPU and the instruction sets the kernels
    used are recorded beside the weights, the train manifest and eval's summary."""
    from avoidcli.learn.hardware import cpu_identity, onednn_isa
    from avoidcli.stages import eval as evaluate

    cfg, tmp = data
    ck = load_checkpoint(tmp / "train" / "checkpoint.pt")
    compute = ck["compute"]
    assert compute["device"] == "cpu" and compute["precision"] == "fp32"  # the built-in train.precision
    assert compute["aten_isa"] == torch.backends.cpu.get_cpu_capability()
    assert compute["onednn_isa"] == onednn_isa() and compute["onednn_isa"] not in ("", "unknown")
    assert compute["cpu_model"] == cpu_identity()["model"] and compute["threads"] == 1  # TINY_TRAIN's train.threads
    manifest = json.loads((tmp / "train" / "manifest.json").read_text())
    assert manifest["compute"] == compute
    summary = evaluate.run(
        cfg, tmp / "train" / "checkpoint.pt", tmp_path / "eval", world_sources=[str(tmp / "worlds")], progress=False
    ).summary
    assert summary["compute"]["precision"] == "fp32" and summary["compute"]["onednn_isa"] == compute["onednn_isa"]


def test_cosine_schedule_runs_from_lr_to_zero_and_trains_other_weights_than_constant_lr(data, tmp_path):
    cfg, tmp = data
    at = objective.lr_schedule(0.001, "cosine", 100)
    assert (
        at(0) == pytest.approx(0.001) and at(50) == pytest.approx(0.0005) and at(100) == pytest.approx(0.0, abs=1e-12)
    )
    assert all(at(k) > at(k + 1) for k in range(100))
    assert objective.lr_schedule(0.001, "constant", 100) is None
    # the built-in default (the data fixture trained with it) against the paper's constant lr: other weights
    assert cfg.train.lr_schedule == "cosine"
    constant = cfg.__class__(
        **{**cfg.__dict__, "train": cfg.train.__class__(**{**cfg.train.__dict__, "lr_schedule": "constant"})}
    )
    train.run(constant, tmp / "clips", tmp_path / "constant", progress=False)
    a = load_checkpoint(tmp / "train" / "checkpoint.pt")["weights_sha256"]
    assert load_checkpoint(tmp_path / "constant" / "checkpoint.pt")["weights_sha256"] != a


def test_a_loss_gone_non_finite_stops_avoid_train_with_one_line_naming_the_step_and_the_fix(data, tmp_path):
    """An exploding lr makes the loss NaN: avoid train exits 1 with the step and the fix, no traceback, and
    writes no checkpoint past the last good one."""
    from typer.testing import CliRunner

    from avoidcli.cli import app

    cfg, tmp = data
    out = tmp_path / "t"
    args = ["train", "--config", str(tmp / "train" / "config.yaml"), "--clips", str(tmp / "clips"), "--out", str(out)]
    r = CliRunner().invoke(app, [*args, "--set", "train.lr=1e30", "--no-progress"])
    assert r.exit_code == 1, r.output
    assert "train: the loss is not finite at step" in r.output and "train.lr" in r.output
    assert "Traceback" not in r.output and not (out / "checkpoint.pt").exists()


def test_auto_precision_trains_bf16_on_a_cpu_only_where_amx_runs_it(monkeypatch):
    """'auto' on a CPU: bf16 with AMX; fp32 with AVX-512 BF16 alone (its conv3d weight gradients went NaN)."""
    from avoidcli.learn import hardware

    cpu = torch.device("cpu")
    for flags, want in ((" avx512f avx512_bf16 ", None), (" avx512_bf16 amx_bf16 amx_tile ", torch.bfloat16)):
        monkeypatch.setattr(hardware.Path, "read_text", lambda self, flags=flags: flags)
        assert hardware.autocast_dtype("auto", cpu) is want
        assert hardware.autocast_dtype("bf16", cpu) is torch.bfloat16 and hardware.autocast_dtype("fp32", cpu) is None


def test_offline_train_accuracy_from_a_seeded_sample_names_the_split_it_came_from(data):

    _, tmp = data
    whole = offline_accuracy(tmp / "train" / "checkpoint.pt", tmp / "clips", "cpu")
    n = whole["train"]["clips"]
    sampled = offline_accuracy(tmp / "train" / "checkpoint.pt", tmp / "clips", "cpu", train_sample=n // 2)
    assert "sampled_from" not in whole["train"] and sampled["train"]["clips"] == n // 2
    assert sampled["train"]["sampled_from"] == n and sampled["test"] == whole["test"]  # the test split stays whole
    again = offline_accuracy(tmp / "train" / "checkpoint.pt", tmp / "clips", "cpu", train_sample=n // 2)
    assert again == sampled
