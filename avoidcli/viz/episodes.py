"""An episode file (avoid.episode, as record and DAgger write it) as a recording on the ``tick`` timeline."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import rerun as rr
import torch

from avoidcli.formats.clips import clip_windows
from avoidcli.formats.world import World
from avoidcli.learn.models import motion_channels
from avoidcli.sim.observation import to_model_frames

from . import rrd

SERIES = ["heading_deg", "clearance_m", "command", "label", "controller"]
CLASS_NAMES = ["left", "right", "straight"]  # the network's outputs in order (avoidcli LEFT, RIGHT, STRAIGHT)


def series_names(arrays: dict, with_network: bool = False) -> list[str]:
    return (
        SERIES
        + (["depth_m"] if "depth_scan_m" in arrays else [])
        + (["probability", "network"] if with_network else [])
    )


@dataclass(frozen=True)
class NetworkInput:
    """What a network reads of a flight: its frames' size, the clip it is given, the frames of the clip
    it reads (model.frame_stride: every k-th, ending at the newest) and the lags of the frame
    differences it also reads (model.motion_lags), as the network itself says (``of_model``)."""

    image_size: tuple[int, int]
    clip_length: int
    frames_read: tuple[int, ...] = ()  # () every frame of the clip
    motion_lags: tuple[int, ...] = ()

    @classmethod
    def of_model(cls, model, image_size, clip_length) -> NetworkInput:
        """A built network's reading (a Paper3DCNN's frames_read and motion_lags; another family reads
        every frame and no differences)."""
        every = tuple(range(clip_length))
        read = tuple(getattr(model, "frames_read", every))
        return cls(
            tuple(image_size), int(clip_length), () if read == every else read, tuple(getattr(model, "motion_lags", ()))
        )

    @property
    def read(self) -> list[int]:
        return list(self.frames_read) or list(range(self.clip_length))

    def views(self, clip: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """A tick's clip (T, h, w) uint8 as the network reads it: the frames read side by side (oldest
        left), and the difference channels (one row per lag, the same frames; 128 no change, brighter
        where the frame grew brighter, half a grey level a level), or None without lags. The
        differences are the network's own (``motion_channels``), taken at the full frame rate before
        the stride, as it takes them."""
        frames = np.concatenate(list(clip[self.read]), axis=1)
        if not self.motion_lags:
            return frames, None
        x = torch.from_numpy(np.ascontiguousarray(clip, np.float32))[None, None]
        diffs = motion_channels(x, self.motion_lags)[0, 1:, self.read].numpy()  # (lags, read, h, w)
        rows = [np.concatenate(list(d), axis=1) for d in diffs]
        return frames, np.clip(np.rint(128.0 + np.concatenate(rows, axis=0) / 2.0), 0, 255).astype(np.uint8)


def tick_clips(model_frames: np.ndarray, clip_length: int) -> np.ndarray:
    """The clip the network decides on at each tick (N, T, H, W), as training's clips are cut
    (``clip_windows``: the last frames, the first repeated before there are enough)."""
    n = len(model_frames)
    return model_frames[clip_windows(np.arange(n), np.zeros(n, np.int64), clip_length)]


def log_probabilities(rec: rr.RecordingStream, policy, arrays: dict, prefix: str = "", batch: int = 256) -> int:
    """A network's class probabilities at every tick of an episode (``series/probability/<class>``)
    and its command (``series/network``), from the clips it would have seen there, at its own
    input size and clip length; the number of ticks where its command differs from the label."""
    frames = to_model_frames(arrays["frames"], policy.image_size)
    clips = tick_clips(frames, policy.clip_length)
    heading = arrays["poses"][:, 2].astype(np.float32)
    probs = (
        np.concatenate(
            [
                torch.softmax(
                    torch.as_tensor(policy.logits(clips[i : i + batch], heading[i : i + batch])), dim=1
                ).numpy()
                for i in range(0, len(clips), batch)
            ]
        )
        if len(clips)
        else np.zeros((0, len(CLASS_NAMES)), np.float32)
    )
    for i, p in enumerate(probs):
        rec.set_time("tick", sequence=i)
        for c, name in enumerate(CLASS_NAMES):
            rec.log(f"{prefix}series/probability/{name}", rr.Scalars(float(p[c])))
        rec.log(f"{prefix}series/network", rr.Scalars(float(p.argmax())))
    return int(np.count_nonzero(probs.argmax(axis=1) != arrays["labels"])) if len(probs) else 0


def log_episode(rec: rr.RecordingStream, arrays: dict, world: World | None, net: NetworkInput, prefix: str = "") -> int:
    """Every tick of an episode (``load_episode``'s arrays): its frames, the network's input as ``net``
    reads it (the frames read and, with motion lags, the differences), the map and path, the series
    and events; the number of ticks logged."""
    meta, n = arrays["meta"], len(arrays["actions"])
    if world is not None:
        rrd.log_world(rec, world, f"{prefix}map")
    size = net.image_size
    model_frames = to_model_frames(arrays["frames"], size) if n else np.zeros((0, *size), np.uint8)
    clips = tick_clips(model_frames, net.clip_length)
    xy, heading = arrays["poses"][:, :2], arrays["poses"][:, 2]
    controller = arrays.get("controller", np.zeros(n, np.uint8))
    # the whole path once (static), coloured by the command flown; the drone's point moves along it per tick
    rrd.log_trajectory(rec, f"{prefix}map/trajectory", xy, arrays["actions"], static=True)
    for i in range(n):
        rec.set_time("tick", sequence=i)
        rec.set_time("time", duration=float(arrays["t_s"][i]))
        rec.log(f"{prefix}camera", rr.Image(arrays["frames"][i]))
        frames, motion = net.views(clips[i])
        rec.log(f"{prefix}network_input", rr.Image(frames))  # oldest frame left
        if motion is not None:
            rec.log(f"{prefix}network_motion", rr.Image(motion))
        rec.log(f"{prefix}series/heading_deg", rr.Scalars(float(np.degrees(heading[i]))))
        rec.log(f"{prefix}series/clearance_m", rr.Scalars(float(arrays["clearance_m"][i])))
        rec.log(f"{prefix}series/command", rr.Scalars(float(arrays["actions"][i])))
        rec.log(f"{prefix}series/label", rr.Scalars(float(arrays["labels"][i])))
        rec.log(f"{prefix}series/controller", rr.Scalars(float(controller[i])))
        if "depth_scan_m" in arrays:
            rec.log(f"{prefix}series/depth_m", rr.Scalars(arrays["depth_scan_m"][i].astype(np.float64)))
        if "attitude" in arrays:  # under quadrotor dynamics: the body's bank, pitch and height beside the camera
            z, roll, pitch = arrays["attitude"][i].astype(np.float64)
            rec.log(f"{prefix}series/attitude/roll_deg", rr.Scalars(float(np.degrees(roll))))
            rec.log(f"{prefix}series/attitude/pitch_deg", rr.Scalars(float(np.degrees(pitch))))
            rec.log(f"{prefix}series/altitude_m", rr.Scalars(float(z)))
        rec.log(f"{prefix}map/drone", rr.Points2D(rrd.to_map(xy[i]), radii=0.25, colors=[(0, 0, 0)]))
        _events(rec, prefix, i, arrays, controller)
    _ending(rec, prefix, n, meta, xy, arrays)
    return n


def _events(rec: rr.RecordingStream, prefix: str, i: int, arrays: dict, controller: np.ndarray) -> None:
    """The tick's events: a takeover or hand-back (controller changes), a burst of the command flown
    differing from the label (noise injection, or the network flying), its start only."""
    actions, labels = arrays["actions"], arrays["labels"]
    if i and controller[i] != controller[i - 1]:
        who = "the network takes over" if controller[i] == 1 else "the pilot takes over (hand-back to the pilot)"
        rec.log(f"{prefix}events", rr.TextLog(f"tick {i}: {who}", level="INFO"))
    differs = actions[i] != labels[i]
    if differs and (i == 0 or actions[i - 1] == labels[i - 1]):
        rec.log(
            f"{prefix}events",
            rr.TextLog(
                f"tick {i}: flown {rrd.COMMAND_NAMES[int(actions[i])]}, labelled {rrd.COMMAND_NAMES[int(labels[i])]}",
                level="WARN",
            ),
        )


def _ending(rec: rr.RecordingStream, prefix: str, n: int, meta: dict, xy: np.ndarray, arrays: dict) -> None:
    """The disagreement points over the whole flight, and the outcome (a crash: its point)."""
    differs = np.flatnonzero(arrays["actions"] != arrays["labels"])
    if len(differs):
        rec.log(f"{prefix}map/disagreement", rr.Points2D(rrd.to_map(xy[differs]), radii=0.08, colors=[(230, 0, 160)]))
    outcome = meta.get("outcome", "?")
    rec.set_time("tick", sequence=max(n - 1, 0))
    if outcome == "crash" and n:
        rec.log(f"{prefix}map/crash", rr.Points2D(rrd.to_map(xy[-1]), radii=0.3, colors=[rrd.CRASH_RGB]))
    level = "ERROR" if outcome in ("crash", "timeout") else "INFO"
    rec.log(f"{prefix}events", rr.TextLog(f"tick {n - 1}: outcome {outcome} ({meta.get('world', '?')})", level=level))
