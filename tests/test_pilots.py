import dataclasses
import math

import numpy as np
import pytest
from conftest import REPO

from avoidcli.config import Config
from avoidcli.formats.world import load_world
from avoidcli.sim.env import Flight, Pose
from avoidcli.sim.pilots import ScriptedPilot, fly_scripted


@pytest.mark.e2e  # 50 full corridors (~14 s): make test-e2e
def test_scripted_pilot_crosses_50_raw_draws_of_the_test_generator(tmp_path):
    # Raw draws: the generator's worlds before gen-world's crossability filter (which keeps only
    # worlds this pilot crosses, so a test of gen-world's output would pass by construction).
    from avoidcli.sim import worldgen
    from avoidcli.stages import gen_world

    cfg = Config()
    raw = [worldgen.place_world(cfg.gen_world.test, "test", f"raw_{i:03d}", 4242, i, 0) for i in range(50)]
    outcomes = [fly_scripted(w, cfg.sim, ScriptedPilot(w, cfg.sim, cfg.pilot)).flight.outcome for w in raw]
    assert outcomes.count("success") == 50, outcomes
    # gen-world reports the same: every first draw kept, no draw refused
    rows = gen_world.run(cfg, tmp_path, kinds=("test",), count=50, seed=4242, progress=False)
    st = gen_world.draw_stats(rows)
    assert (st["raw_crossed"], st["raw_draws"], st["refused"]) == (outcomes.count("success"), 50, 0)


def test_draw_stats_count_refused_draws():
    from avoidcli.stages.gen_world import draw_stats

    st = draw_stats([{"attempt": 0}, {"attempt": 2}, {"attempt": 0}, {"attempt": 1}])
    assert (st["draws"], st["refused"], st["raw_crossed"], st["raw_draws"]) == (7, 3, 2, 4)
    assert st["refused_share"] == pytest.approx(3 / 7) and st["raw_success_rate"] == 0.5


def test_scripted_pilot_flies_smoothly():
    cfg = Config()
    w = load_world(REPO / "worlds" / "canonical_001.yaml")
    f = Flight(w, cfg.sim)
    p = ScriptedPilot(w, cfg.sim, cfg.pilot)
    acts = []
    while f.outcome == "flying":
        acts.append(p.act(None, f.info()))
        f.step(acts[-1])
    acts = np.array(acts)
    assert f.outcome == "success"
    assert (np.diff(acts) != 0).mean() < 0.05  # few switches: under one per 20 ticks
    assert f.min_clearance_m > 0.1


@pytest.mark.parametrize("y_frac,heading_deg", [(0.8, 40), (-0.8, -40), (0.8, -45), (0.0, 45), (-0.5, 30)])
def test_scripted_pilot_recovers_from_odd_states(y_frac, heading_deg):
    # Near a wall, turned far off the corridor's axis: it must still find its way.
    cfg = Config()
    w = load_world(REPO / "worlds" / "canonical_002.yaml")
    y = y_frac * (w.width_m / 2 - cfg.sim.drone_radius_m - 0.3)
    f = fly_scripted(
        w, cfg.sim, ScriptedPilot(w, cfg.sim, cfg.pilot), Pose(w.start_x_m, y, math.radians(heading_deg))
    ).flight
    assert f.outcome == "success", (y, heading_deg, f.info())


def test_scripted_pilot_recovers_mid_map_off_its_path():
    cfg = Config()
    w = load_world(REPO / "worlds" / "canonical_000.yaml")
    rng = np.random.default_rng(1)
    g = w.geometry()
    ok = 0
    tries = 0
    while tries < 12:
        x, y, h = rng.uniform(10, 80), rng.uniform(-4, 4), rng.uniform(-0.7, 0.7)
        if g.signed_distance(np.array(x), np.array(y)) < 1.5:  # a state the drone can be in and still have a chance
            continue
        tries += 1
        ok += fly_scripted(w, cfg.sim, ScriptedPilot(w, cfg.sim, cfg.pilot), Pose(x, y, h)).flight.outcome == "success"
    assert ok >= 11


# ------------------------------------------------------------------------ latency
class LatencyBlind:
    """The scripted pilot told nothing of the latency queue: it plans as if its command steered now."""

    def __init__(self, pilot: ScriptedPilot):
        self.pilot = pilot

    def act(self, obs, info) -> int:
        return self.pilot.act(obs, {k: v for k, v in info.items() if k != "pending"})


@pytest.mark.parametrize("k", [2, 3])
def test_the_scripted_pilot_planning_through_the_latency_queue_crosses_more_raw_corridors(k):
    # at 4 m/s (suites/realism.yaml's speed_4mps) k ticks of latency are 0.5-0.8 m flown on old commands;
    # among the standard suite's denser_1.5x corridors that is where planning without the queue crashes
    from avoidcli.sim import worldgen

    cfg = Config()
    sim = dataclasses.replace(cfg.sim, speed_mps=4.0, latency_ticks=k)
    arena = dataclasses.replace(cfg.gen_world.test, obstacle_density=3.0)
    raw = [worldgen.place_world(arena, "test", f"raw_{i:03d}", 4242, i, 0) for i in range(12)]
    aware = [fly_scripted(w, sim, ScriptedPilot(w, sim, cfg.pilot)).outcome for w in raw]
    blind = [fly_scripted(w, sim, LatencyBlind(ScriptedPilot(w, sim, cfg.pilot))).outcome for w in raw]
    assert aware.count("success") > blind.count("success"), (aware, blind)
    assert aware.count("success") >= 11


def test_the_pilot_plans_from_the_pose_the_queue_will_fly_the_drone_to():
    cfg = Config()
    w = load_world(REPO / "worlds" / "canonical_001.yaml")
    sim = dataclasses.replace(cfg.sim, latency_ticks=3)
    f, p = Flight(w, sim), ScriptedPilot(w, sim, cfg.pilot)
    planned, poses = [], []
    while f.outcome == "flying" and f.steps < 120:
        assert len(f.info()["pending"]) == 3
        planned.append(p.planning_state(f.info()))
        f.step(p.act(None, f.info()))
        poses.append((f.pose.x_m, f.pose.y_m, f.pose.heading_rad))
    # the state planned from at tick t is the pose after tick t + 2, when the queue of tick t has been flown
    assert len(planned) == 120
    for t in range(len(planned) - 3):
        assert planned[t][:3] == pytest.approx(poses[t + 2], abs=1e-9)
        assert planned[t][3] == t + 3  # and the tick it will be then (moving obstacles are scored there)


def test_without_latency_the_pilot_commands_exactly_as_before():
    # before the latency queue the pilot chose from the drone's own pose, read from info as below
    cfg = Config()
    w = load_world(REPO / "worlds" / "canonical_002.yaml")
    f, p = Flight(w, cfg.sim), ScriptedPilot(w, cfg.sim, cfg.pilot)
    while f.outcome == "flying":
        info = f.info()
        assert "pending" not in info
        before = p.choose(info["x_m"], info["y_m"], math.radians(info["heading_deg"]))
        command = p.act(None, info)
        assert command == before
        f.step(command)
    assert f.outcome == "success"
