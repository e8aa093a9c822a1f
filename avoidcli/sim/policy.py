"""The policy interface the simulator flies: any object with these, avoid's networks or a user's own.

Required::

    clip_length: int                  frames per clip (the observation's T)
    image_size: tuple[int, int]       (h, w) of each frame (sim/observation.py builds the clips)
    act(clips, heading_rad) -> (B,)   int64 commands (0 left, 1 right, 2 straight) for uint8 clips
                                      (B, T, h, w) and each drone's heading in radians (B,)

Optional, read with ``getattr`` (an object without them still flies, one process deciding):

    worker_copy() -> callable | None  a picklable recipe that, called in a worker process, builds the
                                      same policy on one CPU thread; lockstep's ``shares`` backend
                                      flies a share of the worlds in each worker with it (None: the
                                      policy cannot be copied so, e.g. it lives on a GPU)
    using_threads(n)                  a context manager: the CPU threads its decisions take here
                                      (lockstep's ``pipelined`` backend leaves the rest to renderers)

The simulator imports nothing of avoidcli.learn: avoid's checkpoints answer this interface in
learn/policies.py, and the stages hand them to the simulator.
"""

from __future__ import annotations

import contextlib
from typing import Callable, Protocol

import numpy as np


class Policy(Protocol):
    clip_length: int
    image_size: tuple[int, int]

    def act(self, clips: np.ndarray, heading_rad: np.ndarray | None = None) -> np.ndarray: ...


def worker_copy(policy) -> Callable[[], Policy] | None:
    """The policy's recipe for a copy in a worker process, or None where it has none."""
    make = getattr(policy, "worker_copy", None)
    return make() if make is not None else None


def using_threads(policy, n: int):
    """The policy's own context for deciding on ``n`` threads, or one that changes nothing."""
    limit = getattr(policy, "using_threads", None)
    return limit(n) if limit is not None else contextlib.nullcontext()
