"""The simulator's harder settings (avoidcli/sim/sensor.py, the latency queue in Flight): each effect does
what its field says, off gives the old frames byte for byte, the same seed the same frames, and every
lockstep backend the same flights."""

import math

import numpy as np
import pytest
from conftest import REPO
from gymnasium.utils.env_checker import check_env

from avoidcli import LEFT, RIGHT, STRAIGHT
from avoidcli.config import ConfigError, SimConfig, dump_config, load_config, to_dict
from avoidcli.formats.world import load_world
from avoidcli.sim.env import AvoidEnv, Flight
from avoidcli.sim.pilots import ScriptedPilot, fly_scripted
from avoidcli.sim.pose import Pose
from avoidcli.sim.render import Renderer
from avoidcli.sim.sensor import Sensor, fogged

EVERYTHING = [
    "sim.sensor.read_noise_std=3",
    "sim.sensor.shot_noise=0.5",
    "sim.sensor.motion_blur_samples=3",
    "sim.sensor.gain_range=[0.8,1.2]",
    "sim.sensor.gamma_range=[0.8,1.25]",
    "sim.sensor.drop_prob=0.2",
    "sim.fog_visibility_m=20",
    "sim.latency_ticks=2",
]


@pytest.fixture(scope="module")
def world():
    return load_world(REPO / "worlds" / "canonical_000.yaml")


def sim_with(*overrides: str) -> SimConfig:
    return load_config(None, ["sim.camera.width=32", "sim.camera.height=32", *overrides]).sim


def flown(world, sim, commands, seed=0):
    """The frames, headings and depth scans of ``commands`` flown from the start (stops if the flight ends)."""
    env = AvoidEnv(world, sim)
    obs, info = env.reset(seed=seed)
    frames, headings, scans = [obs], [info["heading_deg"]], [env.depth_scan()]
    for c in commands:
        obs, _, term, trunc, info = env.step(c)
        frames.append(obs)
        headings.append(info["heading_deg"])
        scans.append(env.depth_scan())
        if term or trunc:
            break
    env.close()
    return frames, headings, scans


TURNS = [LEFT] * 6 + [STRAIGHT] * 3 + [RIGHT] * 8 + [STRAIGHT] * 3


# ------------------------------------------------------------------------ off: the old bytes
def test_off_gives_the_renderers_frames_byte_for_byte(world):
    sim = sim_with()
    frames, _, _ = flown(world, sim, TURNS)
    flight, renderer = Flight(world, sim), Renderer(world, sim)
    expected = [renderer.render(flight.pose)]
    for c in TURNS:
        flight.step(c)
        expected.append(renderer.render(flight.pose))
    renderer.close()
    assert all(a.tobytes() == b.tobytes() for a, b in zip(frames, expected))
    # set to their off values explicitly: the same frames, and the written config does not name them
    off = sim_with("sim.latency_ticks=0", "sim.fog_visibility_m=0", "sim.sensor.drop_prob=0")
    assert all(a.tobytes() == b.tobytes() for a, b in zip(flown(world, off, TURNS)[0], frames))
    written = to_dict(load_config(None, ["sim.sensor.drop_prob=0", "sim.latency_ticks=0"]))["sim"]
    assert not {"latency_ticks", "fog_visibility_m", "fog_grey", "sensor"} & set(written)


def test_a_set_option_is_written_and_read_back():
    cfg = load_config(None, ["sim.latency_ticks=2", "sim.sensor.read_noise_std=4"])
    written = to_dict(cfg)["sim"]
    assert written["latency_ticks"] == 2 and written["sensor"]["read_noise_std"] == 4.0
    assert "fog_visibility_m" not in written  # still off
    import yaml

    from avoidcli.config import Config, from_dict

    assert from_dict(Config, yaml.safe_load(dump_config(cfg))) == cfg


# ------------------------------------------------------------------------ determinism
def test_the_same_seed_gives_the_same_frames_another_seed_others(world):
    sim = sim_with(*EVERYTHING)
    a, ha, _ = flown(world, sim, TURNS, seed=5)
    b, hb, _ = flown(world, sim, TURNS, seed=5)
    c, _, _ = flown(world, sim, TURNS, seed=6)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(a, b)) and ha == hb
    assert any(x.tobytes() != y.tobytes() for x, y in zip(a, c))


def test_check_env_passes_with_every_option_on(world):
    env = AvoidEnv(world, sim_with(*EVERYTHING))
    check_env(env, skip_render_check=False)
    env.close()


# ------------------------------------------------------------------------ each effect
def test_read_noise_has_the_configured_std(world):
    std = 6.0
    clean, _, _ = flown(world, sim_with(), TURNS)
    noisy, _, _ = flown(world, sim_with(f"sim.sensor.read_noise_std={std}"), TURNS)
    diff = np.concatenate([(n.astype(float) - c)[(c > 30) & (c < 225)] for n, c in zip(noisy, clean)])
    assert abs(diff.mean()) < 0.3 and abs(diff.std() - std) < 0.05 * std  # rounding adds 1/12 of a level^2
    # independent per pixel: neighbouring pixels' noise uncorrelated
    d = noisy[3].astype(float) - clean[3]
    assert abs(np.corrcoef(d[:, :-1].ravel(), d[:, 1:].ravel())[0, 1]) < 0.1


def test_shot_noise_grows_with_the_signal():
    sensor = Sensor(sim_with("sim.sensor.shot_noise=2"))
    sensor.start("ab" * 32, 0, Pose(2.0, 0.0, 0.0))
    rng = np.random.default_rng(0)
    for level in (20.0, 80.0, 200.0):
        out = sensor._develop(np.full((64, 64, 3), level), rng).astype(float)
        assert abs(out.mean() - level) < 0.5
        assert abs(out.var() - 2 * level) < 0.1 * 2 * level  # variance shot_noise * L: Poisson counts


def test_dropped_frames_repeat_the_last_frame_exactly(world):
    sim = sim_with("sim.sensor.drop_prob=0.4", "sim.sensor.read_noise_std=2")  # noise: no two live frames alike
    frames, _, scans = flown(world, sim, [STRAIGHT] * 80)
    repeats = [np.array_equal(a, b) for a, b in zip(frames, frames[1:])]
    assert 0.25 < np.mean(repeats) < 0.55
    # a dropped tick's depth scan is still the true pose's (a privileged target, not the picture)
    clean_scans = flown(world, sim_with(), [STRAIGHT] * 80)[2]
    assert all(np.array_equal(a, b) for a, b in zip(scans, clean_scans))


def test_fog_thins_far_contrast_more_than_near(world):
    sim = sim_with("sim.fog_visibility_m=10", "sim.fog_grey=0.7")
    renderer = Renderer(world, sim)
    clean = renderer.render(Pose(2.0, 0.5, 0.2)).astype(float)
    d = renderer.distance_m()
    sensor = Sensor(sim)
    sensor.start(world.sha256, 0, Pose(2.0, 0.5, 0.2))
    foggy = sensor.capture(renderer, Pose(2.0, 0.5, 0.2)).astype(float)
    grey = 255 * 0.7
    near, far = (d < 3)[:, :, None] & (np.abs(clean - grey) > 30), (d > 8)[:, :, None] & (np.abs(clean - grey) > 30)
    kept = np.abs(foggy - grey) / np.maximum(np.abs(clean - grey), 1e-9)
    assert near.any() and far.any() and kept[near].mean() > 2 * kept[far].mean()
    # Koschmieder: exactly exp(-3 d / V) of the contrast, to the grey level's rounding
    assert np.abs(foggy - np.rint(fogged(clean, d, 10.0, 0.7))).max() == 0
    assert np.exp(-3 * 10.0 / 10.0) == pytest.approx(0.05, abs=0.001)  # 5% at the visibility range
    # the distances are the depth scan's along each ray: the middle rows' nearest within the ray's slant
    scan = renderer.depth_scan()
    mid = sim.camera.height // 2
    axial = np.minimum(d[mid - 1 : mid + 1].min(axis=0), sim.camera.far_m)
    assert np.all(axial >= scan - 1e-3) and np.all(axial <= scan * 1.5 + 1e-3)
    renderer.close()


def test_motion_blur_smooths_along_the_motion(world):
    turn = [LEFT] * 12
    clean, _, _ = flown(world, sim_with(), turn)
    blurred, _, scans = flown(world, sim_with("sim.sensor.motion_blur_samples=6"), turn)

    def grad(frames, axis):
        return sum((np.diff(f.astype(float), axis=axis) ** 2).sum() for f in frames[4:])  # edge energy

    # a yaw sweeps the picture sideways: edges across x soften far more than edges across y
    along_x, along_y = grad(blurred, 1) / grad(clean, 1), grad(blurred, 0) / grad(clean, 0)
    assert along_x < 0.75 and along_x < along_y - 0.1
    assert all(np.array_equal(a, b) for a, b in zip(scans, flown(world, sim_with(), turn)[2]))
    # a shutter of almost no time: the frame at the pose itself
    brief, _, _ = flown(
        world, sim_with("sim.sensor.motion_blur_samples=4", "sim.sensor.motion_blur_exposure=0.000001"), turn
    )
    assert all(np.abs(a.astype(int) - b).mean() < 0.5 for a, b in zip(brief, clean))


def test_gain_and_gamma_drift_once_per_episode(world):
    sim = sim_with("sim.sensor.gain_range=[0.5,1.5]", "sim.sensor.gamma_range=[0.6,1.6]")
    drawn = set()
    for seed in range(6):
        env = AvoidEnv(world, sim)
        env.reset(seed=seed)
        s = env.sensor
        assert 0.5 <= s.gain <= 1.5 and 0.6 <= s.gamma <= 1.6
        env.step(STRAIGHT)
        env.step(LEFT)
        assert (env.sensor.gain, env.sensor.gamma) == (s.gain, s.gamma)  # constant through the episode
        drawn.add((s.gain, s.gamma))
        env.close()
    assert len(drawn) == 6
    clean = flown(world, sim_with(), [STRAIGHT])[0][0]
    dark = flown(world, sim_with("sim.sensor.gain_range=[0.5,0.5]"), [STRAIGHT])[0][0]
    assert np.array_equal(dark, np.clip(np.rint(clean * 0.5), 0, 255).astype(np.uint8))
    curved = flown(world, sim_with("sim.sensor.gamma_range=[2,2]"), [STRAIGHT])[0][0]
    assert np.array_equal(curved, np.rint(255 * (clean / 255.0) ** 2).astype(np.uint8))


# ------------------------------------------------------------------------ latency
@pytest.mark.parametrize("k", [1, 2, 3])
def test_latency_delays_every_command_by_exactly_k_ticks(world, k):
    rng = np.random.default_rng(k)
    commands = [int(c) for c in rng.integers(0, 3, 40)]
    _, prompt, _ = flown(world, sim_with(), commands)
    _, late, _ = flown(world, sim_with(f"sim.latency_ticks={k}"), commands)
    n = min(len(prompt), len(late) - k)
    assert late[: k + 1] == [late[0]] * (k + 1)  # the first k ticks fly the start command: straight, level
    assert late[k : k + n] == prompt[:n]


def test_latency_holds_for_the_scripted_flight_too(world):
    sim = sim_with("sim.latency_ticks=2")
    done = fly_scripted(world, sim, ScriptedPilot(world, sim, None))
    again = Flight(world, sim)
    for c in done.actions:
        again.step(c)
    assert (again.pose.x_m, again.pose.y_m) == done.xy[-1]
    prompt = Flight(world, sim_with())
    for c in done.actions[:-2]:
        prompt.step(c)
    heading = math.degrees(prompt.pose.heading_rad)
    assert heading == pytest.approx(math.degrees(again.pose.heading_rad))  # the last two never steered


# ------------------------------------------------------------------------ config checks
@pytest.mark.parametrize(
    "override, field",
    [
        ("sim.sensor.read_noise_std=-1", "sim.sensor.read_noise_std"),
        ("sim.sensor.shot_noise=300", "sim.sensor.shot_noise"),
        ("sim.sensor.motion_blur_samples=1", "sim.sensor.motion_blur_samples"),
        ("sim.sensor.motion_blur_exposure=0", "sim.sensor.motion_blur_exposure"),
        ("sim.sensor.gain_range=[1.2,0.8]", "sim.sensor.gain_range"),
        ("sim.sensor.gamma_range=[0,1]", "sim.sensor.gamma_range"),
        ("sim.sensor.drop_prob=1", "sim.sensor.drop_prob"),
        ("sim.fog_visibility_m=-5", "sim.fog_visibility_m"),
        ("sim.fog_grey=2", "sim.fog_grey"),
        ("sim.latency_ticks=4", "sim.latency_ticks"),
        ("sim.sensor.drop_prb=0.1", "sim.sensor.drop_prob"),
    ],
)
def test_a_bad_value_is_one_line_naming_its_field(override, field):
    with pytest.raises(ConfigError) as e:
        load_config(None, [override])
    assert field in str(e.value) and "\n" not in str(e.value)


# ------------------------------------------------------------------------ lockstep backends
@pytest.mark.parametrize("backend", ["shares", "pipelined"])
def test_every_lockstep_backend_flies_the_same_with_every_option_on(data, backend):
    """With noise, blur, drift, drops, fog and latency on, a world's frames depend on its world, seed and
    tick only: every backend flies what ``together`` flies, the same views and commands."""
    import copy

    from avoidcli.formats.world import load_worlds
    from avoidcli.learn.policies import NetworkPolicy
    from avoidcli.sim import lockstep

    cfg, tmp = data
    sim = copy.deepcopy(load_config(None, EVERYTHING).sim)
    sim.camera = copy.deepcopy(cfg.sim.camera)
    net = NetworkPolicy(tmp / "train" / "checkpoint.pt")

    class InMemory:  # no file a worker could load: the pipelined backend's network decides here
        clip_length, image_size = net.clip_length, net.image_size
        heading_input = getattr(net, "heading_input", False)

        def act(self, clips, heading=None):
            return net.act(clips, heading)

    worlds = load_worlds(tmp / "worlds", kind="test") + load_worlds(tmp / "worlds", kind="train")
    alone, _ = lockstep.fly_lockstep(net, worlds, sim, batch_size=4, progress=False, backend="together")
    policy = InMemory() if backend == "pipelined" else net
    other, _ = lockstep.fly_lockstep(policy, worlds, sim, batch_size=3, progress=False, workers=2, backend=backend)
    dt = 1.0 / sim.control_hz
    assert [r.row(dt) for r in other] == [r.row(dt) for r in alone]
    assert [r.actions for r in other] == [r.actions for r in alone] and [r.poses for r in other] == [
        r.poses for r in alone
    ]
    assert all(np.array_equal(np.stack(a.views), np.stack(b.views)) for a, b in zip(other, alone))
    clean, _ = lockstep.fly_lockstep(net, worlds, cfg.sim, batch_size=4, progress=False, backend="together")
    assert any(not np.array_equal(np.stack(a.views), np.stack(b.views)) for a, b in zip(clean, alone))


def test_a_world_is_the_same_file_whatever_latency_is_flown_in_it(tmp_path):
    from conftest import tiny_config

    from avoidcli.sim.worldgen import generate_world

    prompt = tiny_config(tmp_path)
    late = tiny_config(tmp_path, "sim.latency_ticks=3")
    a = generate_world(prompt, "test", "t0", 0, 0).world
    b = generate_world(late, "test", "t0", 0, 0).world
    assert a.to_yaml() == b.to_yaml()


def test_the_exporters_refuse_episodes_recorded_with_the_options(world):
    from avoidcli.errors import AvoidError
    from avoidcli.integrations.minari_export import final_frame

    for option in ("sim.latency_ticks=1", "sim.fog_visibility_m=30", "sim.sensor.drop_prob=0.1"):
        with pytest.raises(AvoidError, match="cannot be exported yet"):
            final_frame(world, sim_with(option), np.array([2.0, 0.0, 0.0]), STRAIGHT)


def test_a_persons_keys_replay_under_another_sensor_not_another_latency():
    from avoidcli.formats.keys import sim_fingerprint

    plain = sim_fingerprint(sim_with())
    assert sim_fingerprint(sim_with("sim.sensor.read_noise_std=4", "sim.fog_visibility_m=30")) == plain
    assert sim_fingerprint(sim_with("sim.latency_ticks=1")) != plain
    assert sim_fingerprint(sim_with("sim.fog_visibility_m=30"), with_camera=True) != sim_fingerprint(
        sim_with(), with_camera=True
    )
