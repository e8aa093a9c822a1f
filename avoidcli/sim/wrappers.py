"""Gymnasium wrappers for ``AvoidEnv`` (``avoid/Avoid-v0``).

``NetworkView`` turns the camera's RGB frame into what avoid's network sees: grayscale,
resized, the last T frames as one clip, by the very code preprocess, record and eval use
(``avoidcli.sim.observation``), so a policy trained on avoid's clips flies the wrapped env
unchanged::

    import gymnasium as gym
    import avoidcli  # registers avoid/Avoid-v0
    from avoidcli.sim.wrappers import NetworkView

    env = NetworkView(gym.make("avoid/Avoid-v0"), clip_length=8, image_size=(32, 32))
    clip, info = env.reset(seed=0)          # (8, 32, 32) uint8, oldest frame first
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from avoidcli.sim.observation import ClipBuffer


class NetworkView(gym.ObservationWrapper):
    """Observations as avoid's clips: ``Box(0, 255, (clip_length, h, w), uint8)``, oldest frame first.

    At reset the first frame fills the whole clip, as ``ClipBuffer`` does in eval. The env must
    give channels-last RGB frames (the default ``channels_first=False``)."""

    def __init__(self, env: gym.Env, clip_length: int = 8, image_size: tuple[int, int] = (32, 32)):
        super().__init__(env)
        if getattr(env.unwrapped, "channels_first", False):
            raise ValueError("NetworkView reads channels-last RGB frames: make the env with channels_first=False")
        self.buffer = ClipBuffer(clip_length, tuple(image_size))
        self.observation_space = gym.spaces.Box(0, 255, (clip_length, *image_size), dtype=np.uint8)

    @classmethod
    def from_config(cls, env: gym.Env, cfg) -> "NetworkView":
        """The clip a network trained with ``cfg`` (its preprocess section) sees."""
        return cls(env, cfg.preprocess.clip_length, tuple(cfg.preprocess.image_size))

    def reset(self, **kwargs):
        self.buffer.reset()
        return super().reset(**kwargs)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return self.buffer.push(observation)
