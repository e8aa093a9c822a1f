import math

import numpy as np
import pytest
from conftest import REPO
from gymnasium.utils.env_checker import check_env

from avoidcli import LEFT, RIGHT, STRAIGHT
from avoidcli.config import SimConfig
from avoidcli.formats.world import Obstacle, load_world
from avoidcli.sim.env import CRASH, SUCCESS, TIMEOUT, AvoidEnv, Flight, step_heading
from avoidcli.sim.worldgen import make_env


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
    from avoidcli.sim.env import Pose
    from avoidcli.sim.render import Renderer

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
    from avoidcli.sim.env import Pose
    from avoidcli.sim.render import Renderer
    from avoidcli.stages import gen_world

    cfg = from_dict(
        Config, apply_overrides({}, ["gen_world.test.length_m=400", "sim.camera.width=32", "sim.camera.height=32"])
    )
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


# ------------------------------------------------------------ env without a world file
def _gen_world_file(tmp_path, kind: str, index: int):
    from avoidcli.config import Config
    from avoidcli.stages import gen_world

    cfg = Config()
    gen_world.run(cfg, tmp_path, kinds=(kind,), count=index + 1, progress=False)
    return load_world(tmp_path / f"{kind}_s{cfg.gen_world.seed}_{index:03d}.yaml")


def test_with_no_world_file_each_reset_flies_gen_worlds_world_of_that_index(tmp_path):
    import gymnasium as gym

    import avoidcli  # noqa: F401  (registers avoid/Avoid-v0)

    env = gym.make("avoid/Avoid-v0", overrides=["sim.camera.width=32", "sim.camera.height=32"])
    check_env(env.unwrapped)
    obs, info = env.reset(seed=1)
    # the world of reset(seed=1) is gen-world's test corridor of index 1, byte for byte
    assert info["world_sha256"] == _gen_world_file(tmp_path, "test", 1).sha256
    again, info2 = env.reset(seed=1)
    assert np.array_equal(obs, again) and info2 == info
    assert env.reset(seed=2)[1]["world_sha256"] != info["world_sha256"]
    # a reset without a seed draws the next world from the env's rng: the same sequence after the same seed
    env.reset(seed=5)
    seq = [env.reset()[1]["world_sha256"] for _ in range(2)]
    env.reset(seed=5)
    assert [env.reset()[1]["world_sha256"] for _ in range(2)] == seq and len(set(seq)) == 2
    _, r, term, trunc, info = env.step(STRAIGHT)
    assert info["is_success"] is False and info["is_crash"] is (info["outcome"] == CRASH)
    env.close()
    arena = gym.make("avoid/Avoid-v0", kind="train", overrides=["sim.camera.width=32", "sim.camera.height=32"])
    assert arena.reset(seed=0)[1]["world_sha256"] == _gen_world_file(tmp_path, "train", 0).sha256
    arena.close()
    with pytest.raises(ValueError, match="kind must be one of"):
        make_env(kind="tests")


def test_start_jitter_comes_from_the_envs_own_rng_so_automatic_resets_keep_it(world):
    env = AvoidEnv(world, small_sim(), "rgb_array", start_jitter=(2.0, 30.0), channels_first=True)
    assert env.observation_space.shape == (3, 32, 32)
    obs, a = env.reset(seed=3)
    assert obs.shape == (3, 32, 32) and env.render().shape == (32, 32, 3)
    assert np.array_equal(obs, env.render().transpose(2, 0, 1))
    b = env.reset()[1]  # as a vector env's automatic reset calls it: no options
    assert (a["y_m"], a["heading_deg"]) != (b["y_m"], b["heading_deg"])
    assert env.reset(seed=3)[1] == a  # the same seed, the same start
    assert abs(a["y_m"] - world.start_y_m) <= 2.0 and abs(a["heading_deg"] - world.start_heading_deg) <= 30.0
    env.close()


def test_vector_envs_find_the_env_in_their_worker_processes():
    import gymnasium as gym

    import avoidcli  # noqa: F401

    if not hasattr(gym, "make_vec") or int(gym.__version__.split(".")[0]) < 1:
        pytest.skip(f"gym.make_vec's vectorization_mode needs gymnasium 1.x (here {gym.__version__})")
    small = ["sim.camera.width=32", "sim.camera.height=32"]
    runs = []
    for mode in ("async", "sync"):
        envs = gym.make_vec("avoid/Avoid-v0", num_envs=4, vectorization_mode=mode, overrides=small)
        obs, infos = envs.reset(seed=0)
        assert obs.shape == (4, 32, 32, 3) and len(set(infos["world_sha256"])) == 4
        for _ in range(3):
            obs, rew, term, trunc, infos = envs.step(np.full(4, STRAIGHT))
        runs.append(obs)
        envs.close()
    assert np.array_equal(runs[0], runs[1])  # worker processes fly what the main process flies


def test_the_network_view_is_the_clip_eval_assembles(world):
    from avoidcli.sim.observation import ClipBuffer
    from avoidcli.sim.wrappers import NetworkView

    env = NetworkView(AvoidEnv(world, small_sim()), clip_length=4, image_size=(16, 16))
    raw = AvoidEnv(world, small_sim())
    buf = ClipBuffer(4, (16, 16))
    clip, _ = env.reset(seed=0)
    want = buf.push(raw.reset(seed=0)[0])
    assert clip.shape == (4, 16, 16) and env.observation_space.contains(clip) and np.array_equal(clip, want)
    for a in (LEFT, LEFT, RIGHT, STRAIGHT, STRAIGHT):
        clip = env.step(a)[0]
        want = buf.push(raw.step(a)[0])
        assert np.array_equal(clip, want)
    assert not np.array_equal(clip[0], clip[-1])
    with pytest.raises(ValueError, match="channels-last"):
        NetworkView(AvoidEnv(world, small_sim(), channels_first=True))
    env.close(), raw.close()


def test_the_env_flies_a_world_or_draws_them_never_both():
    from avoidcli.formats.world import load_world as lw

    w = lw(REPO / "worlds" / "canonical_000.yaml")
    with pytest.raises(ValueError, match="not both or neither"):
        AvoidEnv()
    with pytest.raises(ValueError, match="not both or neither"):
        AvoidEnv(w, world_source=lambda i: w)


# ------------------------------------------------------------------- turn rate
def _held_left(world, sim: SimConfig, seconds: float) -> Flight:
    f = Flight(world, sim)
    for _ in range(int(round(seconds * sim.control_hz))):
        f.step(LEFT)
    return f


def test_the_turn_rate_is_a_physical_rate_whatever_the_control_rate(world):
    from avoidcli.config import load_config, to_dict

    unset = load_config(None, [])
    assert "turn_rate_dps" not in to_dict(unset)["sim"] and unset.sim.turn_step_deg == unset.sim.heading_step_deg
    # the paper's rate stated as a rate: 3 degrees per tick at 15 Hz is 45 degrees per second, the same flight
    stated = load_config(None, ["sim.turn_rate_dps=45"])
    assert to_dict(stated)["sim"]["turn_rate_dps"] == 45.0 and stated.sim.turn_step_deg == 3.0
    a, b = _held_left(world, unset.sim, 0.4), _held_left(world, stated.sim, 0.4)
    assert (a.pose.x_m, a.pose.y_m, a.pose.heading_rad) == (b.pose.x_m, b.pose.y_m, b.pose.heading_rad)
    # a third of a second of left turns 15 degrees at 15 Hz and at 30 Hz, at 2 m/s and at 4 m/s
    for hz, speed in ((15.0, 2.0), (30.0, 2.0), (30.0, 4.0)):
        f = _held_left(world, small_sim(turn_rate_dps=45.0, control_hz=hz, speed_mps=speed), 1 / 3)
        assert math.degrees(f.pose.heading_rad) == pytest.approx(15.0)
    # without a rate the step is per tick: twice the control rate, twice the rate
    f = _held_left(world, small_sim(control_hz=30.0), 1 / 3)
    assert math.degrees(f.pose.heading_rad) == pytest.approx(30.0)


def test_a_turn_rate_beyond_the_heading_limit_per_tick_is_refused():
    from avoidcli.config import ConfigError, load_config

    with pytest.raises(ConfigError, match="sim.turn_rate_dps"):
        load_config(None, ["sim.turn_rate_dps=1000"])
    with pytest.raises(ConfigError, match="sim.turn_rate_dps"):
        load_config(None, ["sim.turn_rate_dps=-5"])
