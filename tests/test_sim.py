import math

import numpy as np
import pytest
from conftest import REPO
from gymnasium.utils.env_checker import check_env

from avoidcli import LEFT, RIGHT, STRAIGHT
from avoidcli.config import SimConfig
from avoidcli.formats.world import Obstacle, load_world
from avoidcli.sim.env import CRASH, SUCCESS, TIMEOUT, AvoidEnv, Flight, step_heading


@pytest.fixture
def world():
    return load_world(REPO / "worlds" / "train_arena_000.yaml")


def small_sim(**kw):
    sim = SimConfig(**kw)
    sim.camera.width = sim.camera.height = 32
    return sim


def test_check_env_passes(world):
    env = AvoidEnv(world, small_sim())
    check_env(env, skip_render_check=False)
    env.close()


def test_registered_with_gymnasium():
    import gymnasium as gym

    env = gym.make("avoid/Avoid-v0", world=str(REPO / "worlds" / "canonical_000.yaml"), render_mode="rgb_array")
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    assert env.render().shape == obs.shape
    env.close()


def test_observation_is_the_camera_image(world):
    env = AvoidEnv(world, small_sim())
    obs, info = env.reset(seed=0)
    assert obs.shape == (32, 32, 3) and obs.dtype == np.uint8
    assert obs.std() > 5  # a real rendered scene, not a blank frame
    for key in ("x_m", "y_m", "heading_deg", "clearance_m", "outcome"):
        assert key in info
    env.close()


def test_same_seed_same_steps(world):
    a, b = AvoidEnv(world, small_sim()), AvoidEnv(world, small_sim())
    oa, _ = a.reset(seed=3, options={"jitter": (1.0, 20.0)})
    ob, _ = b.reset(seed=3, options={"jitter": (1.0, 20.0)})
    assert np.array_equal(oa, ob)
    for act in [0, 0, 2, 1, 1, 2, 2] * 5:
        ra, rb = a.step(act), b.step(act)
        assert np.array_equal(ra[0], rb[0]) and ra[1:4] == rb[1:4] and ra[4] == rb[4]
        if ra[2] or ra[3]:
            break


def test_heading_rule_of_the_paper():
    step, limit = math.radians(3), math.radians(9)
    h = 0.0
    for _ in range(5):
        h = float(step_heading(h, LEFT, step, limit))
    assert h == pytest.approx(limit)  # capped at the limit
    h = float(step_heading(h, STRAIGHT, step, limit))
    assert h == pytest.approx(math.radians(6))  # straight returns towards 0 one step per tick
    for _ in range(5):
        h = float(step_heading(h, STRAIGHT, step, limit))
    assert h == 0.0  # and stops exactly at 0
    assert float(step_heading(0.0, RIGHT, step, limit)) == pytest.approx(-step)


def test_speed_and_rate(world):
    sim = small_sim(speed_mps=3.0, control_hz=15.0)
    f = Flight(world, sim)
    x0 = f.pose.x_m
    for _ in range(15):
        f.step(STRAIGHT)
    assert f.pose.x_m - x0 == pytest.approx(3.0)
    assert f.info()["t_s"] == pytest.approx(1.0)


def fly_straight_to_the_end(world):
    """The last (reward, terminated, info) of an episode flown straight from the start."""
    env = AvoidEnv(world, small_sim())
    env.reset(seed=0)
    while True:
        _, reward, term, trunc, info = env.step(STRAIGHT)
        if term or trunc:
            env.close()
            return reward, term, info


def test_obstacle_ahead_is_a_crash_and_goal_is_a_success(world):
    world.obstacles = [Obstacle("cylinder", world.start_x_m + 3.0, world.start_y_m, 2.5, (0.1, 0.1, 0.1), radius_m=0.5)]
    reward, term, info = fly_straight_to_the_end(world)
    assert term and info["outcome"] == CRASH and reward < 0
    world.obstacles = []
    _, _, info = fly_straight_to_the_end(world)
    assert info["outcome"] == SUCCESS and info["x_m"] >= world.goal_x_m


def test_wall_is_a_crash_and_time_limit_truncates(world):
    world.obstacles = []
    f = Flight(world, small_sim())
    while f.outcome == "flying":
        f.step(LEFT)
    assert f.outcome == CRASH and f.pose.y_m > 0
    f = Flight(world, small_sim(time_limit_factor=0.1))
    while f.outcome == "flying":
        f.step(STRAIGHT)
    assert f.outcome == TIMEOUT


def test_culling_draws_the_same_picture(world):
    from avoidcli.sim.env import Pose, Renderer

    sim = small_sim()
    sim2 = small_sim()
    sim2.camera.cull = False
    culled, full = Renderer(world, sim), Renderer(world, sim2)
    for x, y, h in [(3, 0, 0), (10, 1, 0.5), (20, -2, -0.7), (30, 0, 0.1)]:
        assert np.array_equal(culled.render(Pose(x, y, h)), full.render(Pose(x, y, h)))
    assert culled.visible(Pose(3, 0, 0)).sum() < len(culled.bodies)
    culled.close()
    full.close()


def test_a_long_map_renders_the_same_with_pooled_panels_and_culling(tmp_path):
    # 400 m: the walls and ground are drawn by a pool of panels that follows the camera
    from avoidcli.config import Config, apply_overrides, from_dict
    from avoidcli.formats.world import load_world
    from avoidcli.sim.env import Pose, Renderer
    from avoidcli.stages import gen_world

    cfg = from_dict(Config, apply_overrides({}, ["gen_world.test.length_m=400", "sim.camera.width=32", "sim.camera.height=32"]))
    gen_world.run(cfg, tmp_path, kinds=("test",), count=1, seed=3, prefix="long", progress=False)
    w = load_world(tmp_path / "long_000.yaml")
    culled = Renderer(w, cfg.sim)
    assert culled.pool < culled.n_panels
    cfg.sim.camera.cull = False
    full = Renderer(w, cfg.sim)
    for x, y, h in [(3, 0, 0), (50, 1, 0.7), (210, -2, -0.78), (333, 0, 0.1), (396, 3, 0.5), (120, 0, 0)]:
        assert np.array_equal(culled.render(Pose(x, y, h)), full.render(Pose(x, y, h))), (x, y, h)
    culled.close()
    full.close()
