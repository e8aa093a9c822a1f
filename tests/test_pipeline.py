"""The five stages through the CLI, and avoid pipeline with its studies and results report on a tiny config."""

import json

import pytest
from conftest import TINY_TRAIN, set_args
from typer.testing import CliRunner

from avoidcli.cli import app
from avoidcli.errors import AvoidError
from avoidcli.formats.checkpoint import load_checkpoint
from avoidcli.formats.episode import load_episode

runner = CliRunner()


def test_all_five_stages_end_to_end_through_the_cli(tmp_path):
    s = set_args(
        [
            f"run_dir={tmp_path / 'run'}",
            "gen_world.train_count=1",
            "gen_world.test_count=2",
            "gen_world.train.length_m=20",
            "gen_world.test.length_m=30",
            "sim.camera.width=32",
            "sim.camera.height=32",
            "record.episodes=3",
            "preprocess.clip_length=4",
            "preprocess.image_size=[16,16]",
            *TINY_TRAIN,
        ]
    )
    for cmd in ("gen-world", "record", "preprocess", "train", "eval"):
        r = runner.invoke(app, [cmd, *s, "--no-progress"])
        assert r.exit_code == 0, (cmd, r.output)
    assert "network" in r.output and "scripted" in r.output and "straight" in r.output
    summary = json.loads((tmp_path / "run" / "eval" / "summary.json").read_text())
    assert summary["format"] == "avoid.eval" and set(summary["policies"]) == {"network", "straight", "scripted"}
    # Every stage's manifest lists the content hash of what it wrote; readers check them
    from avoidcli.formats.eval_summary import load_summary

    run = tmp_path / "run"
    assert set(summary["files"]) >= {"results.jsonl", "trajectories.npz", "trajectories.png", "config.yaml"}
    assert set(json.loads((run / "clips" / "meta.json").read_text())["files"]) == {
        "frames.npy",
        "index.npz",
        "config.yaml",
    }
    load_summary(run / "eval" / "summary.json")
    results = run / "eval" / "results.jsonl"
    results.write_text(results.read_text().replace('"success"', '"crash"', 1))
    with pytest.raises(AvoidError, match=r"eval/results.jsonl: does not match its sha256 in .*summary.json"):
        load_summary(run / "eval" / "summary.json")
    frames = run / "clips" / "frames.npy"
    frames.write_bytes(frames.read_bytes()[:-100])  # truncated
    r = runner.invoke(app, ["train", *s, "--no-progress"])
    assert (
        r.exit_code == 1
        and "clips/frames.npy: does not match its sha256 in" in r.output
        and "Traceback" not in r.output
    )


def test_pipeline_and_dagger_on_a_tiny_config(tiny_pipeline):
    # The whole quick pipeline (bc, noise, one DAgger round), shrunk to seconds.
    cfg, run, report = tiny_pipeline
    names = [r["variant"] for r in report["rows"]]
    assert names == ["bc", "noise", "dagger1", "baseline: straight", "baseline: scripted"]
    for r in report["rows"][:3]:
        # each row is its variant's own eval: the unseen worlds' flights and the offline accuracy of its files
        flights = [
            json.loads(line) for line in (run / r["variant"] / "eval" / "results.jsonl").read_text().splitlines()
        ]
        unseen = [f for f in flights if f["policy"] == "network" and not f["canonical"]]
        assert r["unseen"]["worlds"] == len(unseen) == 2
        assert r["unseen"]["successes"] == sum(f["success"] for f in unseen)
        assert r["unseen"]["success_rate"] == r["unseen"]["successes"] / 2
        summary = json.loads((run / r["variant"] / "eval" / "summary.json").read_text())
        assert r["test_acc"] == summary["offline"]["test"]["accuracy"] and r["test_acc"] is not None
    assert report["code"]["commit"] and isinstance(report["code"]["dirty"], bool)  # what made it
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


@pytest.mark.e2e  # a real-time human pipeline (~5 s): make test-e2e
def test_the_human_pipeline_learns_only_from_what_the_stand_in_flew_in_real_time(tmp_path):
    # pipeline.labeller=human: bc, noise and the HG-DAgger rounds all come from keystroke files
    # the stand-in flew (marked synthetic), replayed by record; the report gives their attention cost
    from conftest import tiny_config

    from avoidcli.experiments import pipeline
    from avoidcli.formats.episode import read_manifest
    from avoidcli.formats.keys import load_keys

    cfg = tiny_config(
        tmp_path,
        *TINY_TRAIN,
        "record.episodes=3",
        "dagger.rounds=1",
        "dagger.episodes=2",
        "dagger.epochs=1",
        "pipeline.labeller=human",
        "preprocess.label_lag_ms=267",
    )
    report = pipeline.run(cfg, progress=False, log=lambda m: None)
    run = tmp_path / "run"
    for variant in ("bc", "noise", "dagger1"):
        demos = read_manifest(run / variant / "demos")
        assert demos["pilot"] == "keys" and all(e["synthetic"] for e in demos["episodes"])
        keys = [load_keys(f) for f in sorted((run / variant / "keys").glob("*.keys"))]
        assert len(keys) == len(demos["episodes"]) and all(k.start is not None for k in keys)
    assert all(load_keys(f).checkpoint_sha256 for f in (run / "dagger1" / "keys").glob("*.keys"))
    assert any(load_keys(f).noise for f in (run / "noise" / "keys").glob("*.keys"))
    rows = {r["variant"]: r for r in report["rows"]}
    assert {"bc", "noise", "dagger1"} <= {v for v, r in rows.items() if "attention" in r}
    att = rows["dagger1"]["attention"]
    assert att["flights"] == 2 and 0 <= att["person_ticks"] <= att["ticks"] and att["minutes_watched"] > 0
    assert "| dagger1 | 2 |" in (run / "report.md").read_text()
