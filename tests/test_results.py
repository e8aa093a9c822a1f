"""experiments/results.py: docs/RESULTS.md from a tiny run's files, with sentences that follow its numbers."""

import json
import shutil

from avoidcli.experiments import results, studies
from avoidcli.formats.checkpoint import load_checkpoint


def test_the_report_and_the_shipped_checkpoint(tiny_pipeline, tmp_path):
    cfg, shared, _ = tiny_pipeline
    run = tmp_path / "run"  # a copy: this test edits the run's files
    shutil.copytree(shared, run)
    if not (run / "studies" / "split" / "study.json").is_file():
        studies.run(cfg, "split", run, progress=False, log=lambda m: None)
    doc = results.write(run, tmp_path / "docs" / "RESULTS.md", ship_to=tmp_path / "models" / "shipped.pt")
    text = doc.read_text()
    assert "## 4. Harder than the paper: obstacle density" in text and "_Not run yet._" in text  # appearance was not run
    assert (tmp_path / "docs" / "images" / "results" / "study_split.png").is_file()
    # the report writes nothing but itself and its pictures: shipping is avoid ship's alone
    assert not (tmp_path / "models").exists() and "does not hold it yet" in text
    final_ck = run / "dagger1" / "train" / "checkpoint.pt"
    assert f"`avoid ship {final_ck} --to {tmp_path / 'models' / 'shipped.pt'}`" in text
    results.ship_checkpoint(final_ck, tmp_path / "models" / "shipped.pt")
    text = results.write(run, tmp_path / "docs" / "RESULTS.md", ship_to=tmp_path / "models" / "shipped.pt").read_text()
    assert f"`{tmp_path / 'models' / 'shipped.pt'}` is it (sha256 " in text
    assert "<!-- avoid:provenance run=" in text.splitlines()[0] and "this report was written at commit " in text
    shipped = load_checkpoint(tmp_path / "models" / "shipped.pt")  # checked against models/manifest.json beside it
    ck = load_checkpoint(run / "dagger1" / "train" / "checkpoint.pt")
    assert "optimizer_state" not in shipped and shipped["model_state"].keys() == ck["model_state"].keys()
    assert json.loads((tmp_path / "models" / "manifest.json").read_text())["files"].keys() == {"shipped.pt"}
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


def test_the_ablation_block_is_rewritten_on_its_own_inside_the_robustness_block(tmp_path):
    from avoidcli.experiments import results

    table = tmp_path / "ABLATION.md"
    table.write_text("| lever | x |\n|---|---|\n| a | 1/2 |\n")
    readme = tmp_path / "README.md"
    readme.write_text("<!-- robustness:begin -->\nsuite\n<!-- ablation:begin -->\nold\n<!-- ablation:end -->\n"
                      "<!-- robustness:end -->\nafter\n")
    results.write_block(readme, results.ablation_block(table), "ablation")
    out = readme.read_text()
    assert "old" not in out and "| a | 1/2 |" in out and out.startswith("<!-- robustness:begin -->\nsuite\n")
    assert out.endswith("<!-- ablation:end -->\n<!-- robustness:end -->\nafter\n")
    results.write_block(readme, results.ablation_block(table), "ablation")
    assert readme.read_text() == out  # the same table, the same file
