"""Moving obstacles (avoidcli/formats/motion.py, Geometry.at, worldgen.draw_motion): a position that is a
function of time alone, the world file's version 3 round trip, the collision check and the camera at each
tick, the scripted pilot planning against where the obstacles will be, and the same flights everywhere."""

import math

import numpy as np
import pytest
from conftest import REPO, tiny_config

from avoidcli import STRAIGHT
from avoidcli.config import ConfigError, load_config, to_dict
from avoidcli.formats.motion import Motion
from avoidcli.formats.world import Obstacle, World, WorldError, load_world, world_from_dict
from avoidcli.sim.env import CRASH, SUCCESS, AvoidEnv, Flight
from avoidcli.sim.pilots import ScriptedPilot, StraightPilot, fly_scripted
from avoidcli.sim.pose import Pose
from avoidcli.sim.render import Renderer
from avoidcli.sim.worldgen import generate_world, place_world
from avoidcli.util.plots import topdown

GREY = (0.2, 0.2, 0.2)


def crossing(y0=-3.5, direction=1, speed=1.0, x=10.0) -> World:
    """A 30 m corridor with one cylinder going across it: from y0 at time 0 it reaches the axis (y = 0)
    when a straight flight from the start at 2 m/s reaches its x (x = 10: 4 s in)."""
    ob = Obstacle("cylinder", x, y0, 2.5, GREY, radius_m=0.5, motion=Motion(-4.0, 4.0, speed, direction))
    return World("crossing", "test", 30.0, 10.0, 2.0, 0.0, 0.0, 27.0, [ob])


def still(world: World, t_s: float = 0.0) -> World:
    """``world`` with every obstacle standing where it is at ``t_s``."""
    obs = [
        Obstacle(o.shape, o.x_m, o.y_at(t_s), o.height_m, o.rgb, o.radius_m, o.size_x_m, o.size_y_m)
        for o in world.obstacles
    ]
    return World(world.name, world.kind, world.length_m, world.width_m, 2.0, 0.0, 0.0, world.goal_x_m, obs)


# ------------------------------------------------------------------------ position as a function of time
def test_a_moving_obstacle_goes_back_and_forth_at_its_speed():
    o = crossing().obstacles[0]
    assert [o.y_at(t) for t in (0.0, 1.0, 3.5, 7.5, 8.5, 15.5, 16.0, 23.5)] == [
        -3.5,
        -2.5,
        0.0,
        4.0,
        3.0,
        -4.0,
        -3.5,
        4.0,
    ]
    down = crossing(direction=-1).obstacles[0]
    assert [down.y_at(t) for t in (0.0, 0.5, 1.0)] == [-3.5, -4.0, -3.5]  # turns at its lower end
    t = np.linspace(0, 40, 401)
    ys = np.array([o.y_at(float(s)) for s in t])
    assert ys.min() >= -4.0 and ys.max() <= 4.0 and np.abs(np.diff(ys)).max() <= 1.0 * 0.1 + 1e-12
    assert o.y_at(3.0) == o.y_at(3.0 + 16.0)  # a round trip of 2 * span / speed seconds


def test_the_geometry_at_a_time_and_per_point_times_agree():
    w = crossing()
    g = w.geometry()
    x, y = np.array([[10.0, 10.0, 9.0]]), np.array([[0.0, -1.0, 2.0]])
    times = np.array([0.0, 3.5, 9.25])
    per_point = g.signed_distance(x, y, t=times)[0]
    one_by_one = [float(g.at(float(s)).signed_distance(np.array(a), np.array(b))) for a, b, s in zip(x[0], y[0], times)]
    assert per_point.tolist() == one_by_one
    assert one_by_one[1] == 0.5  # at 3.5 s the cylinder (r 0.5) stands on the axis: (10, -1) is 1 m from its centre
    assert g.at(3.5).shapes[0, 1] == 0.0 and g.shapes[0, 1] == -3.5  # without a time: where it stood at 0
    static = still(w).geometry()
    assert static.at(7.0) is static and static.motion is None


# ------------------------------------------------------------------------------------ world file
def test_old_world_files_load_and_write_the_same_bytes():
    for path in sorted((REPO / "worlds").glob("*.yaml")):
        if path.name == "manifest.json":
            continue
        w = load_world(path)
        assert not w.moving and w.to_yaml() == path.read_text()


def test_a_moving_obstacle_round_trips_as_version_3():
    w = crossing()
    d = w.to_dict()
    assert d["version"] == 3 and d["obstacles"][0]["motion"] == {
        "y_lo_m": -4.0,
        "y_hi_m": 4.0,
        "speed_mps": 1.0,
        "direction": 1,
    }
    back = world_from_dict(d, "test")
    assert back.to_yaml() == w.to_yaml() and back.obstacles[0].motion == w.obstacles[0].motion
    assert world_from_dict(still(w).to_dict(), "test").to_dict()["version"] == 1


@pytest.mark.parametrize(
    "motion, says",
    [
        ({"y_lo_m": 2.0, "y_hi_m": 1.0, "speed_mps": 1.0, "direction": 1}, "y_lo_m < y_hi_m"),
        ({"y_lo_m": -6.0, "y_hi_m": 4.0, "speed_mps": 1.0, "direction": 1}, "within the walls"),
        ({"y_lo_m": -1.0, "y_hi_m": 4.0, "speed_mps": 1.0, "direction": 1}, "must hold the obstacle's y_m"),
        ({"y_lo_m": -4.0, "y_hi_m": 4.0, "speed_mps": 0.0, "direction": 1}, "speed_mps"),
        ({"y_lo_m": -4.0, "y_hi_m": 4.0, "speed_mps": 1.0, "direction": 0}, "direction"),
        ({"y_lo_m": -4.0, "y_hi_m": 4.0, "speed_mps": 1.0}, "direction"),
        ({"y_lo_m": -4.0, "y_hi_m": "x", "speed_mps": 1.0, "direction": 1}, "y_hi_m"),
        ({"y_lo_m": -4.0, "y_hi_m": 4.0, "speed_mps": 1.0, "direction": 1, "amplitude": 2}, "amplitude"),
        ("fast", "must be a mapping"),
    ],
)
def test_a_bad_motion_is_one_line_naming_its_field(motion, says):
    d = crossing().to_dict()
    d["obstacles"][0]["motion"] = motion
    with pytest.raises(WorldError) as e:
        world_from_dict(d, "w.yaml")
    assert says in str(e.value) and "obstacles[0].motion" in str(e.value) and "\n" not in str(e.value)


# ------------------------------------------------------------------------------ collision, camera
def test_a_crash_against_a_moving_obstacle_that_a_static_check_would_miss():
    sim = load_config(None, []).sim
    moving = fly_scripted(crossing(), sim, StraightPilot())
    assert moving.outcome == CRASH and abs(moving.xy[-1][0] - 10.0) < 1.0  # where the cylinder crossed
    assert fly_scripted(still(crossing()), sim, StraightPilot()).outcome == SUCCESS  # at its place at time 0
    # the crash tick's clearance is the static geometry's at that tick's time
    f = Flight(crossing(), sim)
    while f.outcome == "flying":
        f.step(STRAIGHT)
    at = still(crossing(), f.t_s).geometry().point_distance(f.pose.x_m, f.pose.y_m) - sim.drone_radius_m
    assert f.clearance_m == at and f.clearance_m <= 0 and f.info()["t_s"] == f.steps / sim.control_hz


def test_the_camera_sees_a_moving_obstacle_where_it_is():
    sim = load_config(None, ["sim.camera.width=32", "sim.camera.height=32"]).sim
    pose = Pose(4.0, 0.0, 0.0)
    moving = Renderer(crossing(), sim)
    try:
        frames = {}
        for t in (0.0, 3.5):
            moving.move_obstacles(t)
            frames[t] = moving.render(pose)
        assert not np.array_equal(frames[0.0], frames[3.5])  # it moved into the middle of the view
        for t in (0.0, 3.5):  # exactly the picture of a world with it standing there
            placed = Renderer(still(crossing(), t), sim)
            try:
                assert np.array_equal(placed.render(pose), frames[t])
            finally:
                placed.close()
    finally:
        moving.close()


def test_the_env_moves_the_obstacle_each_tick():
    sim = load_config(None, ["sim.camera.width=32", "sim.camera.height=32"]).sim
    env, fixed = AvoidEnv(crossing(), sim), AvoidEnv(still(crossing()), sim)
    try:
        a, _ = env.reset(seed=0)
        b, _ = fixed.reset(seed=0)
        assert np.array_equal(a, b)  # at tick 0 both stand at their start
        for _ in range(20):
            a, *_ = env.step(STRAIGHT)
            b, *_ = fixed.step(STRAIGHT)
        assert not np.array_equal(a, b)
    finally:
        env.close()
        fixed.close()


def test_the_picture_draws_a_moving_obstacles_path():
    w = crossing()
    img, to_px = topdown(w)
    x, y = to_px(10.0, 3.8)  # on the path, far from where the obstacle stands at time 0
    assert not np.array_equal(img[int(y), int(x)], topdown(still(w))[0][int(y), int(x)])


def test_the_exporters_refuse_episodes_among_moving_obstacles():
    from avoidcli.errors import AvoidError
    from avoidcli.integrations.minari_export import final_frame

    sim = load_config(None, []).sim
    with pytest.raises(AvoidError, match="moving obstacles"):
        final_frame(crossing(), sim, np.array([2.0, 0.0, 0.0]), STRAIGHT)


# ------------------------------------------------------------------------------- scripted pilot
def test_the_scripted_pilot_plans_against_where_the_obstacle_will_be():
    sim, w = load_config(None, []).sim, crossing()
    pilot = ScriptedPilot(w, sim)
    straight = pilot.first == STRAIGHT
    assert pilot.costs(2.0, 0.0, 0.0, step=0)[straight].min() >= 100  # straight meets it at x = 10
    assert ScriptedPilot(still(w), sim).costs(2.0, 0.0, 0.0)[straight].min() < 100  # not where it stands now
    assert pilot.choose(2.0, 0.0, 0.0, step=0) != STRAIGHT
    flown = fly_scripted(w, sim, pilot)
    assert flown.outcome == SUCCESS and flown.flight.min_clearance_m > 0


def test_a_static_worlds_plan_does_not_depend_on_the_time():
    sim = load_config(None, []).sim
    w = load_world(REPO / "worlds" / "canonical_000.yaml")
    pilot = ScriptedPilot(w, sim)
    for x, y, h in [(10.0, 0.5, 0.1), (30.0, -1.0, -0.3)]:
        assert pilot.costs(x, y, h).tolist() == pilot.costs(x, y, h, step=123).tolist()


def test_the_scripted_pilot_crosses_raw_worlds_with_moving_obstacles(tmp_path):
    cfg = tiny_config(tmp_path, "gen_world.test.moving_share=0.5", "gen_world.test.moving_speed_mps=[0.8,1.5]")
    crossed = movers = 0
    for i in range(6):
        w = place_world(cfg.gen_world.test, "test", f"raw_{i}", 7, i, 0)  # before the crossability filter
        movers += sum(o.motion is not None for o in w.obstacles)
        crossed += fly_scripted(w, cfg.sim, ScriptedPilot(w, cfg.sim, cfg.pilot)).outcome == SUCCESS
    assert movers >= 6 and crossed == 6


# -------------------------------------------------------------------------- gen-world, determinism
def test_gen_world_draws_moving_obstacles_clear_of_the_start_and_of_each_other(tmp_path):
    cfg = tiny_config(tmp_path, "gen_world.test.moving_share=1", "gen_world.test.length_m=60")
    arena = cfg.gen_world.test
    for i in range(4):
        w = generate_world(cfg, "test", f"t{i}", 0, i).world
        assert w.moving and w.generator["moving_share"] == 1
        assert all(o.x_m >= arena.start_x_m + arena.start_clear_m for o in w.obstacles)
        for t in np.arange(0.0, 30.0, 0.25):
            for a in w.obstacles:
                for b in w.obstacles:
                    if a is b or (a.motion is None and b.motion is None):
                        continue
                    gap_x = abs(a.x_m - b.x_m) - half(a, 0) - half(b, 0)
                    gap_y = abs(a.y_at(t) - b.y_at(t)) - half(a, 1) - half(b, 1)
                    assert max(gap_x, gap_y) >= arena.min_gap_m - 1e-3
        for o in w.obstacles:
            if o.motion is not None:
                assert o.motion.span_m >= 1.0 and arena.moving_speed_mps[0] <= o.motion.speed_mps


def half(o: Obstacle, axis: int) -> float:
    return o.radius_m if o.shape == "cylinder" else (o.size_x_m, o.size_y_m)[axis] / 2


def test_moving_worlds_are_deterministic_and_off_keeps_the_old_worlds(tmp_path):
    on = tiny_config(tmp_path, "gen_world.test.moving_share=0.5")
    off = tiny_config(tmp_path, "gen_world.test.moving_share=0")
    plain = tiny_config(tmp_path)
    a, b = generate_world(on, "test", "t", 0, 1).world, generate_world(on, "test", "t", 0, 1).world
    assert a.to_yaml() == b.to_yaml() and a.moving
    fa, fb = (fly_scripted(w, on.sim, ScriptedPilot(w, on.sim, on.pilot)) for w in (a, b))
    assert fa.actions == fb.actions and fa.xy == fb.xy
    assert (
        generate_world(off, "test", "t", 0, 1).world.to_yaml()
        == generate_world(plain, "test", "t", 0, 1).world.to_yaml()
    )
    assert "moving_share" not in to_dict(off.gen_world.test) and to_dict(off) == to_dict(plain)


@pytest.mark.parametrize(
    "override, field",
    [
        ("gen_world.test.moving_share=1.5", "moving_share"),
        ("gen_world.test.moving_speed_mps=[2,1]", "moving_speed_mps"),
    ],
)
def test_a_bad_moving_setting_is_one_line(override, field):
    with pytest.raises(ConfigError) as e:
        load_config(None, [override])
    assert field in str(e.value) and "\n" not in str(e.value)


# ------------------------------------------------------------------------------ lockstep backends
@pytest.mark.parametrize("backend", ["shares", "pipelined"])
def test_every_lockstep_backend_flies_moving_worlds_the_same(data, backend, tmp_path):
    from avoidcli.learn.policies import NetworkPolicy
    from avoidcli.sim import lockstep

    cfg, tmp = data
    net = NetworkPolicy(tmp / "train" / "checkpoint.pt")
    moving = tiny_config(tmp_path, "gen_world.test.moving_share=1", "gen_world.test.moving_speed_mps=[1,2]")
    worlds = [generate_world(moving, "test", f"m{i}", 3, i).world for i in range(3)] + [crossing()]
    assert all(w.moving for w in worlds)

    class InMemory:  # no file a worker could load: the pipelined backend's network decides here
        clip_length, image_size = net.clip_length, net.image_size
        heading_input = getattr(net, "heading_input", False)

        def act(self, clips, heading=None):
            return net.act(clips, heading)

    alone, _ = lockstep.fly_lockstep(net, worlds, cfg.sim, batch_size=4, progress=False, backend="together")
    policy = InMemory() if backend == "pipelined" else net
    other, _ = lockstep.fly_lockstep(policy, worlds, cfg.sim, batch_size=3, progress=False, workers=2, backend=backend)
    dt = 1.0 / cfg.sim.control_hz
    assert [r.row(dt) for r in other] == [r.row(dt) for r in alone]
    assert [r.actions for r in other] == [r.actions for r in alone] and [r.poses for r in other] == [
        r.poses for r in alone
    ]
    assert all(np.array_equal(np.stack(a.views), np.stack(b.views)) for a, b in zip(other, alone))
    assert math.isfinite(alone[0].min_clearance_m)
