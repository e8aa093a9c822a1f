"""One episode of ``avoid record``: flown by its pilot from its spec and written as one file.

Episode file, format ``avoid.episode`` version 2 (uncompressed ``.npz``; N ticks)::

    frames       uint8   (N, H, W, 3)  RGB camera frame seen at each tick, before its command
    labels       uint8   (N,)          the labeller's command at that frame (0 left, 1 right, 2 straight)
    actions      uint8   (N,)          the command actually flown (differs from labels under noise
                                       injection, or when a network flies and the pilot labels)
    poses        float32 (N, 3)        x_m, y_m, heading_rad at the frame
    clearance_m  float32 (N,)          distance to the nearest surface minus the drone's radius
    t_s          float32 (N,)          time since the start of the episode
    depth_scan_m float32 (N, W)        per image column, the distance along the camera's axis to the
                                       nearest surface in the two middle rows, from the renderer's
                                       z-buffer (``Renderer.depth_scan``): a privileged training
                                       target (train.depth_weight), never a policy's input
    controller   uint8   (N,)          who flew the tick: 0 the pilot (scripted, keys: a person or the
                                       stand-in), 1 the network (DAgger, or a takeover file's network)
    is_intervention bool (N,)          the person had taken over from the network (HG-DAgger ticks)
    labelled     bool    (N,)          the label is the labeller's; false on a takeover file's network
                                       ticks, whose label is the network's own command the person let
                                       pass (preprocess.passed_weight decides what they count)
    The last four are new in version 2; version 1 files (without them) still load.
    flow_scan_px float32 (N, W)        with record.flow_scan only: per image column, how far the surface
                                       of the depth scan moves sideways in the image over the tick
                                       (pixels, right positive; ``Renderer.flow_scan``, from the
                                       simulator's state): a privileged training target
                                       (train.flow_weight), never a policy's input
    attitude     float32 (N, 3)        under sim.dynamics quadrotor only: the body's z_m, roll_rad (right
                                       side down positive) and pitch_rad (nose down positive) at the frame
    meta         str     ()            JSON: format, version, index, seed, world, world_sha256,
                                       pilot, labeller, outcome, length, spec_sha256; sim_family
                                       where record.sim_mix flew it under that family's simulator
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from avoidcli.config import Config, from_dict
from avoidcli.errors import AvoidError
from avoidcli.flights.episode_specs import EpisodeSpec, pilot_for
from avoidcli.formats.episode import ENDED, EPISODE_FORMAT, EPISODE_VERSION
from avoidcli.formats.keys import FLOWN_SEED, trajectory_fingerprint
from avoidcli.formats.world import load_world
from avoidcli.learn.hardware import torch_threads
from avoidcli.sim.control import NetworkCommander, NoiseBurst
from avoidcli.sim.env import AvoidEnv
from avoidcli.util.fileio import save_npz, sha256_file
from avoidcli.util.paths import episode_file

_ENV_CACHE: dict[str, object] = {}


def _config_from(spec: EpisodeSpec) -> Config:

    return from_dict(Config, spec.config, "episode spec")


def record_episode(spec: EpisodeSpec, out_dir: str) -> dict:
    """Fly one episode and write its file; return its manifest row."""
    cfg = _config_from(spec)
    env = _env_for(spec, cfg)
    rng = np.random.default_rng([cfg.record.seed, spec.index])
    pilot, options, keys, network = pilot_for(spec, cfg, env.world)
    seed = int(rng.integers(2**31))
    # a keystroke file replays the flight avoid fly flew, at its reset seed 0: the same sensor draws and gusts
    obs, info = env.reset(seed=FLOWN_SEED if keys is not None else seed, options=options)
    if keys is not None:  # flown as the file says: its keys, takeovers and bursts; record's own noise never
        trace, outcome, info = _fly_keys(env, obs, info, keys, network)
    else:
        pilot.reset()
        trace, outcome, info = _fly(env, obs, info, pilot, network, cfg.record, rng)
    if keys is not None and keys.fingerprint:
        got = trajectory_fingerprint(
            np.array(trace["poses"], np.float32),
            outcome,
            np.array(trace["controller"], np.uint8) if keys.checkpoint_sha256 else None,
        )
        if got != keys.fingerprint:
            raise AvoidError(
                f"{spec.keys_file}: the replay does not reproduce the recorded flight ({len(trace['poses'])} "
                f"ticks, fingerprint {got[:12]}...; recorded: {keys.fingerprint_ticks} ticks, "
                f"{keys.fingerprint[:12]}...); the file was edited, or the world, the simulator or the "
                "network changed since it was flown: fly it again"
            )
    return _write_episode(spec, cfg, env.world, trace, outcome, info, keys, out_dir)


def _env_for(spec: EpisodeSpec, cfg: Config) -> AvoidEnv:
    """The episode's environment: a worker keeps the one (and its PyBullet scene) of the world it flew last."""
    key = spec.world_file + spec.world_sha256 + json.dumps(spec.config["sim"], sort_keys=True)
    env = _ENV_CACHE.get(key)
    if env is None:
        for old in _ENV_CACHE.values():
            old.close()
        _ENV_CACHE.clear()
        env = _ENV_CACHE[key] = AvoidEnv(load_world(spec.world_file), cfg.sim)
    env.flow_scans = cfg.record.flow_scan
    return env


def _fly(env, obs, info, pilot, network, record_cfg, rng) -> tuple[dict, str, dict]:
    """The scripted pilot's flight, tick by tick: each frame with the pilot's label and the command
    flown (the pilot's, a network's under DAgger, or a noise burst's)."""
    commander = NetworkCommander(network) if network is not None else None
    noise = NoiseBurst(record_cfg.noise.burst_prob, tuple(record_cfg.noise.burst_ticks), rng)
    trace = {k: [] for k in TRACE_KEYS}
    while True:
        label = pilot.act(obs, info)
        noise.maybe_start(len(trace["labels"]))  # DART: the label stays the pilot's correction
        action, controller = label, PILOT
        if commander is not None:
            # DAgger: the network flies (the pilot with chance beta), the pilot labels every frame;
            # its clip buffer sees every frame either way
            commander.see(obs)
            # EnsembleDAgger's gate: the teacher also flies where the ensemble's members disagree
            if rng.random() >= record_cfg.beta and not (
                record_cfg.gate_std and commander.disagreement(info["heading_deg"]) > record_cfg.gate_std
            ):
                action, controller = commander.command(info["heading_deg"]), NETWORK
        action = noise.fly(action)
        pilot.flown(action)
        _append(trace, env, obs, info, label, action, controller, intervention=False, labelled=True)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return trace, info["outcome"], info


def _fly_keys(env, obs, info, keys, network) -> tuple[dict, str, dict]:
    """A keystroke file replayed, tick by tick, until it ends (``ENDED``) or the flight does. Where
    the person is in control (throughout, in a file without a checkpoint) their keys fly and label;
    elsewhere the network flies (its commands recomputed from the checkpoint, on one thread as when
    flown) and its command is the frame's label, marked as not the labeller's; injected noise flies
    over either, the controller's command staying the label (DART)."""
    commands, person, injected = keys.schedule(env.sim.control_hz)
    commander = NetworkCommander(network) if network is not None else None
    trace = {k: [] for k in TRACE_KEYS}
    # one thread, as `avoid fly` flew it: the same arithmetic, the same commands
    with torch_threads(1 if network is not None else None):
        while True:
            i = len(trace["labels"])
            if i >= len(commands):
                return trace, ENDED, info
            net = commander(obs, info["heading_deg"]) if commander is not None else None
            label = int(commands[i]) if person[i] else net
            action = int(injected[i]) if injected[i] >= 0 else label
            controller = PILOT if person[i] else NETWORK
            _append(
                trace,
                env,
                obs,
                info,
                label,
                action,
                controller,
                bool(person[i]) and network is not None,
                bool(person[i]),
            )
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                return trace, info["outcome"], info


TRACE_KEYS = (
    "frames",
    "labels",
    "actions",
    "poses",
    "clear",
    "times",
    "depth",
    "flow",
    "attitude",
    "controller",
    "intervention",
    "labelled",
)
PILOT, NETWORK = 0, 1  # who flew a tick (the episode's controller array)


def _append(
    trace: dict, env, obs, info, label: int, action: int, controller: int, intervention: bool, labelled: bool
) -> None:
    for k, v in (
        ("frames", obs),
        ("labels", label),
        ("actions", action),
        ("clear", info["clearance_m"]),
        ("poses", (info["x_m"], info["y_m"], np.radians(info["heading_deg"]))),
        ("times", info["t_s"]),
        ("depth", env.depth_scan()),
        ("flow", env.flow_scan() if env.flow_scans else None),
        ("attitude", _attitude(info)),
        ("controller", controller),
        ("intervention", intervention),
        ("labelled", labelled),
    ):
        trace[k].append(v)


def _attitude(info: dict) -> tuple[float, float, float] | None:
    """The body's height, roll and pitch (radians) under quadrotor dynamics; None for the kinematic drone."""
    if "z_m" not in info:
        return None
    return info["z_m"], float(np.radians(info["roll_deg"])), float(np.radians(info["pitch_deg"]))


def _write_episode(spec: EpisodeSpec, cfg: Config, world, trace: dict, outcome: str, info: dict, keys, out_dir) -> dict:
    """The episode file (format in this module's docstring) and its manifest row."""
    frames, labels, actions = trace["frames"], trace["labels"], trace["actions"]
    meta = {
        "format": EPISODE_FORMAT,
        "version": EPISODE_VERSION,
        "index": spec.index,
        "seed": spec.seed,
        "world": world.name,
        "world_sha256": spec.world_sha256,
        "pilot": spec.pilot,
        "labeller": "keys" if spec.pilot == "keys" else "scripted",
        "outcome": outcome,
        # True when the flown commands were not all the labeller's (noise or a network flew):
        # a crash is then not the labeller's, and its labels are kept by preprocess
        "relabelled": bool(any(flown != label for flown, label in zip(actions, labels))),
        "length": len(frames),
        "min_clearance_m": float(min(trace["clear"] + [info["clearance_m"]])),
        "spec_sha256": spec.sha256(),
    }
    if keys is not None:  # who flew, and whether a person did at all
        meta.update(pilot_name=keys.pilot, synthetic=keys.synthetic)
    if spec.sim_family:  # flown under a record.sim_mix family's simulator (its settings: the spec's config)
        meta["sim_family"] = spec.sim_family
    path = Path(out_dir) / episode_file(spec.index)
    cam = cfg.sim.camera
    save_npz(
        path,
        {
            "frames": np.stack(frames) if frames else np.zeros((0, cam.height, cam.width, 3), np.uint8),
            "labels": np.array(labels, np.uint8),
            "actions": np.array(actions, np.uint8),
            "poses": np.array(trace["poses"], np.float32).reshape(-1, 3),
            "clearance_m": np.array(trace["clear"], np.float32),
            "t_s": np.array(trace["times"], np.float32),
            "depth_scan_m": np.array(trace["depth"], np.float32).reshape(-1, cam.width),
            "controller": np.array(trace["controller"], np.uint8),
            "is_intervention": np.array(trace["intervention"], bool),
            "labelled": np.array(trace["labelled"], bool),
            # only where asked: every other episode keeps its bytes
            **(
                {"flow_scan_px": np.array(trace["flow"], np.float32).reshape(-1, cam.width)}
                if cfg.record.flow_scan
                else {}
            ),
            **(
                {"attitude": np.array(trace["attitude"], np.float32).reshape(-1, 3)}
                if trace["attitude"] and trace["attitude"][0] is not None
                else {}
            ),
            "meta": np.array(json.dumps(meta)),
        },
    )
    return manifest_row(meta, path)


def manifest_row(meta: dict, path: Path) -> dict:
    keys_fields = {k: meta[k] for k in ("pilot_name", "synthetic", "sim_family") if k in meta}
    return {
        **keys_fields,
        "file": path.name,
        "index": meta["index"],
        "seed": meta["seed"],
        "world": meta["world"],
        "length": meta["length"],
        "outcome": meta["outcome"],
        "relabelled": meta["relabelled"],
        "min_clearance_m": round(meta["min_clearance_m"], 4),
        "sha256": sha256_file(path),
    }
