"""avoid with the field's tools: the env's expert hook, and Stable-Baselines3 policies of avoid's pilots."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import REPO

import avoidcli  # noqa: F401  (registers avoid/Avoid-v0)
from avoidcli.config import Config
from avoidcli.formats.world import load_world
from avoidcli.sim.pilots import ScriptedPilot, fly_scripted

SMALL = ["sim.camera.width=32", "sim.camera.height=32"]
SHORT = [*SMALL, "gen_world.test.length_m=30"]  # 30 m corridors: a quick episode


def test_the_envs_expert_command_is_the_scripted_pilot_flying(tmp_path):
    world = REPO / "worlds" / "canonical_001.yaml"
    env = gym.make("avoid/Avoid-v0", world=str(world), overrides=SMALL)
    _, info = env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, term, trunc, info = env.step(env.unwrapped.expert_command())
        steps, done = steps + 1, term or trunc
    cfg = Config()
    flight = fly_scripted(load_world(world), cfg.sim, ScriptedPilot(load_world(world), cfg.sim, cfg.pilot)).flight
    assert info["is_success"] and (steps, info["outcome"]) == (flight.steps, flight.outcome)
    env.close()
    # in worker processes too: Gymnasium's vector envs ask each sub-env with call()
    if int(gym.__version__.split(".")[0]) >= 1:
        envs = gym.make_vec("avoid/Avoid-v0", num_envs=2, vectorization_mode="async", overrides=SMALL)
        envs.reset(seed=0)
        commands = envs.call("expert_command")
        assert len(commands) == 2 and all(c in (0, 1, 2) for c in commands)
        envs.close()


@pytest.mark.parametrize("vec", ["dummy", "subproc"])
def test_the_scripted_pilot_and_a_checkpoint_fly_as_sb3_policies(vec):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from avoidcli.integrations.sb3 import CheckpointPolicy, ScriptedExpertPolicy
    from avoidcli.sim.wrappers import NetworkView

    cls = DummyVecEnv if vec == "dummy" else SubprocVecEnv
    outcomes = []

    def record(locals_, globals_):
        if locals_["done"]:
            outcomes.append(locals_["info"]["is_success"])

    # "avoidcli:" makes a worker process started afresh (SB3 uses forkserver) import avoidcli, which registers the env
    venv = make_vec_env("avoidcli:avoid/Avoid-v0", n_envs=2, seed=0, vec_env_cls=cls, env_kwargs={"overrides": SHORT})
    evaluate_policy(ScriptedExpertPolicy(venv), venv, n_eval_episodes=2, callback=record)
    venv.close()
    assert outcomes == [True, True]  # the teacher crosses the test corridors it is asked on
    if vec == "subproc":
        return  # the checkpoint flies in the main process either way
    ck = REPO / "models" / "quick_dagger4.pt"
    venv = make_vec_env(
        "avoidcli:avoid/Avoid-v0",
        n_envs=2,
        seed=0,
        vec_env_cls=cls,
        wrapper_class=NetworkView,
        wrapper_kwargs={"clip_length": 8, "image_size": (32, 32)},
        env_kwargs={"overrides": ["gen_world.test.length_m=30"]},
    )
    policy = CheckpointPolicy(ck, venv.observation_space)
    clip = venv.reset()
    assert np.array_equal(policy.predict(clip, deterministic=True)[0], policy.network.act(clip))
    outcomes.clear()
    evaluate_policy(policy, venv, n_eval_episodes=2, callback=record)
    assert len(outcomes) == 2  # flown to the end in closed loop (crossed or not: the suite scores that)
    venv.close()
    with pytest.raises(ValueError, match="sees clips of shape"):
        CheckpointPolicy(ck, gym.spaces.Box(0, 255, (4, 16, 16), np.uint8))
