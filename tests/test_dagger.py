"""DAgger: the network flies, the scripted pilot labels; episode specs follow the checkpoint's weights."""

import copy

import pytest
import torch
from conftest import TINY_TRAIN, tiny_config

from avoidcli.errors import AvoidError
from avoidcli.formats.episode import load_episode
from avoidcli.learn.policies import NetworkPolicy
from avoidcli.sim.observation import ClipBuffer
from avoidcli.stages import record
from avoidcli.stages.train import weights_digest


def test_dagger_record_labels_what_the_network_flies(data, tmp_path):
    cfg, tmp = data
    c = tiny_config(
        tmp_path,
        *TINY_TRAIN,
        "record.pilot=network",
        f"record.checkpoint={tmp / 'train' / 'checkpoint.pt'}",
        "record.beta=0.0",
        "record.episodes=2",
    )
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


def test_dagger_episodes_follow_the_checkpoints_weights_not_its_bytes(data, tmp_path):
    # A checkpoint holds wall-clock metrics and paths besides its weights: the same weights in
    # another file, at another path, must leave a DAgger episode's spec (and so its file and
    # the reuse of finished episodes) unchanged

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


@pytest.mark.e2e  # three trained rounds (~7 s): make test-e2e
def test_dagger_keeps_the_best_round_on_validation_worlds_and_stops_on_patience(data, tmp_path, monkeypatch):
    from avoidcli.stages import dagger

    cfg, tmp = data
    c = tiny_config(
        tmp_path,
        *TINY_TRAIN,
        "dagger.rounds=3",
        "dagger.episodes=1",
        "dagger.epochs=1",
        "dagger.validation_worlds=2",
        "dagger.validation_seed=77",
        "dagger.patience=1",
    )
    # validation scores by round, as if measured: round 1 improves on the start, round 2 does not
    scores = iter([(0.0, 0.3), (0.5, 0.6), (0.5, 0.5), (1.0, 1.0)])
    monkeypatch.setattr(dagger, "validation_score", lambda summary: next(scores))
    res = dagger.run(
        c,
        tmp / "worlds",
        [tmp / "demos"],
        tmp / "train" / "checkpoint.pt",
        tmp_path / "out",
        evaluate_rounds=False,
        progress=False,
    )
    assert [r["round"] for r in res] == [1, 2]  # round 2 was no better: patience 1 ends the rounds
    assert [r["best_round"] for r in res] == [1, 1]
    # the starting network's score comes with round 1 (the pipeline's noise row shows it), and only there
    assert res[0]["start_validation"]["success_rate"] == 0.0 and "start_validation" not in res[1]
    assert res[0]["start_validation"]["group"]["worlds"] == 2
    names = sorted(p.name for p in (tmp_path / "out" / "validation_worlds").glob("*.yaml"))
    assert names == ["validation_000.yaml", "validation_001.yaml"]
    for r in (0, 1, 2):  # the start and each round flew the validation worlds, never the test worlds
        summary = (tmp_path / "out" / f"dagger{r}" / "validation" / "summary.json").read_text()
        assert "validation_000" in summary and "test_s0" not in summary


@pytest.mark.e2e  # members trained per round (~7 s): make test-e2e
def test_ensemble_dagger_trains_members_and_gives_the_teacher_the_ticks_they_disagree_on(data, tmp_path):
    import json

    import numpy as np

    from avoidcli.learn.policies import EnsemblePolicy
    from avoidcli.stages import dagger

    cfg, tmp = data
    args = (*TINY_TRAIN, "dagger.rounds=2", "dagger.episodes=1", "dagger.epochs=1", "dagger.beta=0.0")
    c = tiny_config(tmp_path, *args, "dagger.members=2", "dagger.gate_std=0.01")
    start = tmp / "train" / "checkpoint.pt"
    res = dagger.run(c, tmp / "worlds", [tmp / "demos"], start, tmp_path / "out", evaluate_rounds=False, progress=False)
    d1, d2 = tmp_path / "out" / "dagger1", tmp_path / "out" / "dagger2"
    assert res[0]["ensemble"] == str(d1 / "ensemble.json") and (d1 / "train-m1" / "checkpoint.pt").is_file()
    ensemble = EnsemblePolicy(d1 / "ensemble.json")
    assert [m.path for m in ensemble.members] == [
        str(d1 / "train" / "checkpoint.pt"),
        str(d1 / "train-m1" / "checkpoint.pt"),
    ]
    assert ensemble.members[0].weights_sha256 != ensemble.members[1].weights_sha256  # another seed, other weights
    # round 1 flew the start's one network (beta 0: the network every tick); round 2 the ensemble, gated
    manifest2 = json.loads((d2 / "demos" / "manifest.json").read_text())
    assert manifest2["config"]["record"]["gate_std"] == 0.01
    assert manifest2["config"]["record"]["checkpoint"].endswith("ensemble.json")
    gated = 0
    for i in range(1):
        ep1, ep2 = (load_episode(d / "demos" / f"episode_{i:05d}.npz") for d in (d1, d2))
        assert ep1["controller"].all()  # the network flew every tick of round 1
        clips, buf = [], ClipBuffer(ensemble.clip_length, ensemble.image_size)
        clips = np.stack([buf.push(f) for f in ep2["frames"]])
        teacher = ensemble.disagreement(clips) > 0.01  # the ticks the gate hands the scripted pilot
        assert (ep2["controller"] == 0).tolist() == teacher.tolist()
        gated += int(teacher.sum())
    assert gated > 0
    # the gate needs an ensemble's disagreement: one network is refused in a line that says so
    one = tiny_config(tmp_path, "record.pilot=network", f"record.checkpoint={start}", "record.gate_std=0.1")
    with pytest.raises(AvoidError, match="record.gate_std"):
        record.run(one, tmp / "worlds", tmp_path / "one", progress=False)
