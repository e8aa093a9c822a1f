"""The five stages through the CLI, and avoid pipeline with its studies and results report on a tiny config."""

import json

import pytest
from conftest import TINY_TRAIN, set_args, tiny_config
from typer.testing import CliRunner

from avoidcli.cli import app
from avoidcli.errors import AvoidError
from avoidcli.formats.checkpoint import load_checkpoint
from avoidcli.formats.episode import load_episode

runner = CliRunner()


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
