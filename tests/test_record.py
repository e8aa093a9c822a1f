import json

import numpy as np
import pytest
from conftest import REPO, tiny_config

from avoidcli.errors import AvoidError
from avoidcli.formats.episode import load_episode
from avoidcli.stages import gen_world, record
from avoidcli.util.paths import MANIFEST, episode_file

ARRAYS = ("frames", "labels", "actions", "poses", "clearance_m", "t_s")


@pytest.fixture
def worlds(tmp_path):
    cfg = tiny_config(tmp_path)
    gen_world.run(cfg, tmp_path / "worlds", progress=False)
    return tmp_path / "worlds"


def test_workers_do_not_change_the_episodes(tmp_path, worlds):
    cfg = tiny_config(tmp_path, "record.noise.burst_prob=0.05")
    cfg.record.workers = 1
    record.run(cfg, worlds, tmp_path / "w1", progress=False)
    cfg.record.workers = 2
    record.run(cfg, worlds, tmp_path / "w2", progress=False)
    for i in range(cfg.record.episodes):
        a = np.load(tmp_path / "w1" / episode_file(i))
        b = np.load(tmp_path / "w2" / episode_file(i))
        for k in ARRAYS:
            assert np.array_equal(a[k], b[k]), (i, k)
        assert (tmp_path / "w1" / episode_file(i)).read_bytes() == (tmp_path / "w2" / episode_file(i)).read_bytes()
    assert (tmp_path / "w1" / MANIFEST).read_text() == (tmp_path / "w2" / MANIFEST).read_text()


def test_episode_file_format(tmp_path, worlds):
    cfg = tiny_config(tmp_path, "record.episodes=1")
    record.run(cfg, worlds, tmp_path / "d", progress=False)
    ep = load_episode(tmp_path / "d" / episode_file(0))
    n = ep["meta"]["length"]
    assert ep["frames"].shape == (n, 32, 32, 3) and ep["frames"].dtype == np.uint8
    assert ep["labels"].shape == (n,) and set(np.unique(ep["labels"])) <= {0, 1, 2}
    assert ep["poses"].shape == (n, 3) and ep["t_s"][1] == pytest.approx(1 / 15, abs=1e-6)
    m = json.loads((tmp_path / "d" / MANIFEST).read_text())
    assert m["format"] == "avoid.demos" and m["episodes"][0]["outcome"] == ep["meta"]["outcome"]
    # the manifest names each world flown with its content hash
    from avoidcli.formats.world import load_world

    flown = {e["world"] for e in m["episodes"]}
    assert m["worlds"] == {w: load_world(worlds / f"{w}.yaml").sha256 for w in flown}


def test_noise_injection_keeps_the_pilots_labels(tmp_path, worlds):
    cfg = tiny_config(tmp_path, "record.noise.burst_prob=0.2", "record.episodes=2")
    record.run(cfg, worlds, tmp_path / "d", progress=False)
    ep = load_episode(tmp_path / "d" / episode_file(0))
    assert (ep["labels"] != ep["actions"]).any()
    # every label is the scripted pilot's command at the state of its frame, whatever was flown
    from avoidcli.formats.world import load_world
    from avoidcli.sim.pilots import ScriptedPilot

    world = (
        load_world(tmp_path / "d" / "worlds" / f"{ep['meta']['world']}.yaml")
        if (tmp_path / "d" / "worlds").is_dir()
        else next(load_world(p) for p in sorted(worlds.glob("*.yaml")) if load_world(p).name == ep["meta"]["world"])
    )
    pilot = ScriptedPilot(world, cfg.sim, cfg.pilot)
    agree = 0
    for (x, y, h), label, flown in zip(ep["poses"], ep["labels"], ep["actions"]):
        agree += pilot.act(None, {"x_m": float(x), "y_m": float(y), "heading_deg": float(np.degrees(h))}) == label
        pilot.flown(int(flown))
    # the poses are stored as float32: a state on a tie between two manoeuvres may round to the other side
    assert agree >= 0.97 * len(ep["labels"]), (agree, len(ep["labels"]))


def test_interrupted_run_keeps_and_reuses_finished_episodes(tmp_path, worlds):
    cfg = tiny_config(tmp_path)
    out = tmp_path / "d"
    record.run(cfg, worlds, out, progress=False)
    before = (out / episode_file(1)).read_bytes()
    (out / episode_file(2)).unlink()  # as if the run had died before episode 2 was written
    (out / MANIFEST).unlink()
    s = record.run(cfg, worlds, out, progress=False)
    assert s["reused"] == 3 and s["recorded"] == 1
    assert (out / episode_file(1)).read_bytes() == before
    # a changed config re-records instead of reusing stale episodes
    cfg2 = tiny_config(tmp_path, "sim.speed_mps=2.5")
    assert record.run(cfg2, worlds, out, progress=False)["reused"] == 0


def test_crashed_episodes_are_kept_and_flagged(tmp_path):
    # A keystroke file that flies hard left crashes into the side wall.
    from avoidcli.formats.keys import KeyRecording
    from avoidcli.formats.world import load_world

    w = load_world(REPO / "worlds" / "train_arena_000.yaml")
    kf = tmp_path / "crash.keys"
    kf.write_text(KeyRecording(w.name, w.sha256, [(0.0, "down", "left")], 60.0).to_text())
    cfg = tiny_config(tmp_path)
    s = record.run(cfg, REPO / "worlds", tmp_path / "d", keys_files=[str(kf)], progress=False)
    assert s["manifest"]["episodes"][0]["outcome"] == "crash"
    assert (tmp_path / "d" / episode_file(0)).is_file()


def test_keystroke_replay_is_deterministic(tmp_path):
    cfg = tiny_config(tmp_path)
    keys = [str(REPO / "examples" / "keys" / "train_arena_000.keys")]
    record.run(cfg, REPO / "worlds", tmp_path / "a", keys_files=keys, progress=False)
    record.run(cfg, REPO / "worlds", tmp_path / "b", keys_files=keys, progress=False)
    a, b = np.load(tmp_path / "a" / episode_file(0)), np.load(tmp_path / "b" / episode_file(0))
    for k in ARRAYS:
        assert np.array_equal(a[k], b[k])
    assert json.loads(str(a["meta"]))["outcome"] == "success"


def test_keys_for_another_version_of_the_world_are_refused(tmp_path):
    text = (REPO / "examples" / "keys" / "train_arena_000.keys").read_text()
    bad = tmp_path / "k.keys"
    bad.write_text(text.replace("sha256:", "sha256:00"))
    with pytest.raises(AvoidError, match="line 2: world 'train_arena_000' has sha256"):
        record.run(tiny_config(tmp_path), REPO / "worlds", tmp_path / "d", keys_files=[str(bad)], progress=False)


def test_keys_replay_reproduces_the_flight_it_was_made_from(tmp_path):
    from avoidcli.formats.keys import keys_from_commands

    cfg = tiny_config(tmp_path, "record.episodes=1", "record.start_jitter_y_m=0", "record.start_jitter_heading_deg=0")
    record.run(cfg, REPO / "worlds" / "train_arena_001.yaml", tmp_path / "s", progress=False)
    src = load_episode(tmp_path / "s" / episode_file(0))
    m = src["meta"]
    kf = tmp_path / "k.keys"
    kf.write_text(keys_from_commands(src["actions"], 15.0, m["world"], m["world_sha256"]).to_text())
    record.run(cfg, REPO / "worlds", tmp_path / "r", keys_files=[str(kf)], progress=False)
    rep = load_episode(tmp_path / "r" / episode_file(0))
    assert np.array_equal(rep["frames"], src["frames"]) and np.array_equal(rep["poses"], src["poses"])


def test_sharded_record_plus_merge_equals_one_run_byte_for_byte(tmp_path, worlds):
    from typer.testing import CliRunner

    from avoidcli.cli import app

    cfg = tiny_config(tmp_path, "record.episodes=5")
    record.run(cfg, worlds, tmp_path / "whole", progress=False)
    for k in range(3):
        record.run(cfg, worlds, tmp_path / f"s{k}", progress=False, shard=(k, 3))
    r = CliRunner().invoke(
        app,
        ["merge", str(tmp_path / "s0"), str(tmp_path / "s1"), str(tmp_path / "s2"), "--out", str(tmp_path / "merged")],
    )
    assert r.exit_code == 0, r.output
    whole = sorted(p.name for p in (tmp_path / "whole").iterdir())
    assert whole == sorted(p.name for p in (tmp_path / "merged").iterdir())
    for f in whole:
        assert (tmp_path / "whole" / f).read_bytes() == (tmp_path / "merged" / f).read_bytes(), f
    r = CliRunner().invoke(app, ["merge", str(tmp_path / "s0"), str(tmp_path / "s2"), "--out", str(tmp_path / "m2")])
    assert r.exit_code == 1 and "do not cover 0..N-1" in r.output
    ep = next((tmp_path / "s1").glob("episode_*.npz"))
    ep.write_bytes(ep.read_bytes()[:-50])  # a shard's episode, truncated
    r = CliRunner().invoke(
        app, ["merge", str(tmp_path / "s0"), str(tmp_path / "s1"), str(tmp_path / "s2"), "--out", str(tmp_path / "m3")]
    )
    assert r.exit_code == 1 and f"{ep}: missing or not the file its shard manifest lists (sha256)" in r.output


def _example_keys(tmp_path, edit=lambda t: t, name="k.keys"):
    text = (REPO / "examples" / "keys" / "train_arena_000.keys").read_text()
    assert "fingerprint sha256:" in text  # the example is fingerprinted (make example-keys)
    kf = tmp_path / name
    kf.write_text(edit(text))
    return kf


def test_a_replay_with_other_simulator_parameters_is_refused(tmp_path):
    kf = _example_keys(tmp_path)
    cfg = tiny_config(tmp_path, "sim.heading_step_deg=4")
    with pytest.raises(AvoidError, match=r"k.keys: flown with other simulator parameters"):
        record.run(cfg, REPO / "worlds", tmp_path / "d", keys_files=[str(kf)], progress=False)
    assert not (tmp_path / "d" / episode_file(0)).exists()  # no episode written


def test_a_replay_that_does_not_reproduce_the_flight_is_refused(tmp_path):
    # The same file with another recorded trajectory: what a changed simulator would give
    import re

    kf = _example_keys(tmp_path, lambda t: re.sub(r"fingerprint sha256:[0-9a-f]", "fingerprint sha256:x", t))
    with pytest.raises(AvoidError, match=r"k.keys: the replay does not reproduce the recorded flight"):
        record.run(tiny_config(tmp_path), REPO / "worlds", tmp_path / "d", keys_files=[str(kf)], progress=False)


def test_the_cli_refuses_a_tampered_replay_in_one_line(tmp_path):
    from typer.testing import CliRunner

    from avoidcli.cli import app

    kf = _example_keys(tmp_path)
    r = CliRunner().invoke(
        app,
        [
            "record",
            "--keys",
            str(kf),
            "--worlds",
            str(REPO / "worlds"),
            "--out",
            str(tmp_path / "d"),
            "--set",
            "sim.speed_mps=2.5",
            "--no-progress",
        ],
    )
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert "flown with other simulator parameters" in r.output


def test_a_folder_of_keystroke_files_records_every_pilot(tmp_path):
    folder = tmp_path / "flights"
    folder.mkdir()
    for who in ("alice", "bob"):
        _example_keys(folder, lambda t, who=who: t.replace("\nworld ", f"\npilot {who}\nworld ", 1), f"{who}.keys")
    record.run(tiny_config(tmp_path), REPO / "worlds", tmp_path / "d", keys_files=[str(folder)], progress=False)
    rows = json.loads((tmp_path / "d" / MANIFEST).read_text())["episodes"]
    assert [r["pilot_name"] for r in rows] == ["alice", "bob"]
    assert all(r["outcome"] == "success" for r in rows)
    from avoidcli.stages import preprocess

    meta = preprocess.run(tiny_config(tmp_path), [tmp_path / "d"], tmp_path / "c", progress=False)
    assert set(meta["pilots"]) == {"alice", "bob"} and meta["pilots"]["alice"] == meta["pilots"]["bob"]


def test_switch_from_flown_reckons_the_pilots_hysteresis_from_the_command_flown(tmp_path, worlds):
    # Alone the pilot flies its own labels: both settings give the same bytes. Under noise bursts
    # the labels differ: with 'flown' the switch cost starts from the burst's command.
    out = {}
    for switch_from in ("own", "flown"):
        for noise in ("0.0", "0.3"):
            cfg = tiny_config(
                tmp_path,
                "pilot.weight_switch=0.15",
                f"pilot.switch_from={switch_from}",
                f"record.noise.burst_prob={noise}",
                "record.episodes=2",
            )
            d = tmp_path / f"{switch_from}-{noise}"
            record.run(cfg, worlds, d, progress=False)
            out[switch_from, noise] = [load_episode(d / episode_file(i)) for i in range(2)]
    for a, b in zip(out["own", "0.0"], out["flown", "0.0"]):
        assert all(np.array_equal(a[k], b[k]) for k in ARRAYS)
    assert any(not np.array_equal(a["labels"], b["labels"]) for a, b in zip(out["own", "0.3"], out["flown", "0.3"]))


def test_scripted_pilot_told_the_command_flown():
    from avoidcli.config import PilotConfig, SimConfig
    from avoidcli.formats.world import load_world
    from avoidcli.sim.pilots import ScriptedPilot

    world = load_world(REPO / "worlds" / "canonical_000.yaml")
    own = ScriptedPilot(world, SimConfig(), PilotConfig())
    flown = ScriptedPilot(world, SimConfig(), PilotConfig(switch_from="flown"))
    for p in (own, flown):
        p.last = 2
        p.flown(0)
    assert own.last == 2 and flown.last == 0


def test_sim_mix_flies_a_share_of_the_episodes_under_a_harder_simulator_named_in_each_file(tmp_path, worlds):
    suite_file = tmp_path / "mix.yaml"
    suite_file.write_text(
        "format: avoid.suite\nversion: 1\nfamilies:\n"
        "- {name: still, test: {seed: 1, count: 1}, validation: {seed: 2, count: 1}}\n"
        "- {name: late, sim: {latency_ticks: 2}, test: {seed: 3, count: 1}, validation: {seed: 4, count: 1}}\n"
        "- {name: noisy, sim: {sensor: {read_noise_std: 8.0}}, test: {seed: 5, count: 1},"
        " validation: {seed: 6, count: 1}}\n"
    )
    plain = tiny_config(tmp_path, "record.episodes=6")
    record.run(plain, worlds, tmp_path / "plain", progress=False)
    mixed = tiny_config(tmp_path, "record.episodes=6", f"record.sim_mix={suite_file}", "record.sim_mix_share=0.6")
    out = record.run(mixed, worlds, tmp_path / "mixed", progress=False)["manifest"]
    families = [row.get("sim_family") for row in out["episodes"]]
    assert set(families) - {None} <= {"late", "noisy"} and any(families) and None in families  # 'still' sets no sim
    assert out["config"]["sim"] == json.loads((tmp_path / "plain" / MANIFEST).read_text())["config"]["sim"]
    for i, family in enumerate(families):
        a, b = (np.load(tmp_path / d / episode_file(i)) for d in ("plain", "mixed"))
        meta = json.loads(str(b["meta"]))
        assert meta.get("sim_family") == family
        # the same start (the jitter's stream is its own), other frames only under a harder simulator
        assert np.array_equal(a["poses"][0], b["poses"][0])
        if family is None:  # the plain simulator's episode (its spec names the record section's sim_mix)
            assert all(np.array_equal(a[k], b[k]) for k in ARRAYS)
        else:  # another simulator in its spec (a late drone on a straight course may fly the same frames)
            assert meta["spec_sha256"] != json.loads(str(a["meta"]))["spec_sha256"]
            assert family == "late" or not np.array_equal(a["frames"], b["frames"])
    # the same seed, the same draw: again into a fresh folder, byte for byte
    again = record.run(mixed, worlds, tmp_path / "again", progress=False)["manifest"]
    assert [r["sha256"] for r in again["episodes"]] == [r["sha256"] for r in out["episodes"]]
    bad = tiny_config(tmp_path, "record.episodes=2", f"record.sim_mix={tmp_path / 'missing.yaml'}")
    with pytest.raises(AvoidError, match="suite file not found"):
        record.run(bad, worlds, tmp_path / "bad", progress=False)
    # only the families named: every mixed episode late, none noisy; a name the suite lacks refused
    late = tiny_config(tmp_path, "record.episodes=6", f"record.sim_mix={suite_file}", "record.sim_mix_share=0.6")
    late.record.sim_mix_families = ("late",)
    rows = record.run(late, worlds, tmp_path / "late", progress=False)["manifest"]["episodes"]
    assert {row.get("sim_family") for row in rows} == {"late", None}
    late.record.sim_mix_families = ("quadrotor",)
    with pytest.raises(AvoidError, match="sim_mix_families' names quadrotor, not a family of that suite"):
        record.run(late, worlds, tmp_path / "nope", progress=False)
