import math

import numpy as np
import pytest

from avoidcli.config import Config
from avoidcli.pilots import ScriptedPilot, fly_without_camera
from avoidcli.sim import Flight, Pose
from avoidcli.world import load_world
from conftest import REPO


def test_scripted_pilot_crosses_50_fresh_test_worlds(tmp_path):
    # The bar: 100% of 50 freshly generated test worlds (quick config's test corridor),
    # generated through gen-world itself, which checks each one before writing it.
    from avoidcli import gen_world
    from avoidcli.world import load_worlds

    cfg = Config()
    gen_world.run(cfg, tmp_path, kinds=("test",), count=50, seed=4242, progress=False)
    worlds = load_worlds(tmp_path)
    assert len(worlds) == 50
    outcomes = [fly_without_camera(w, cfg.sim, cfg.pilot).outcome for w in worlds]
    assert outcomes.count("success") == 50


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
    f = fly_without_camera(w, cfg.sim, cfg.pilot, Pose(w.start_x_m, y, math.radians(heading_deg)))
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
        ok += fly_without_camera(w, cfg.sim, cfg.pilot, Pose(x, y, h)).outcome == "success"
    assert ok >= 11
