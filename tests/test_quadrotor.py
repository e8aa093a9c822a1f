"""The drone with a body (sim.dynamics quadrotor, avoidcli/sim/quadrotor.py): its physics, its controller's
documented response, the camera on the body, the wind, and the kinematic default left as it was."""

import math

import cv2
import numpy as np
import pytest
from conftest import REPO, tiny_config

from avoidcli import LEFT, STRAIGHT
from avoidcli.config import Config, ConfigError, SimConfig, from_dict, to_dict
from avoidcli.formats.episode import load_episode
from avoidcli.formats.world import load_world
from avoidcli.sim.env import AvoidEnv, Flight, advance
from avoidcli.sim.pilots import ScriptedPilot
from avoidcli.sim.pose import Pose
from avoidcli.sim.quadrotor import GRAVITY, BodyState, ClosedLoopModel, Gusts, Quadrotor
from avoidcli.sim.render import Renderer
from avoidcli.util.paths import episode_file

CANONICAL = REPO / "worlds" / "canonical_000.yaml"


def quad(**wind) -> SimConfig:
    sim = SimConfig(dynamics="quadrotor")
    for k, v in wind.items():
        setattr(sim.wind, k, v)
    return sim


def test_the_kinematic_default_writes_nothing_new_and_flies_as_before():
    assert not {"dynamics", "quadrotor", "wind"} & set(to_dict(SimConfig()))
    assert "mount_m" not in to_dict(SimConfig())["camera"]
    world = load_world(CANONICAL)
    f = Flight(world, SimConfig())
    assert f.body is None
    x, y, h = f.pose.x_m, f.pose.y_m, f.pose.heading_rad
    for command in (LEFT, LEFT, STRAIGHT):
        f.step(command)
        x, y, h = advance(x, y, h, command, math.radians(3.0), math.radians(45.0), 2.0 / 15)
        assert (f.pose.x_m, f.pose.y_m, f.pose.heading_rad) == (x, y, h) and f.pose.level
    assert "z_m" not in f.info()


def test_wind_needs_a_body():
    with pytest.raises(ConfigError, match="sim.wind.*needs sim.dynamics=quadrotor"):
        from_dict(Config, {"sim": {"wind": {"gust_std_mps": 1.0}}}, "test")
    from_dict(Config, {"sim": {"dynamics": "quadrotor", "wind": {"gust_std_mps": 1.0}}}, "test")


def test_hover_and_straight_flight_hold_the_altitude_within_a_centimetre():
    """The band docs/simulator.md states: 1 cm, hovering or at 2 m/s, still air or a 2 m/s crosswind
    gusting 1 m/s."""
    body = Quadrotor(quad())
    body.reset(Pose(0.0, 0.0, 0.0), speed_mps=0.0)
    heights = []
    for _ in range(150):  # 10 s
        body.tick(STRAIGHT, (0.0, 0.0))
        heights.append(body.p[2])
    assert max(abs(z - 1.0) for z in heights) < 0.01
    assert abs(body.p[0]) < 0.01 and abs(body.p[1]) < 0.01  # a hover stays where it is
    sim = quad(mean_mps=(0.0, 2.0), gust_std_mps=1.0)
    body, gusts = Quadrotor(sim), Gusts(sim, 1, 0)
    body.reset(Pose(0.0, 0.0, 0.0))
    for t in range(300):
        body.tick(STRAIGHT, gusts.at(t))
        assert abs(body.p[2] - 1.0) < 0.01
    assert body.p[0] == pytest.approx(40.0, abs=0.5)  # 20 s at 2 m/s


def test_the_heading_step_response_is_as_documented():
    """A 10 degree step of the heading reference (docs/simulator.md): 10-90% in at most 5 ticks, 90%
    within 6, under 1% overshoot; and under the paper's commands the heading follows its reference
    within 5 degrees (the lag of a reversal, from turning at 45 degrees a second to returning at 45), and
    within 1.5 once the reference has moved at one rate for 5 ticks, while the drone banks into the turn."""
    for speed in (0.0, 2.0, 4.0):
        body = Quadrotor(quad())
        body.reset(Pose(0.0, 0.0, 0.0), speed_mps=speed)
        body.heading_ref = math.radians(10.0)
        h = []
        for _ in range(40):
            body.tick(None, (0.0, 0.0))
            h.append(math.degrees(body.pose.heading_rad))
        t10 = next(i for i, v in enumerate(h) if v >= 1.0)
        t90 = next(i for i, v in enumerate(h) if v >= 9.0)
        assert t90 - t10 <= 5 and t90 + 1 <= 6, (speed, h[:8])
        assert max(h) < 10.1 and h[-1] == pytest.approx(10.0, abs=0.1)
    body = Quadrotor(quad())
    body.reset(Pose(0.0, 0.0, 0.0))
    rates = []
    for command in [LEFT] * 15 + [STRAIGHT] * 30:
        body.tick(command, (0.0, 0.0))
        rates.append(round(body.ref_rate, 6))
        lag = abs(math.degrees(body.heading_ref - body.pose.heading_rad))
        steady = len(rates) >= 5 and len(set(rates[-5:])) == 1
        assert lag < (1.5 if steady else 5.0), (len(rates), lag)
        if command == LEFT and body.heading_ref > math.radians(10):
            assert body.pose.roll_rad < -math.radians(3)  # a left turn banks left (right side up)
    assert abs(body.pose.heading_rad) < math.radians(0.5)


def test_a_steady_wind_drifts_a_level_body_as_the_drag_model_says():
    """With the velocity loop all but off, a hovering body in a steady crosswind w speeds up as rotor drag
    says, dv/dt = -(D / m)(v - w), D = drag_coeff_xy x the rotors' summed speed: y(t) = w (t - tau (1 -
    exp(-t / tau))), tau = m / D."""
    sim = quad(mean_mps=(0.0, 2.0))
    sim.quadrotor.velocity_gain, sim.quadrotor.velocity_integral = 1e-9, 0.0
    body, gusts = Quadrotor(sim), Gusts(sim, 1, 0)
    body.reset(Pose(0.0, 0.0, 0.0), speed_mps=0.0)
    for t in range(45):  # 3 s
        body.tick(STRAIGHT, gusts.at(t))
    tau = sim.quadrotor.mass_kg / body.drag_hover
    t = 3.0
    assert body.p[1] == pytest.approx(2.0 * (t - tau * (1 - math.exp(-t / tau))), rel=0.03)
    assert abs(body.pose.roll_rad) < 1e-3 and abs(body.p[0]) < 1e-6  # level, pushed along the wind only
    # with the controller on and trimmed for it, the drone holds its line, leaning into the wind (blowing
    # towards +y, from the drone's right: the right side down); a wind that rises while it flies pushes it
    # off its line until the PI loop has taken it out
    sim = quad(mean_mps=(0.0, 2.0))
    body = Quadrotor(sim)
    body.reset(Pose(0.0, 0.0, 0.0), wind=(0.0, 2.0))
    for _ in range(150):
        body.tick(STRAIGHT, (0.0, 2.0))
        assert abs(body.p[1]) < 0.05
    assert body.pose.roll_rad > math.radians(1)
    body.reset(Pose(0.0, 0.0, 0.0))
    ys = []
    for _ in range(150):
        body.tick(STRAIGHT, (0.0, 2.0))
        ys.append(body.p[1])
    assert 0.3 < max(ys) < 1.5 and abs(body.v[1]) < 0.05  # pushed, then held


def test_gusts_are_the_episodes_own_and_have_their_stated_spread():
    sim = quad(gust_std_mps=1.5, gust_time_s=1.0)
    a, b = Gusts(sim, 7, 3), Gusts(sim, 7, 3)
    late = [b.at(t) for t in range(500, 510)]  # asked out of order, mid-way, as a reset at a tick asks
    assert [a.at(t) for t in range(510)][500:] == late
    assert Gusts(sim, 7, 4).at(0) != a.at(0) and Gusts(sim, 8, 3).at(0) != a.at(0)
    g = np.array([a.at(t) for t in range(30000)])
    assert g.std(axis=0) == pytest.approx([1.5, 1.5], rel=0.1)
    lag = round(15 * 1.0)  # the correlation time: exp(-1) of the variance shared a gust-time apart
    corr = np.corrcoef(g[:-lag, 0], g[lag:, 0])[0, 1]
    assert corr == pytest.approx(math.exp(-1), abs=0.08)
    assert Gusts(quad(mean_mps=(1.0, -2.0)), 7, 3).at(99) == (1.0, -2.0)


def test_a_bank_rotates_the_horizon_in_the_camera_frame():
    """The camera is on the body: a frame rendered banked 15 degrees right is the level frame turned
    15 degrees counter-clockwise about its centre (the world tilts the other way), and not clockwise."""
    sim = SimConfig()
    sim.camera.width = sim.camera.height = 64
    renderer = Renderer(load_world(CANONICAL), sim)
    level = renderer.render(Pose(2.0, 0.0, 0.0, z_m=1.0)).astype(np.float32)
    banked = renderer.render(Pose(2.0, 0.0, 0.0, z_m=1.0, roll_rad=math.radians(15))).astype(np.float32)
    renderer.close()
    disc = np.hypot(*np.mgrid[-31.5:32.5, -31.5:32.5]) < 26  # the middle, where a rotation keeps pixels in frame

    def turned(deg):
        m = cv2.getRotationMatrix2D((31.5, 31.5), deg, 1.0)  # positive: counter-clockwise on screen
        return cv2.warpAffine(level, m, (64, 64), flags=cv2.INTER_LINEAR)

    err = {deg: float(np.abs(turned(deg) - banked)[disc].mean()) for deg in (15, 0, -15)}
    assert err[15] < 0.4 * err[0] and err[15] < 0.4 * err[-15], err


def test_a_level_pose_and_the_default_mount_render_the_kinematic_picture():
    sim = SimConfig()
    renderer = Renderer(load_world(CANONICAL), sim)
    a = renderer.render(Pose(5.0, 0.5, 0.1))
    sim2 = SimConfig()
    sim2.camera.mount_m = (0.0, 0.0, 0.0)
    b = renderer.render(Pose(5.0, 0.5, 0.1, z_m=1.0, roll_rad=0.0, pitch_rad=0.0))
    renderer.close()
    assert np.abs(a.astype(int) - b.astype(int)).max() <= 1  # the body's path through the same view


def test_the_pilots_model_follows_the_body():
    """The closed-loop model the scripted pilot plans with tracks the true body over a 2 s manoeuvre to
    within 10 cm (what it leaves out, the attitude loop's lag and the integrator, is small)."""
    sim = quad()
    sim.speed_mps = 3.0
    body, model = Quadrotor(sim), ClosedLoopModel(sim)
    body.reset(Pose(0.0, 0.0, 0.1))
    for _ in range(5):
        body.tick(LEFT, (0.0, 0.0))
    plan = np.array([[LEFT] * 10 + [STRAIGHT] * 20], dtype=np.int64)
    state = BodyState(body.v[0], body.v[1], body.yaw_rate, body.heading_ref)
    px, py, h_end, _ = model.rollout(plan, body.p[0], body.p[1], body.pose.heading_rad, state)
    for t, command in enumerate(plan[0]):
        body.tick(int(command), (0.0, 0.0))
        assert math.hypot(px[0, t] - body.p[0], py[0, t] - body.p[1]) < 0.10, t
    assert abs(h_end[0] - body.pose.heading_rad) < math.radians(2)


def test_the_teacher_crosses_under_dynamics_and_its_wind():
    world = load_world(CANONICAL)
    for sim in (quad(), quad(mean_mps=(0.0, 2.0), gust_std_mps=1.0)):
        f = Flight(world, sim)
        f.reset(seed=5)
        pilot = ScriptedPilot(world, sim, Config().pilot)
        while f.outcome == "flying":
            info = f.info()
            assert {"z_m", "roll_deg", "pitch_deg", "yaw_rate_dps", "heading_ref_deg", "wind_mps"} <= set(info)
            f.step(pilot.act(None, info))
        assert f.outcome == "success", f.info()


def test_latency_plans_through_the_model_under_dynamics():
    sim = quad()
    sim.latency_ticks = 2
    world = load_world(CANONICAL)
    f = Flight(world, sim)
    f.reset()
    pilot = ScriptedPilot(world, sim, Config().pilot)
    while f.outcome == "flying":
        f.step(pilot.act(None, f.info()))
    assert f.outcome == "success"


def test_the_env_under_dynamics_passes_gymnasiums_checker():
    from gymnasium.utils.env_checker import check_env

    env = AvoidEnv(CANONICAL, quad(gust_std_mps=0.5))
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=3)
    a = [env.step(LEFT)[4]["y_m"] for _ in range(5)]
    env.reset(seed=3)
    assert [env.step(LEFT)[4]["y_m"] for _ in range(5)] == a  # the same seed, the same gusts
    env.reset(seed=4)
    assert [env.step(LEFT)[4]["y_m"] for _ in range(5)] != a
    env.close()


def test_record_under_dynamics_is_the_same_with_one_and_two_workers(tmp_path):
    from avoidcli.stages import gen_world, record

    cfg = tiny_config(tmp_path, "sim.dynamics=quadrotor", "sim.wind.gust_std_mps=1.0", "record.episodes=2")
    gen_world.run(cfg, tmp_path / "worlds", progress=False)
    for workers in (1, 2):
        cfg.record.workers = workers
        record.run(cfg, tmp_path / "worlds", tmp_path / f"w{workers}", progress=False)
    for i in range(cfg.record.episodes):
        one, two = (tmp_path / f"w{w}" / episode_file(i) for w in (1, 2))
        assert one.read_bytes() == two.read_bytes()
    ep = load_episode(tmp_path / "w1" / episode_file(0))
    assert ep["attitude"].shape == (len(ep["labels"]), 3)
    assert np.abs(ep["attitude"][:, 0] - 1.0).max() < 0.02 and np.abs(ep["attitude"][:, 1]).max() > 0.01


def test_the_body_is_physical():
    """Sanity of the constants: the hover rotor speed of a 27 g Crazyflie, its thrust margin, its
    trim pitch at 2 m/s against the rotor drag."""
    sim = quad()
    body = Quadrotor(sim)
    assert body.hover_rpm == pytest.approx(math.sqrt(0.027 * GRAVITY / (4 * 3.16e-10)))
    assert 4 * body.f_max / (0.027 * GRAVITY) == pytest.approx(2.25)
    body.reset(Pose(0.0, 0.0, 0.0))
    assert 0 < body.pose.pitch_rad < math.radians(5)


def test_motion_blur_renders_along_the_bodys_attitude():
    """Under quadrotor dynamics the blur's sub-frames are rendered at the body's height and attitude, blended
    over the tick like the position; a level pair of poses blends as before."""
    from avoidcli.sim.sensor import blend_pose

    a = Pose(0.0, 0.0, 0.0, z_m=1.0, roll_rad=0.0, pitch_rad=0.04)
    b = Pose(1.0, 0.0, 0.2, z_m=1.2, roll_rad=-0.2, pitch_rad=0.04)
    mid = blend_pose(a, b, 0.5)
    assert (mid.z_m, mid.roll_rad, mid.pitch_rad) == pytest.approx((1.1, -0.1, 0.04))
    assert blend_pose(Pose(0.0, 0.0, 0.0), Pose(1.0, 0.0, 0.2), 0.5).level
    sim = SimConfig(dynamics="quadrotor")
    sim.sensor.motion_blur_samples = 2
    env = AvoidEnv(CANONICAL, sim)
    env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(LEFT)
    assert obs.shape == (64, 64, 3)
    env.close()


def test_lockstep_eval_under_gusts_is_the_same_over_two_worker_processes(data):
    """A world's gusts depend on its world and seed only: eval's backends fly the quadrotor in gusts as
    ``together`` flies it, the same commands and poses, with 1 process or 2."""
    import copy

    from avoidcli.formats.world import load_worlds
    from avoidcli.learn.policies import NetworkPolicy
    from avoidcli.sim import lockstep

    cfg, tmp = data
    sim = copy.deepcopy(cfg.sim)
    sim.dynamics = "quadrotor"
    sim.wind.mean_mps, sim.wind.gust_std_mps = (0.0, 1.0), 1.0
    net = NetworkPolicy(tmp / "train" / "checkpoint.pt")
    worlds = load_worlds(tmp / "worlds", kind="test")
    alone, _ = lockstep.fly_lockstep(net, worlds, sim, batch_size=4, progress=False, backend="together")
    other, _ = lockstep.fly_lockstep(net, worlds, sim, batch_size=3, progress=False, workers=2, backend="shares")
    assert [r.actions for r in other] == [r.actions for r in alone] and [r.poses for r in other] == [
        r.poses for r in alone
    ]
    still, _ = lockstep.fly_lockstep(net, worlds, cfg.sim, batch_size=4, progress=False, backend="together")
    assert [r.poses for r in still] != [r.poses for r in alone]  # the body and the wind fly otherwise


def test_the_teacher_plans_from_a_flight_record_without_the_bodys_state():
    """Crash forensics asks the teacher at states rebuilt from a flight's record (pose and tick): under
    quadrotor dynamics it plans those from steady flight along the heading, latency's queue included."""
    sim = quad()
    sim.latency_ticks = 1
    pilot = ScriptedPilot(load_world(CANONICAL), sim, Config().pilot)
    state = {"x_m": 2.0, "y_m": 0.0, "heading_deg": 0.0, "step": 0, "pending": (STRAIGHT,)}
    *_, body = pilot.planning_state(state)
    assert body.vx_mps == pytest.approx(sim.speed_mps) and body.yaw_rate_rad_s == 0.0
    assert pilot.act(None, state) in (0, 1, 2)
