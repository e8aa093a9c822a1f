"""The per-tick control of one drone, shared by ``avoid record`` and ``avoid fly``: the network's
command from the frames it has seen, and the noise bursts flown over whoever is in control.

Record and fly differ only in who presses the keys (the scripted pilot, a keystroke file, a
person or the stand-in); what a network would command and when a burst of noise flies is
decided here, in one place, so that a flight and its replay take the same decisions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from avoidcli.sim.observation import ClipBuffer


class NetworkCommander:
    """A network flying one drone: every frame goes into its clip buffer (``see``), whether or not
    the network flies that tick, and ``command`` is its choice on the latest clip. The network
    sees the frames exactly as in training (``ClipBuffer``)."""

    def __init__(self, network):
        self.network = network
        self.buffer = ClipBuffer(network.clip_length, network.image_size)
        self.clip: np.ndarray | None = None

    def see(self, frame_rgb: np.ndarray) -> None:
        self.clip = self.buffer.push(frame_rgb)

    def command(self, heading_deg: float) -> int:
        """The network's command on the last clip seen, the drone's heading beside it."""
        return int(self.network.act(self.clip[None], np.radians([heading_deg]))[0])

    def disagreement(self, heading_deg: float) -> float:
        """An ensemble's members' disagreement on the last clip seen (``EnsemblePolicy.disagreement``)."""
        return float(self.network.disagreement(self.clip[None], np.radians([heading_deg]))[0])

    def __call__(self, frame_rgb: np.ndarray, heading_deg: float) -> int:
        """See the frame and command on it: a network that decides every tick."""
        self.see(frame_rgb)
        return self.command(heading_deg)


@dataclass
class NoiseBurst:
    """DART's injected noise: when a tick is offered (``maybe_start``) and no burst is flying, one
    starts with chance ``prob``: a random command for a number of ticks drawn in ``ticks`` (lo, hi).
    ``fly(command)`` returns what is flown: the burst's command while it lasts, else ``command``.
    The label stays the controller's command (its correction), which is what DART learns from.
    Every start is logged in ``events`` as (tick, command, ticks)."""

    prob: float
    ticks: tuple[int, int]
    rng: np.random.Generator
    left: int = 0
    burst_command: int = 2
    events: list[tuple[int, int, int]] = field(default_factory=list)

    def maybe_start(self, tick: int) -> None:
        """Offer tick ``tick`` to a new burst (draws from ``rng`` only where one could start)."""
        if self.left == 0 and self.prob > 0 and self.rng.random() < self.prob:
            self.left = int(self.rng.integers(self.ticks[0], self.ticks[1] + 1))
            self.burst_command = int(self.rng.integers(3))
            self.events.append((tick, self.burst_command, self.left))

    def fly(self, command: int) -> int:
        """The command flown this tick; a burst's tick is used up."""
        flown = self.burst_command if self.left > 0 else command
        self.left = max(0, self.left - 1)
        return flown
