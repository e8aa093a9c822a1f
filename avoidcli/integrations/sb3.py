"""Stable-Baselines3 policies of avoid's pilots (the optional extra ``avoidcli[sb3]``).

- ``ScriptedExpertPolicy(venv)``: the scripted pilot as an SB3 ``BasePolicy``. It reads each
  sub-environment's state through the env's own ``expert_command()`` method (``env_method`` on
  SB3 vector envs: in-process and subprocess alike), so ``imitation``'s ``SimpleDAggerTrainer``
  and ``rollout`` take it as the expert with no reach into a sub-env.
- ``CheckpointPolicy(checkpoint, observation_space)``: an avoid checkpoint (or ensemble, or
  exported ONNX/TorchScript file) as an SB3 ``BasePolicy`` over ``NetworkView``'s clips, so
  ``evaluate_policy`` and ``imitation``'s rollouts fly it.

::

    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy
    from avoidcli.integrations.sb3 import ScriptedExpertPolicy

    venv = make_vec_env("avoid/Avoid-v0", n_envs=4, seed=0)
    expert = ScriptedExpertPolicy(venv)
    mean_reward, _ = evaluate_policy(expert, venv, n_eval_episodes=8)

An episode's clip buffers start afresh at each reset (NetworkView), so the checkpoint policy
keeps no state of its own.
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecEnv

from avoidcli.learn.policies import load_policy


class ScriptedExpertPolicy(BasePolicy):
    """The scripted pilot, asked through each sub-env's ``expert_command()``. ``predict`` must be called with
    the observations of ``venv``'s sub-envs in order (as rollouts and DAgger do): the command is the
    pilot's at each sub-env's current state, which the observation was rendered from."""

    def __init__(self, venv: VecEnv):
        super().__init__(venv.observation_space, venv.action_space)
        self.venv = venv

    def _predict(self, observation, deterministic: bool = False) -> torch.Tensor:
        n = len(observation) if not isinstance(observation, dict) else len(next(iter(observation.values())))
        if n != self.venv.num_envs:
            raise ValueError(
                f"ScriptedExpertPolicy answers for its vector env's {self.venv.num_envs} sub-envs at "
                f"once, got {n} observations"
            )
        return torch.as_tensor(np.array(self.venv.env_method("expert_command"), dtype=np.int64))


class CheckpointPolicy(BasePolicy):
    """An avoid network over ``NetworkView`` clips ``(T, h, w)`` uint8: the command is its argmax."""

    def __init__(self, checkpoint, observation_space: spaces.Box, device: str = "cpu"):
        super().__init__(observation_space, spaces.Discrete(3))
        self.network = load_policy(checkpoint, device)
        want = (self.network.clip_length, *self.network.image_size)
        if tuple(observation_space.shape) != want:
            raise ValueError(
                f"{checkpoint} sees clips of shape {want}, the env gives {tuple(observation_space.shape)}: "
                "wrap it with NetworkView(env, clip_length, image_size) from the checkpoint"
            )

    def obs_to_tensor(self, observation):
        # clips stay uint8 as the network's own normalisation wants them (SB3 would scale images by 1/255)
        clips = np.asarray(observation, dtype=np.uint8)
        vectorized = clips.ndim == 4
        return torch.as_tensor(clips if vectorized else clips[None]), vectorized

    def _predict(self, observation, deterministic: bool = False) -> torch.Tensor:
        return torch.as_tensor(self.network.act(observation.cpu().numpy()))
