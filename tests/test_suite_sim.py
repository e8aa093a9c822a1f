"""Suite families that set the simulator (``sim:`` in a suite file, avoidcli/formats/suite_file.py),
and the shipped realism suite."""

from __future__ import annotations

import json

import pytest
from conftest import REPO, tiny_config

from avoidcli.errors import AvoidError
from avoidcli.experiments import manifest
from avoidcli.stages import suite

SUITE = """\
format: avoid.suite
version: 1
name: tiny-sim
base: {length_m: 30.0, width_m: 8.0}
families:
- name: plain
  test: {seed: 11, count: 2}
  validation: {seed: 21, count: 1}
- name: late
  sim: {latency_ticks: 2}
  test: {seed: 11, count: 2}
  validation: {seed: 31, count: 1}
- name: noisy
  sim: {sensor: {read_noise_std: 6.0}, fog_visibility_m: 25.0}
  test: {seed: 13, count: 1}
  validation: {seed: 33, count: 1}
"""


def _run(cfg, ck, tmp_path, out="out", text=SUITE, logs=None, **kw):
    (tmp_path / "sim.yaml").write_text(text)
    log = (lambda m: None) if logs is None else logs.append
    return suite.run(
        cfg, [("net", ck)], tmp_path / "sim.yaml", tmp_path / out, worlds_cache=tmp_path / "cache",
        progress=False, log=log, **kw,
    )  # fmt: skip


def test_a_family_with_sim_settings_flies_every_policy_under_them_in_a_folder_of_its_own(data, tmp_path):
    _, trained = data
    ck = trained / "train" / "checkpoint.pt"
    cfg = tiny_config(tmp_path, "eval.threads=1")
    report = _run(cfg, ck, tmp_path)
    rows = {f["name"]: f for f in report["families"]}
    assert "sim" not in rows["plain"] and rows["late"]["sim"] == {"latency_ticks": 2}
    assert rows["noisy"]["sim"] == {"sensor": {"read_noise_std": 6.0}, "fog_visibility_m": 25.0}
    assert isinstance(report["elapsed_s"], float) and "elapsed_s" in manifest.VOLATILE_KEYS["suite.json"]
    out = tmp_path / "out" / "net"
    # the plain family in the label folder as before; each family with settings in its own eval
    plain_worlds = [w["name"] for w in json.loads((out / "summary.json").read_text())["worlds"]]
    assert plain_worlds and all(n.startswith("plain_") for n in plain_worlds)
    for name, field, value in (("late", "latency_ticks", 2), ("noisy", "fog_visibility_m", 25.0)):
        key = json.loads((out / f"sim-{name}" / suite.FLIGHTS_KEY).read_text())
        assert key["config"]["sim"][field] == value
        assert "sim:\n" in (out / f"sim-{name}" / "config.yaml").read_text()
    # the worlds' recipes, and so their cache folders, differ with the settings even for the same seeds
    folders = sorted(p.parent.name for p in (tmp_path / "cache").glob("*-test-*/recipe.json"))
    assert len(folders) == 3 and len({f.rsplit("-", 1)[1] for f in folders}) == 3
    late = json.loads(next((tmp_path / "cache").glob("late-test-*/recipe.json")).read_text())
    assert late["recipe"]["sim"]["latency_ticks"] == 2
    # the baselines' cache keeps one flight per world and setting: none made under other settings is read
    keys = [json.loads(p.read_text())["key"] for p in (tmp_path / "cache" / "baselines").glob("scripted-*.json")]
    assert len(keys) == 5 and len({k["sim_sha256"] for k in keys}) == 3
    md = (tmp_path / "out" / "suite.md").read_text()
    assert '| late | `{"latency_ticks": 2}` |' in md


def test_changing_a_familys_sim_settings_flies_it_again_and_keeps_the_others(data, tmp_path):
    _, trained = data
    ck = trained / "train" / "checkpoint.pt"
    cfg = tiny_config(tmp_path, "eval.threads=1")
    logs: list[str] = []
    _run(cfg, ck, tmp_path, families=["plain", "late"])
    second = _run(cfg, ck, tmp_path, text=SUITE.replace("latency_ticks: 2", "latency_ticks: 1"), logs=logs,
                  families=["plain", "late"])  # fmt: skip
    assert second["checkpoints"][0]["flights"] == "flown"
    assert any("reusing its flights" in m and "sim-late" not in m for m in logs), logs
    assert any("sim-late" in m and "latency_ticks: 2 -> 1" in m for m in logs), logs
    logs.clear()
    third = _run(cfg, ck, tmp_path, text=SUITE.replace("latency_ticks: 2", "latency_ticks: 1"), logs=logs,
                 families=["plain", "late"])  # fmt: skip
    assert third["checkpoints"][0]["flights"] == "reused" and third["families"] == second["families"]


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda s: s.replace("latency_ticks: 2", "latency_tick: 2"),
            "did you mean 'families\\[1\\].sim.latency_ticks'",
        ),
        (
            lambda s: s.replace("read_noise_std", "read_noise"),
            "did you mean 'families\\[2\\].sim.sensor.read_noise_std'",
        ),
        (lambda s: s.replace("latency_ticks: 2", "latency_ticks: 5"), "families\\[1\\].sim.latency_ticks' must be 0"),
        (lambda s: s.replace("sim: {latency_ticks: 2}", "sim: 2"), "field 'families\\[1\\].sim' must be a mapping"),
    ],
)
def test_a_bad_sim_field_of_a_family_is_one_line_naming_it(tmp_path, edit, message):
    p = tmp_path / "bad.yaml"
    p.write_text(edit(SUITE))
    with pytest.raises(AvoidError, match=message) as e:
        suite.load_suite(p)
    assert "\n" not in str(e.value) and str(p) in str(e.value)


def test_the_realism_suite_loads_with_seeds_of_its_own():
    real = suite.load_suite(REPO / "suites" / "realism.yaml")
    standard = suite.load_suite(REPO / "suites" / "standard.yaml")
    names = [f.name for f in real.families]
    for need in ("noise", "blur", "drops", "latency_1", "latency_2", "latency_3", "speed_3mps", "speed_4mps", "fog"):
        assert need in names
    moving = {"moving_slow", "moving_fast"} & set(names)
    assert moving == {"moving_slow", "moving_fast"}
    # every family changes the simulator, but the moving ones, which change the world
    assert all(f.sim and f.arena.moving_share == 0 for f in real.families if f.name not in moving)
    assert all(f.arena.moving_share > 0 and not f.sim for f in real.families if f.name in moving)
    # the families the student is furthest behind on have enough worlds to tell 90% from 80%
    counts = {f.name: (f.seeds["test"][1], f.seeds["validation"][1]) for f in real.families}
    large = {"speed_4mps", "fog", "moving_fast"}
    assert all(counts[n] == (50, 30) for n in large)
    assert all(c == (20, 10) for n, c in counts.items() if n not in large)
    seeds = lambda s: {f.seeds[split][0] for f in s.families for split in suite.SPLITS}  # noqa: E731
    assert len(seeds(real)) == 2 * len(real.families) and not seeds(real) & seeds(standard)


def test_a_suite_that_includes_others_flies_their_families_and_is_keyed_by_all_their_bytes(tmp_path):
    (tmp_path / "sim.yaml").write_text(SUITE)
    top = tmp_path / "top.yaml"
    top.write_text("format: avoid.suite\nversion: 1\nname: top\nmax_attempts: 50\ninclude: [sim.yaml]\n")
    inner = suite.load_suite(tmp_path / "sim.yaml")
    both = suite.load_suite(top)
    assert [f.name for f in both.families] == [f.name for f in inner.families]
    assert both.families[1].seeds == inner.families[1].seeds and both.families[1].sim == {"latency_ticks": 2}
    before = both.sha256
    (tmp_path / "sim.yaml").write_text(SUITE.replace("count: 2", "count: 3", 1))
    assert suite.load_suite(top).sha256 != before  # a change in an included file changes the key
    top.write_text(top.read_text().replace("max_attempts: 50", "max_attempts: 20"))
    with pytest.raises(AvoidError, match="max_attempts"):
        suite.load_suite(top)
    (tmp_path / "sim.yaml").write_text(SUITE + "include: [top.yaml]\n")
    with pytest.raises(AvoidError, match="cycle"):
        suite.load_suite(tmp_path / "sim.yaml")
    shipped = suite.load_suite(REPO / "suites" / "harder.yaml")
    parts = [suite.load_suite(REPO / "suites" / n) for n in ("standard.yaml", "realism.yaml")]
    assert [f.name for f in shipped.families] == [f.name for p in parts for f in p.families]
    assert [f.seeds for f in shipped.families] == [f.seeds for p in parts for f in p.families]
