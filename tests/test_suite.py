"""The robustness suite (stages/suite.py), crash forensics (stages/forensics.py), and the
appearance and density draws behind them (world format v2, gen-world, photometric augmentation)."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil

import numpy as np
import pytest
import torch
from conftest import REPO, tiny_config

from avoidcli import STRAIGHT
from avoidcli.config import ArenaConfig, Config, PhotometricConfig, SimConfig
from avoidcli.errors import AvoidError
from avoidcli.flights import forensics
from avoidcli.formats.forensics import share_summary
from avoidcli.formats.world import Obstacle, World, load_world, world_from_dict
from avoidcli.learn.batches import photometric_augment
from avoidcli.sim import worldgen
from avoidcli.sim.env import Flight
from avoidcli.sim.env import Pose as SimPose
from avoidcli.sim.lockstep import FlightRecord
from avoidcli.sim.render import Renderer
from avoidcli.stages import suite
from avoidcli.util.provenance import code_provenance, describe_code
from tools import docblocks


# ------------------------------------------------------------------ world format v2
def test_textures_and_light_make_a_version_2_world_that_reads_back_and_renders_differently():
    plain = load_world(REPO / "worlds" / "canonical_000.yaml")
    assert plain.to_dict()["version"] == 1  # no v2 field: the bytes earlier versions wrote
    styled = dataclasses.replace(
        plain,
        wall_texture="stripes",
        ground_texture="checker",
        light_direction=(1.0, -0.5, 0.8),
        obstacles=[dataclasses.replace(o, texture="noise") for o in plain.obstacles],
    )
    d = styled.to_dict()
    assert d["version"] == 2 and d["arena"]["wall_texture"] == "stripes" and d["obstacles"][0]["texture"] == "noise"
    back = world_from_dict(d, "styled")
    assert back.to_yaml() == styled.to_yaml() and back.sha256 != plain.sha256
    pose = SimPose(4.0, 0.0, 0.0)
    frames = []
    for w in (plain, dataclasses.replace(plain, light_direction=(1.0, -0.5, 0.8)), styled):
        r = Renderer(w, SimConfig())
        frames.append(r.render(pose))
        r.close()
    assert not np.array_equal(frames[0], frames[1]) and not np.array_equal(frames[1], frames[2])


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("texture", "tartan", "must be one of checker, stripes, noise"),
        ("light_direction", [0, 0, 0], "must be \\[x, y, z\\], not all 0"),
    ],
)
def test_a_bad_appearance_field_is_one_line_naming_it(field, value, message):
    d = load_world(REPO / "worlds" / "canonical_000.yaml").to_dict()
    if field == "texture":
        d["obstacles"][0]["texture"] = value
    else:
        d["arena"]["light_direction"] = value
    with pytest.raises(AvoidError, match=message):
        world_from_dict(d, "w.yaml")


# ---------------------------------------------------------------------- gen-world
def test_appearance_draws_keep_the_obstacles_and_stay_in_their_ranges():
    plain = ArenaConfig(length_m=40.0)
    styled = ArenaConfig(
        length_m=40.0,
        wall_grey=(0.3, 0.5),
        ground_grey=(0.6, 0.9),
        texture_prob=1.0,
        wall_texture_prob=1.0,
        light_random=True,
    )
    for i in range(5):
        a = worldgen.place_world(plain, "test", "w", 3, i, 0)
        b = worldgen.place_world(styled, "test", "w", 3, i, 0)
        assert [(o.x_m, o.y_m, o.shape) for o in a.obstacles] == [(o.x_m, o.y_m, o.shape) for o in b.obstacles]
        assert 0.3 <= b.wall_rgb[0] <= 0.5 and 0.6 <= b.ground_rgb[0] <= 0.9
        assert b.wall_texture and b.ground_texture and all(o.texture for o in b.obstacles)
        assert b.light_direction is not None and b.light_direction[2] > 0
        assert b.to_yaml() == worldgen.place_world(styled, "test", "w", 3, i, 0).to_yaml()  # same seed, same bytes
        assert "texture_prob" not in a.generator and b.generator["texture_prob"] == 1.0


def test_density_randomisation_draws_each_worlds_density_in_its_range():
    arena = ArenaConfig(length_m=60.0, obstacle_density=0.5, obstacle_density_max=4.0)
    counts = {len(worldgen.place_world(arena, "train", "w", 0, i, 0).obstacles) for i in range(8)}
    zone = (60.0 - 3.0 - 0.5 - 8.0) * 10.0 / 100.0
    assert len(counts) > 3 and min(counts) >= int(0.5 * zone) and max(counts) <= round(4.0 * zone)


# -------------------------------------------------------------------- photometric
def test_photometric_augmentation_is_one_draw_per_clip_and_deterministic():
    x = torch.full((6, 4, 8, 8), 100, dtype=torch.uint8)
    only_brightness = PhotometricConfig(
        prob=1.0, brightness=0.3, contrast=(1.0, 1.0), gamma=(1.0, 1.0), noise_std=0.0, blur_prob=0.0
    )
    y = photometric_augment(x, only_brightness, torch.Generator().manual_seed(0))
    assert all(len(torch.unique(y[i])) == 1 for i in range(6))  # every frame of a clip shifted alike
    assert len(torch.unique(y[:, 0, 0, 0])) > 1  # clips drawn apart
    again = photometric_augment(x, only_brightness, torch.Generator().manual_seed(0))
    assert torch.equal(y, again)
    off = photometric_augment(x, PhotometricConfig(prob=0.0), torch.Generator().manual_seed(0))
    assert torch.equal(off, x)


# ---------------------------------------------------------------------- forensics
def _straight_flight(world: World, sim: SimConfig) -> FlightRecord:
    """A 'network' that only flies straight, recorded the way eval records the network."""
    flight, rec = Flight(world, sim), FlightRecord(world, "network", False)
    rec.xy.append((flight.pose.x_m, flight.pose.y_m))
    rec.poses.append((flight.pose.x_m, flight.pose.y_m, 0.0))
    while flight.outcome == "flying":
        flight.step(STRAIGHT)
        rec.actions.append(STRAIGHT)
        i = flight.info()
        rec.xy.append((i["x_m"], i["y_m"]))
        rec.poses.append((i["x_m"], i["y_m"], i["heading_deg"]))
        rec.views.append(np.zeros((16, 16), np.uint8))
    rec.outcome = flight.outcome
    return rec


def test_forensics_of_a_late_crash_into_a_visible_obstacle():
    cfg = Config()
    world = World(
        "one_post",
        "test",
        40.0,
        10.0,
        2.0,
        0.0,
        0.0,
        37.0,
        [Obstacle("cylinder", 14.0, 0.0, 2.5, (0.2, 0.2, 0.2), radius_m=0.5)],
    )
    rec = _straight_flight(world, cfg.sim)
    assert rec.outcome == "crash"
    entry, rescues = forensics.analyse(rec, cfg)
    assert entry["hit"] == {"kind": "obstacle", "index": 0} and all(entry["in_view"]) and not entry["out_of_view"]
    assert len(entry["commands"]) == forensics.FRAMES == len(entry["teacher"])
    # far enough ahead the teacher swerves round it; two thirds of a metre before, nothing can
    assert entry["avoidable"]["20"] is True and entry["avoidable"]["5"] is False
    assert entry["disagreements"] > 0 and set(rescues) == set(forensics.KS)
    shares = share_summary([entry])
    assert shares["avoidable_share"] == {"5": 0.0, "10": shares["avoidable_share"]["10"], "20": 1.0}
    assert shares["out_of_view_share"] == 0.0
    img = forensics.picture(rec, entry, rescues)
    assert img.ndim == 3 and img.shape[1] > 400


def test_the_view_test_sees_ahead_and_not_behind_or_beside():
    cfg = Config()
    world = World(
        "w",
        "test",
        40.0,
        10.0,
        2.0,
        0.0,
        0.0,
        37.0,
        [Obstacle("cylinder", 10.0, 0.0, 2.5, (0.2, 0.2, 0.2), radius_m=0.3)],
    )
    assert forensics.in_camera_view(world, 0, (5.0, 0.0, 0.0), cfg)
    assert not forensics.in_camera_view(world, 0, (15.0, 0.0, 0.0), cfg)  # behind
    assert not forensics.in_camera_view(world, 0, (9.5, -3.0, 0.0), cfg)  # beside, outside the 90 degree view
    assert forensics.in_camera_view(world, 0, (9.5, -3.0, 80.0), cfg)  # turned towards it
    assert math.isclose(forensics.hit_object(world, 9.6, 0.0)[1], 0)
    assert forensics.hit_object(world, 5.0, 4.9) == ("wall", None)


def test_eval_writes_forensics_for_every_network_crash(tiny_pipeline):
    _, run, _ = tiny_pipeline
    ev = run / "bc" / "eval"
    summary = json.loads((ev / "summary.json").read_text())
    rows = [json.loads(line) for line in (ev / "results.jsonl").read_text().splitlines()]
    crashed = sorted(r["world"] for r in rows if r["policy"] == "network" and r["outcome"] == "crash")
    doc = json.loads((ev / "crashes" / "crashes.json").read_text())
    assert doc["format"] == "avoid.crashes" and sorted(c["world"] for c in doc["crashes"]) == crashed
    assert summary["forensics"]["crashes"] == len(crashed)
    assert all((ev / "crashes" / f"{w}.png").is_file() for w in crashed)


# -------------------------------------------------------------------------- suite
SUITE = """format: avoid.suite
version: 1
name: tiny
base: {length_m: 30.0, width_m: 8.0}
families:
- name: plain
  test: {seed: 11, count: 2}
  validation: {seed: 21, count: 1}
- name: light
  arena: {obstacle_grey: [0.5, 0.7], light_random: true}
  test: {seed: 12, count: 2}
  validation: {seed: 22, count: 1}
"""


def test_the_suite_gives_the_same_leaderboard_for_any_batch_or_worker_count_and_caches_worlds(data, tmp_path):
    _, trained = data
    (tmp_path / "tiny.yaml").write_text(SUITE)
    cfg = tiny_config(tmp_path, "eval.batch_size=1", "eval.threads=1")
    ck = trained / "train" / "checkpoint.pt"
    cache = tmp_path / "cache"
    a = suite.run(
        cfg,
        [("net", ck)],
        tmp_path / "tiny.yaml",
        tmp_path / "a",
        worlds_cache=cache,
        progress=False,
        log=lambda m: None,
    )
    made = {p.parent.name: p.stat().st_mtime_ns for p in cache.glob("*/recipe.json")}
    assert len(made) == 2
    cfg2 = tiny_config(tmp_path, "eval.batch_size=8", "eval.workers=2", "eval.threads=1")
    b = suite.run(
        cfg2,
        [("net", ck)],
        tmp_path / "tiny.yaml",
        tmp_path / "b",
        worlds_cache=cache,
        progress=False,
        log=lambda m: None,
    )
    assert {p.parent.name: p.stat().st_mtime_ns for p in cache.glob("*/recipe.json")} == made  # reused, not regenerated
    assert a["families"] == b["families"]
    names = [f["name"] for f in a["families"]]
    assert names == ["plain", "light", "all"] and a["families"][2]["worlds"] == 4
    assert all(f["policies"]["scripted"]["successes"] == f["worlds"] for f in a["families"])
    assert "| plain | 2 |" in (tmp_path / "a" / "suite.md").read_text()
    one = suite.run(
        cfg,
        [("net", ck)],
        tmp_path / "tiny.yaml",
        tmp_path / "c",
        families=["light"],
        worlds_cache=cache,
        progress=False,
        log=lambda m: None,
    )
    assert [f["name"] for f in one["families"]] == ["light"] and one["families"][0] == a["families"][1]


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda s: s.replace("seed: 21", "seed: 12"), "validation seed 12 is a test seed"),
        (lambda s: s.replace("name: light", "name: plain"), "must be unique"),
        (lambda s: s.replace("obstacle_grey", "obstacle_gray"), "did you mean 'families\\[1\\].arena.obstacle_grey'"),
        (
            lambda s: s.replace("count: 2}\n  validation: {seed: 21", "count: -1}\n  validation: {seed: 21"),
            "count >= 1",
        ),
        (lambda s: s.replace("version: 1", "version: 7"), "avoid.suite version 7 is not one this avoid reads"),
    ],
)
def test_a_bad_suite_file_is_one_line_naming_the_field(tmp_path, edit, message):
    p = tmp_path / "bad.yaml"
    p.write_text(edit(SUITE))
    with pytest.raises(AvoidError, match=message) as e:
        suite.load_suite(p)
    assert "\n" not in str(e.value) and str(p) in str(e.value)


def test_the_shipped_suite_loads_and_keeps_validation_apart_from_test():
    s = suite.load_suite(REPO / "suites" / "standard.yaml")
    names = [f.name for f in s.families]
    assert names[0] == "in_distribution" and s.families[0].seeds["test"][1] == 100
    for need in (
        "denser_1.5x",
        "denser_2x",
        "lighter_obstacles",
        "other_shades",
        "textured",
        "other_light",
        "cylinders_only",
        "boxes_only",
        "larger_obstacles",
        "narrower_corridor",
        "long_500m",
    ):
        assert need in names
    test_seeds = [f.seeds["test"][0] for f in s.families]
    assert not set(test_seeds) & {f.seeds["validation"][0] for f in s.families}


# ----------------------------------------------------------------------- ablation
def _ablation_file(tmp_path, runs_dir, levers: str, baseline: str = "base"):
    (tmp_path / "tiny_suite.yaml").write_text(SUITE)
    p = tmp_path / "ablation.yaml"
    p.write_text(
        f"format: avoid.ablation\nversion: 1\nconfig: {REPO / 'configs' / 'tiny.yaml'}\n"
        f"suite: {tmp_path / 'tiny_suite.yaml'}\nsplit: validation\nruns_dir: {runs_dir}\n"
        f"baseline: {baseline}\nlevers:\n{levers}"
    )
    return p


def test_the_ablation_table_comes_from_each_levers_run_and_its_validation_suite(tiny_pipeline, tmp_path):
    from avoidcli.experiments import ablation, ablation_file
    from avoidcli.util.stats import format_group

    _, run, _ = tiny_pipeline
    runs = tmp_path / "runs"
    runs.mkdir()
    # a finished run (a copy: the shared fixture stays as it is): its pipeline is not run again
    shutil.copytree(run, runs / "base")
    shutil.copytree(run, runs / "twin")
    p = _ablation_file(
        tmp_path,
        runs,
        "- {name: base, description: the tiny recipe, set: []}\n"
        "- {name: twin, description: the same run again, set: []}\n"
        "- {name: other, description: never run here, set: [train.epochs=2]}\n"
        "- {name: vote, description: base and twin as one, ensemble: [base, twin]}\n",
    )
    p.write_text(p.read_text() + "focus: [light]\n")  # the family the levers are about
    ab = ablation.load_ablation(p)
    for lever in ab.levers[:2]:  # as the ablation leaves a run it made: with the key it ran under
        (runs / lever.name / ablation_file.LEVER_KEY).write_text(
            json.dumps(ablation_file.lever_key(ablation.lever_config(ab, lever)))
        )
    result = ablation.run(
        p,
        tmp_path / "ABLATION.md",
        only=["base", "twin", "vote"],
        worlds_cache=tmp_path / "cache",
        progress=False,
        log=lambda m: None,
    )
    # "other" has no run: listed as such, never invented
    assert [r["name"] for r in result["rows"]] == ["base", "twin", "vote"]
    assert [r["name"] for r in result["not_run"]] == ["other"]
    # two copies of one network vote as that network
    assert result["rows"][2]["families"] == result["rows"][0]["families"] == result["rows"][1]["families"]
    assert json.loads((runs / "vote" / "ensemble.json").read_text())["format"] == "avoid.ensemble"
    row = result["rows"][0]
    suite_json = json.loads((runs / "base" / "suite-validation" / "suite.json").read_text())
    assert (
        suite_json["split"] == "validation" and row["families"]["all"] == suite_json["families"][-1]["policies"]["base"]
    )
    text = (tmp_path / "ABLATION.md").read_text()
    assert "| **base**: the tiny recipe |" in text and "baseline" in text
    # beside it, the table per family and the levers not run yet, linked from the table's page
    assert "[ablation-families.md](ablation-families.md)" in text
    per_family = (tmp_path / "ablation-families.md").read_text()
    assert "| base |" in per_family and "- **other**: never run here" in per_family
    # the focus family pooled in a column of its own, and each lever's crash forensics there
    light = next(f for f in suite_json["families"] if f["name"] == "light")
    assert row["forensics"] == {"light": light["forensics"].get("base")}
    assert "| against the baseline | light | against the baseline there | pipeline time |" in text
    # each pipeline's wall time and processor, from its report (a lever's cost beside its quality)
    report = json.loads((runs / "base" / "report.json").read_text())
    assert row["pipeline_s"] == report["elapsed_s"] > 0 and row["cpu_id"] == report["machine"]["cpu_id"]
    machine = report["machine"]
    assert row["kernels"] == machine["onednn_isa"]
    timing = f" {report['elapsed_s']:.0f} s (oneDNN {machine['onednn_isa']}) |"
    base_line = next(line for line in text.splitlines() if line.startswith("| **base**"))
    # the run column names the commit and the processor that scored the row; so does the families page
    assert f"({describe_code(report['code'])}, {machine['cpu_id']})" in base_line
    assert f"{describe_code(report['code'])}, {machine['cpu_id']} |" in per_family
    assert base_line.endswith(f"| baseline | {format_group(light['policies']['base'])} | baseline |" + timing)
    twin_line = next(line for line in text.splitlines() if line.startswith("| **twin**"))
    assert twin_line.endswith("| +0 points (inside the noise) |" + timing)
    vote_line = next(line for line in text.splitlines() if line.startswith("| **vote**"))
    assert vote_line.endswith("| - |")  # an ensemble has no pipeline of its own
    if light["forensics"].get("base"):
        assert "| base | light | " in per_family and "Crash forensics on the families" in per_family

    # the README's robustness block: the suite report and the ablation table, between their markers
    from avoidcli.errors import AvoidError
    from tools import blocks

    readme = tmp_path / "README.md"
    readme.write_text("# x\n\nbefore\n<!-- robustness:begin -->\nold words\n<!-- robustness:end -->\nafter\n")
    block = blocks.robustness_block(runs / "base" / "suite-validation", tmp_path / "ABLATION.md", readme)
    blocks.write_block(readme, block)
    out = readme.read_text()
    assert out.startswith("# x\n\nbefore\n<!-- robustness:begin -->") and out.endswith(
        "<!-- robustness:end -->\nafter\n"
    )
    # the page is one block of its own; the robustness block links it and copies none of it
    assert text.startswith("<!-- ablation-page:begin -->\n") and text.endswith("<!-- ablation-page:end -->\n")
    assert "ablation-page" not in out and "| **base**: the tiny recipe |" not in out
    assert "old words" not in out and (runs / "base" / "suite-validation" / "suite.md").read_text().rstrip() in out
    # the suite report keeps the machine that flew it, and the block names the commit and that processor
    assert suite_json["machine"]["cpu_id"] == machine["cpu_id"]
    assert f"; machine: {suite_json['machine']['cpu']} ({machine['cpu_id']})" in out
    assert "[ABLATION.md](ABLATION.md)" in out
    assert f"--label base --split validation --out {runs / 'base' / 'suite-validation'}" in out
    crashes = suite_json["families"][-1]["forensics"]["base"]["crashes"]
    assert (f"`base`'s {crashes} crashes" in out) if crashes else ("`base` did not crash" in out)
    assert blocks.write_block(readme, block).read_text() == out  # the same files, the same block
    readme.write_text("no markers\n")
    with pytest.raises(AvoidError, match="README.md: needs exactly one"):
        blocks.write_block(readme, block)


def test_a_lever_whose_run_is_gone_keeps_its_row_from_the_committed_record(tmp_path):
    from avoidcli.experiments import ablation
    from avoidcli.util.fileio import sha256_file
    from avoidcli.util.stats import wilson_interval

    p = _ablation_file(
        tmp_path,
        tmp_path / "runs",
        "- {name: base, description: the tiny recipe, set: []}\n"
        "- {name: moved, description: its overrides changed since it was scored, set: [train.epochs=2]}\n"
        "- {name: old, description: scored before rows kept their provenance, set: []}\n"
        "- {name: vote, description: both as one, ensemble: [base, moved]}\n",
    )
    p.write_text(p.read_text().replace("baseline:", f"record: {tmp_path / 'record.json'}\nbaseline:"))
    suite_sha = sha256_file(tmp_path / "tiny_suite.yaml")
    ab = ablation.load_ablation(p)
    config_of = {lv.name: ablation.result_config(ablation.lever_config(ab, lv)) for lv in ab.levers}

    def row(name, k, config, sha=suite_sha, provenance=True):
        g = {"successes": k, "worlds": 4, "success_rate": k / 4, "ci95": list(wilson_interval(k, 4))}
        r = {
            "name": name,
            "description": "then",
            "set": [],
            "split": "validation",
            "run": f"runs/{name}",
            "final": "bc",
            "unseen": g,
            "canonical": g,
            "checkpoint_sha256": None,
            "suite": {"file": "s", "sha256": sha, "dir": "d"},
            "families": {"in_distribution": g, "all": g},
        }
        if provenance:
            r.update(ablation.provenance(config))
        else:
            r["source"] = "imported from an old table"
        return r

    record = {
        "format": "avoid.ablation-report",
        "version": 1,
        "file": str(p),
        "rows": [
            row("base", 3, config_of["base"]),
            row("moved", 4, config_of["base"]),  # scored with epochs 1, not 2
            row("old", 1, config_of["old"], provenance=False),
            row("vote", 2, {"ensemble": ["base", "moved"]}, sha="0" * 64),
            row("dropped", 2, config_of["base"]),
        ],
    }
    (tmp_path / "record.json").write_text(json.dumps(record))
    before = (tmp_path / "record.json").read_bytes()
    result = ablation.run(p, tmp_path / "ABLATION.md", run_missing=False, progress=False, log=lambda m: None)
    status = {r["name"]: (r["status"], r["stale_reason"]) for r in result["rows"]}
    # every row is still there: current ones recorded, the others stale with the reason, none dropped
    assert status["base"] == ("recorded", None)
    assert status["moved"][0] == "stale" and "config.lever.train.epochs: 1 -> 2" in status["moved"][1]
    assert status["old"] == ("stale", "scored before rows kept their config and code")
    assert status["vote"][0] == "stale" and status["vote"][1].startswith("inputs.suite:")
    assert status["dropped"] == ("stale", f"no lever 'dropped' in {p}")
    assert result["not_run"] == []
    text = (tmp_path / "ABLATION.md").read_text()
    assert (
        "`runs/base` (commit " in text
        and "(*recorded*)" in text
        and "imported from an old table" in text
        and "(*stale*: config.lever.train.epochs: 1 -> 2)" in text
    )
    assert "1 from `" in text and "4 *stale*" in text
    # rows from several commits, one of them none: the page's run is the code that judged them
    page = docblocks.blocks(text)[0]
    assert page.provenance["run"] == code_provenance()["commit"][:12] != "unknown"
    # a table from what is there never rewrites the record
    assert (tmp_path / "record.json").read_bytes() == before
    # other code on the pipeline's path: the recorded row goes stale too, and says why
    import avoidcli.util.reuse as reuse_module

    real = reuse_module.code_digest
    try:
        reuse_module.code_digest = lambda *m: "0" * 64
        again = ablation.run(p, None, run_missing=False, progress=False, log=lambda m: None)
    finally:
        reuse_module.code_digest = real
    assert next(r for r in again["rows"] if r["name"] == "base")["stale_reason"].startswith("the code changed since")
    (tmp_path / "record.json").write_text('{"format": "avoid.ablation-report", "version": 1, "rows": 3}')
    with pytest.raises(AvoidError, match="record.json: field 'rows'"):
        ablation.run(p, None, run_missing=False, progress=False, log=lambda m: None)


@pytest.mark.e2e  # two lever pipelines (~9 s): make test-e2e
def test_an_edited_lever_runs_again_and_the_record_keeps_every_other_row(tiny_pipeline, tmp_path):
    from avoidcli.experiments import ablation, ablation_file

    cfg, run, _ = tiny_pipeline
    runs = tmp_path / "runs"
    runs.mkdir()
    shutil.copytree(run, runs / "base")  # a finished run with no key: made outside the ablation
    p = _ablation_file(tmp_path, runs, "- {name: base, description: the tiny recipe, set: []}\n")
    p.write_text(p.read_text().replace("baseline:", f"record: {tmp_path / 'record.json'}\nbaseline:"))
    keep = {"name": "elsewhere", "description": "a lever of another day", "set": [], "families": {}}
    (tmp_path / "record.json").write_text(
        json.dumps({"format": "avoid.ablation-report", "version": 1, "file": str(p), "rows": [keep]})
    )
    logs: list[str] = []
    kw = dict(worlds_cache=tmp_path / "cache", progress=False, log=logs.append)
    # --no-run: the run has no key, so it cannot stand for the lever; nothing is run or written to the record
    result = ablation.run(p, None, run_missing=False, **kw)
    assert [r["name"] for r in result["not_run"]] == ["base"] and any(
        "cannot be used (no key stored" in m for m in logs
    )
    result = ablation.run(p, None, **kw)  # runs it again (the old run moved aside), then scores it
    assert (runs / "base.replaced" / "report.json").is_file() and (runs / "base" / ablation_file.LEVER_KEY).is_file()
    row = next(r for r in result["rows"] if r["name"] == "base")
    assert row["status"] == "live" and row["code"]["commit"] and row["config_sha256"]
    rec = json.loads((tmp_path / "record.json").read_text())
    assert (
        [r["name"] for r in rec["rows"]] == ["base", "elsewhere"] and rec["rows"][1] == keep and rec["file"] == str(p)
    )
    logs.clear()
    ablation.run(p, None, **kw)  # nothing changed: neither the pipeline nor the flights again
    assert not any("pipeline into" in m for m in logs) and any("reusing its flights" in m for m in logs)


@pytest.mark.parametrize(
    "levers, baseline, message",
    [
        ("- {name: a, set: []}\n", "b", "field 'baseline' 'b' names no lever"),
        ("- {name: a, set: []}\n- {name: a, set: []}\n", "a", "'a' is used twice"),
        ("- {name: a, set: [train.epoch=2]}\n", "a", "did you mean 'train.epochs'"),
    ],
)
def test_a_bad_ablation_file_is_one_line(tmp_path, levers, baseline, message):
    from avoidcli.experiments import ablation

    p = _ablation_file(tmp_path, tmp_path / "runs", levers, baseline)
    with pytest.raises(AvoidError, match=message):
        ab = ablation.load_ablation(p)
        ablation.lever_config(ab, ab.levers[0])
    p.write_text(p.read_text().replace("split: validation", "split: test"))
    with pytest.raises(AvoidError, match="chosen on validation seeds only"):
        ablation.load_ablation(p)


def test_an_ablation_that_names_kernels_scores_and_uses_only_runs_flown_with_them(tiny_pipeline, tmp_path):
    """ablations/speed-avx2.yaml's guard: with other kernels in this process avoid ablation refuses in one line
    and flies nothing; --no-run takes no row from a run flown with other kernels; its own kernels give the row."""
    from typer.testing import CliRunner

    from avoidcli.cli import app
    from avoidcli.experiments import ablation, ablation_file
    from avoidcli.learn.hardware import numerics

    _, run, _ = tiny_pipeline
    runs = tmp_path / "runs"
    runs.mkdir()
    shutil.copytree(run, runs / "base")
    p = _ablation_file(tmp_path, runs, "- {name: base, description: the tiny recipe, set: []}\n")
    p.write_text(p.read_text() + "kernels: SSE9\n")
    ab = ablation.load_ablation(p)  # the run as the ablation leaves one it made: with the key it ran under
    (runs / "base" / ablation_file.LEVER_KEY).write_text(
        json.dumps(ablation_file.lever_key(ablation.lever_config(ab, ab.levers[0])))
    )
    r = CliRunner().invoke(app, ["ablation", str(p), "--no-record", "--no-progress"])
    assert r.exit_code == 1 and "field 'kernels' is SSE9" in r.output and "ONEDNN_MAX_CPU_ISA=SSE9" in r.output
    assert "Traceback" not in r.output and not (runs / "base" / "suite-validation").exists()
    logs: list[str] = []
    kw = dict(run_missing=False, update_record=False, worlds_cache=tmp_path / "cache", progress=False, log=logs.append)
    result = ablation.run(p, **kw)
    assert [r["name"] for r in result["not_run"]] == ["base"] and not result["rows"]
    assert any("cannot be used (its kernels are ATen" in m and "not SSE9" in m for m in logs)
    here = numerics("cpu")["aten_isa"]  # AVX2 or AVX512: the kernels this process runs
    p.write_text(p.read_text().replace("kernels: SSE9", f"kernels: {here}"))
    ablation.run(p, None, run_missing=True, update_record=False, worlds_cache=tmp_path / "cache", progress=False)
    result = ablation.run(p, **kw)
    (row,) = result["rows"]
    assert row["status"] == "live" and row["kernels"] == numerics("cpu")["onednn_isa"]


def test_an_ablation_focus_on_no_family_of_its_suite_is_one_line(tmp_path):
    from avoidcli.experiments import ablation

    p = _ablation_file(tmp_path, tmp_path / "runs", "- {name: a, set: []}\n", "a")
    p.write_text(p.read_text() + "focus: [light, light]\n")
    with pytest.raises(AvoidError, match="field 'focus' must list suite families, each once"):
        ablation.load_ablation(p)
    p.write_text(p.read_text().replace("focus: [light, light]", "focus: [fog]"))
    with pytest.raises(AvoidError, match=r"field 'focus' names 'fog', no family of .*tiny_suite.yaml") as e:
        ablation.run(p, worlds_cache=tmp_path / "cache", progress=False, log=lambda m: None)
    assert "\n" not in str(e.value) and not (tmp_path / "runs").exists()


# ---------------------------------------------------------------------- ensembles
def test_an_ensemble_averages_its_members_and_refuses_a_swapped_member(data, tmp_path):
    from avoidcli.learn.policies import EnsemblePolicy, NetworkPolicy, write_ensemble

    _, trained = data
    ck = trained / "train" / "checkpoint.pt"
    other = tmp_path / "copy.pt"
    shutil.copy(ck, other)
    write_ensemble([ck, other], tmp_path / "ens.json")
    ens, single = EnsemblePolicy(tmp_path / "ens.json"), NetworkPolicy(ck)
    clips = np.random.default_rng(0).integers(0, 255, (16, single.clip_length, *single.image_size)).astype(np.uint8)
    assert np.array_equal(ens.act(clips), single.act(clips))  # two identical members vote as one
    other.write_bytes(other.read_bytes()[:-10])
    with pytest.raises(AvoidError, match=r"members\[1\].*not the file listed"):
        EnsemblePolicy(tmp_path / "ens.json")


def test_a_suite_run_reuses_the_flights_of_a_checkpoint_it_has_flown(data, tmp_path):
    _, trained = data
    (tmp_path / "tiny.yaml").write_text(SUITE)
    cfg = tiny_config(tmp_path, "eval.threads=1")
    ck = trained / "train" / "checkpoint.pt"
    logs: list[str] = []
    kw = dict(worlds_cache=tmp_path / "cache", progress=False, log=logs.append)
    first = suite.run(cfg, [("net", ck)], tmp_path / "tiny.yaml", tmp_path / "out", **kw)
    mtime = (tmp_path / "out" / "net" / "summary.json").stat().st_mtime_ns
    again = suite.run(cfg, [("net", ck)], tmp_path / "tiny.yaml", tmp_path / "out", **kw)
    assert any("reusing its flights" in m for m in logs) and again["families"] == first["families"]
    assert (tmp_path / "out" / "net" / "summary.json").stat().st_mtime_ns == mtime
    # another family set means other worlds: flown again
    suite.run(cfg, [("net", ck)], tmp_path / "tiny.yaml", tmp_path / "out", families=["plain"], **kw)
    assert (tmp_path / "out" / "net" / "summary.json").stat().st_mtime_ns != mtime


def test_a_suite_run_flies_again_when_the_settings_or_the_code_change_and_says_why(data, tmp_path, monkeypatch):
    from avoidcli.util import reuse

    _, trained = data
    (tmp_path / "tiny.yaml").write_text(SUITE)
    ck = trained / "train" / "checkpoint.pt"
    logs: list[str] = []
    kw = dict(families=["plain"], worlds_cache=tmp_path / "cache", progress=False, log=logs.append)
    first = suite.run(tiny_config(tmp_path), [("net", ck)], tmp_path / "tiny.yaml", tmp_path / "out", **kw)
    assert first["checkpoints"][0]["flights"] == "flown" and first["code"]["commit"]
    # the worlds of a faster drone can be the same files: the key, not the worlds, must catch it
    fast = tiny_config(tmp_path, "sim.speed_mps=3.0")
    logs.clear()
    second = suite.run(fast, [("net", ck)], tmp_path / "tiny.yaml", tmp_path / "out", **kw)
    assert second["checkpoints"][0]["flights"] == "flown"
    assert any("do not match (config.sim.speed_mps: 2.0 -> 3.0)" in m for m in logs), logs
    rows = lambda: (tmp_path / "out" / "net" / "results.jsonl").read_text()  # noqa: E731
    flown_fast = rows()
    assert '"time_s"' in flown_fast and second["families"] != first["families"]
    logs.clear()
    third = suite.run(fast, [("net", ck)], tmp_path / "tiny.yaml", tmp_path / "out", **kw)
    assert third["checkpoints"][0]["flights"] == "reused" and any("under the same key" in m for m in logs)
    assert rows() == flown_fast
    # other code on eval's path: flown again, and the reason says so
    real = reuse.code_key
    monkeypatch.setattr(reuse, "code_key", lambda *m: {**real(*m), "sha256": "0" * 64})
    logs.clear()
    suite.run(fast, [("net", ck)], tmp_path / "tiny.yaml", tmp_path / "out", **kw)
    assert any("the code changed since it was made (avoidcli.stages.eval" in m for m in logs), logs


def test_forensics_meets_a_moving_obstacle_where_it_was_and_a_late_drone_with_its_queue():
    from avoidcli.formats.motion import Motion

    # a cylinder crossing the corridor, on the axis when a straight flight reaches it (x 10 m, 4 s in)
    mover = Obstacle("cylinder", 10.0, -3.5, 2.5, (0.2, 0.2, 0.2), radius_m=0.5, motion=Motion(-4.0, 4.0, 1.0, 1))
    world = World("crossing", "test", 30.0, 10.0, 2.0, 0.0, 0.0, 27.0, [mover])
    for latency in (0, 2):
        cfg = Config()
        cfg.sim.latency_ticks = latency
        rec = _straight_flight(world, cfg.sim)
        assert rec.outcome == "crash"
        entry, _ = forensics.analyse(rec, cfg)
        # hit where it was at the crash (its y at time 0 is 3.5 m off the drone's path)
        assert entry["hit"] == {"kind": "obstacle", "index": 0} and entry["in_view"][-1]
        # five ticks before, at that tick's positions, nothing saves it; restarting the obstacle's clock
        # (as rescues did) would have let a straight flight pass long before it came by
        assert entry["avoidable"]["5"] is False and entry["avoidable"]["20"] is True
    assert forensics.pending_at([0, 1, 2], 1, 2) == (STRAIGHT, 0) and forensics.pending_at([0, 1], 2, 0) is None
