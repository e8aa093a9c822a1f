"""tools/results_page.py: docs/RESULTS.md from a tiny run's files, with sentences that follow its numbers."""

import json
import shutil

from avoidcli.experiments import studies
from avoidcli.formats import shipping
from avoidcli.formats.checkpoint import load_checkpoint
from tools import blocks
from tools import results_page as results


def test_the_report_and_the_shipped_checkpoint(tiny_pipeline, tmp_path, monkeypatch):
    cfg, shared, _ = tiny_pipeline
    monkeypatch.chdir(tmp_path)  # the page's lead reads runs/...: not this checkout's
    run = tmp_path / "run"  # a copy: this test edits the run's files
    shutil.copytree(shared, run)
    if not (run / "studies" / "split" / "study.json").is_file():
        studies.run(cfg, "split", run, progress=False, log=lambda m: None)
    doc = results.write(run, tmp_path / "docs" / "RESULTS.md", ship_to=tmp_path / "models" / "shipped.pt")
    text = doc.read_text()
    assert (
        "## 4. Harder than the paper: obstacle density" in text and "_Not run yet._" in text
    )  # appearance was not run
    assert (tmp_path / "docs" / "images" / "results" / "study_split.png").is_file()
    # each study's section names the commit and the machine that ran that study, from its study.json
    from avoidcli.learn.hardware import machine_info
    from avoidcli.util.provenance import describe_code
    from tools.docblocks import describe_machine

    split = json.loads((run / "studies" / "split" / "study.json").read_text())
    assert split["machine"]["cpu_id"] == machine_info()["cpu_id"]
    file = run / "studies" / "split" / "study.json"
    assert f"`{file}`; {describe_code(split['code'])}; machine: {describe_machine(split['machine'])})" in text
    # the report writes nothing but itself and its pictures: shipping is avoid ship's alone
    assert not (tmp_path / "models").exists() and "does not hold it yet" in text
    final_ck = run / "dagger1" / "train" / "checkpoint.pt"
    assert f"`avoid ship {final_ck} --to {tmp_path / 'models' / 'shipped.pt'}`" in text
    shipping.ship_checkpoint(final_ck, tmp_path / "models" / "shipped.pt")
    text = results.write(run, tmp_path / "docs" / "RESULTS.md", ship_to=tmp_path / "models" / "shipped.pt").read_text()
    assert f"`{tmp_path / 'models' / 'shipped.pt'}` is it (sha256 " in text
    # the page is one generated block, its provenance first inside it
    assert text.splitlines()[0] == "<!-- results-page:begin -->" and text.rstrip().endswith("<!-- results-page:end -->")
    assert "<!-- avoid:provenance run=" in text.splitlines()[1] and "this report was written at commit " in text
    shipped = load_checkpoint(tmp_path / "models" / "shipped.pt")  # checked against models/manifest.json beside it
    ck = load_checkpoint(run / "dagger1" / "train" / "checkpoint.pt")
    assert "optimizer_state" not in shipped and shipped["model_state"].keys() == ck["model_state"].keys()
    assert json.loads((tmp_path / "models" / "manifest.json").read_text())["files"].keys() == {"shipped.pt"}
    assert_report_sentences_follow_the_files(run, tmp_path, text)


def test_the_results_page_leads_with_each_part_from_its_own_run_or_the_command_that_makes_it(
    tiny_pipeline, tmp_path, monkeypatch
):
    """The lead (tools/results_lead.py): the paper against avoid at both scales from each run's report, the
    parts whose runs are not here named by their command; the row-inputs line names each part's run."""
    from tools import results_page as results
    from tools import timings

    _, shared, _ = tiny_pipeline
    monkeypatch.chdir(tmp_path)  # the lead reads runs/... where the page is written from
    shutil.copytree(shared, tmp_path / "runs" / "quick")  # a whole pipeline run, as make demo leaves one
    text = results.write(shared, tmp_path / "docs" / "RESULTS.md", ship_to=tmp_path / "models" / "p.pt").read_text()
    lead = text[text.index("## At a glance") : text.index("## 1. ")]
    assert "### The paper against avoid, at the quick scale\n\nFrom `make demo`:" in lead
    assert lead.count("| offline train accuracy | 96% |") == 2  # both scales, beside the paper's figure
    for command in ("make suite-models", "make human", "make realism"):
        assert f"Not run on this disk: `{command}` makes it" in lead
    code = json.loads((shared / "report.json").read_text())["code"]
    rows = timings.parse_row_inputs(text.splitlines()[:3])
    assert rows == [(code["commit"][:12], ("configs/quick.yaml", "configs/demo.yaml"))]
    # a suite part's run (suite.json, avoid.suite-report) names its commit in the line too
    from avoidcli.formats.suite_report import SUITE_REPORT_FORMAT, SUITE_REPORT_VERSION
    from tools.results_lead import lead_row_inputs

    suite = tmp_path / "runs" / "suite" / "models-test"
    suite.mkdir(parents=True)
    header = {"format": SUITE_REPORT_FORMAT, "version": SUITE_REPORT_VERSION}
    (suite / "suite.json").write_text(json.dumps({**header, "code": {"commit": "5" * 40, "dirty": False}}))
    rows = timings.parse_row_inputs([lead_row_inputs()])
    assert [r[0] for r in rows] == [code["commit"][:12], "5" * 12] and "suites" in rows[1][1]


def assert_report_sentences_follow_the_files(run, tmp_path, text):
    """The results report's words come from the run's files: change the numbers, the words follow."""
    import re

    import yaml

    from avoidcli.learn.hardware import machine_info
    from tools import results_page as results
    from tools.docblocks import describe_machine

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
        return results.write(
            run, tmp_path / "docs" / "RESULTS.md", ship_to=tmp_path / "models" / "shipped.pt"
        ).read_text()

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
    assert "Test CPU 9000, 64 CPU cores; GPU Test GPU; torch 9.9" in text and "on 64 cores | not on 2 cores" in text
    assert "training density: 3.5 per 100 m²" in text and "at 30 fps" in text
    text = regenerate(split=set_split(0.80, 0.81))
    assert "The split by clip reads +1.0 points" in text and "The gap is inside that spread" in text
    text = regenerate(split=set_split(0.90, 0.60))
    assert "The split by clip reads -30.0 points" in text and "reads lower, outside that spread" in text
    assert "stays small here because" not in text


def test_two_ablations_share_one_page_each_in_its_block(tmp_path):
    from avoidcli.experiments import ablation_table

    page = tmp_path / "ABLATION.md"
    quick, realism = (
        ablation_table.page_name("ablations/quick.yaml"),
        ablation_table.page_name("ablations/realism.yaml"),
    )
    assert (quick, realism) == ("ablation-page", "ablation-realism-page")
    wrap = lambda name, body: f"<!-- {name}:begin -->\n{body}\n<!-- {name}:end -->\n"  # noqa: E731
    ablation_table.write_page(page, wrap(quick, "| q | 1 |"), quick)
    ablation_table.write_page(page, wrap(realism, "| r | 1 |"), realism)
    ablation_table.write_page(page, wrap(quick, "| q | 2 |"), quick)  # in place, the other kept
    text = page.read_text()
    assert text.index("| q | 2 |") < text.index("| r | 1 |") and "| q | 1 |" not in text
    ablation_table.write_page(page, wrap(realism, "| r | 2 |"), realism)
    assert page.read_text() == text.replace("| r | 1 |", "| r | 2 |")


def test_the_machines_block_compares_two_runs_stage_by_stage(tiny_pipeline, tmp_path):
    """Issue 26: a run beside another made elsewhere (here a copy whose machine differs and whose first
    checkpoint was trained otherwise): each stage's artifacts, how many differ and the first difference,
    and the final networks' flights; the block written between its markers."""
    _, shared, _ = tiny_pipeline
    a, b = tmp_path / "a", tmp_path / "b"
    shutil.copytree(shared, a)
    shutil.copytree(shared, b)
    report = json.loads((b / "report.json").read_text())
    report["machine"] = {**report["machine"], "cpu": "Other CPU", "pins": {"ONEDNN_MAX_CPU_ISA": "SSE41"}}
    (b / "report.json").write_text(json.dumps(report))
    metrics = b / "bc" / "train" / "metrics.jsonl"
    metrics.write_text(metrics.read_text().replace('"train/loss": ', '"train/loss": 1', 1))
    doc = tmp_path / "README.md"
    doc.write_text("intro\n<!-- machines:begin -->\nold\n<!-- machines:end -->\nafter\n")
    block = blocks.machines_block(a, b, a / "dagger1" / "eval", b / "dagger1" / "eval")
    blocks.write_block(doc, block, "machines", allow_dirty=True)
    text = doc.read_text()
    assert text.startswith("intro\n<!-- machines:begin -->\n<!-- avoid:provenance run=") and text.endswith(
        "<!-- machines:end -->\nafter\n"
    )
    assert "Other CPU" in text and "ONEDNN_MAX_CPU_ISA=SSE41" in text
    rows = {line.split(" | ")[0].lstrip("| "): line for line in text.splitlines() if line.startswith("| ")}
    # the metrics file, and the train manifest that holds its hash
    assert rows["bc/train"].split(" | ")[2] == "2" and "`metrics.jsonl`" in rows["bc/train"]
    assert rows["bc/demos"].split(" | ")[2] == "0" and rows["worlds"].split(" | ")[2] == "0"
    final = report["final"]
    assert f"| A | {final['variant']} |" in text and f"| B | {final['variant']} |" in text


def test_the_suites_summary_pools_each_included_suite_and_names_the_families_below_the_bar(tmp_path):
    from avoidcli.formats.suite_report import SUITE_REPORT_FORMAT, SUITE_REPORT_VERSION
    from tools import blocks

    fam = "- {{name: {}, test: {{seed: {}, count: 2}}, validation: {{seed: {}, count: 1}}}}\n"
    (tmp_path / "a.yaml").write_text(
        "format: avoid.suite\nversion: 1\nname: a\nfamilies:\n" + fam.format("in_distribution", 1, 2)
    )
    (tmp_path / "b.yaml").write_text(
        "format: avoid.suite\nversion: 1\nname: b\nfamilies:\n" + fam.format("late", 3, 4) + fam.format("fast", 5, 6)
    )
    (tmp_path / "top.yaml").write_text("format: avoid.suite\nversion: 1\nname: top\ninclude: [a.yaml, b.yaml]\n")

    def group(k, n=20):
        return {"successes": k, "worlds": n, "success_rate": k / n}

    rows = {"in_distribution": (20, 20), "late": (17, 20), "fast": (16, 17)}  # net, scripted crossed of 20
    report = {
        "format": SUITE_REPORT_FORMAT,
        "version": SUITE_REPORT_VERSION,
        "suite": {"name": "top", "file": str(tmp_path / "top.yaml"), "sha256": "x"},
        "split": "test",
        "checkpoints": [{"label": "net", "path": "net.pt", "sha256": "y"}],
        "families": [
            {"name": n, "policies": {"net": group(k), "scripted": group(c), "straight": group(0)}}
            for n, (k, c) in rows.items()
        ],
    }
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "suite.json").write_text(json.dumps(report))
    block = blocks.suite_block(tmp_path / "out", "suites")
    net = next(line for line in block.splitlines() if line.startswith("| `net`"))
    # a: 20/20, at the bar; b: 33/40, 'fast' within 5 points of a teacher below 95% (80% against 85%),
    # 'late' 85% under a teacher at 100%: below it
    assert "| 20/20 (100%" in net and "| 1/1 |" in net and "33/40 (82%" in net and "1/2 (not: late)" in net
    assert blocks.meets_bar(group(18), group(20)) and not blocks.meets_bar(group(17), group(20))
    assert "; machine: not recorded)" in block  # a report from before suites kept their machine says so
    assert blocks.meets_bar(group(14), group(15)) and not blocks.meets_bar(group(13), group(15))


def test_a_report_block_names_the_pipelines_budget_and_whether_it_kept_within_it():
    from tools import blocks

    assert blocks.budget_lines({"elapsed_s": 290.0}, None) == []
    assert blocks.budget_lines({"elapsed_s": 290.0}, 5)[-1].endswith("4.8 min here; its budget is 5 min: within it.")
    assert blocks.budget_lines({"elapsed_s": 1560.0}, 25)[-1].endswith("26.0 min here; its budget is 25 min: over it.")
