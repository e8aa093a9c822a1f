"""`avoid record`: fly a pilot through worlds and save every episode.

Writes into the output folder::

    <out>/
      episode_00000.npz   one file per episode (format below)
      episode_00001.npz
      ...
      manifest.json       format avoid.demos v1: the resolved config (sim, pilot, record),
                          pilot, run seed, worlds (name -> sha256), and per episode: file,
                          index, seed, world, length, outcome, min clearance, sha256 of the file
      config.yaml         the resolved config of this run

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
    meta         str     ()            JSON: format, version, index, seed, world, world_sha256,
                                       pilot, labeller, outcome, length, spec_sha256; sim_family
                                       where record.sim_mix flew it under that family's simulator

Episode ``i`` flies world ``i mod len(worlds)`` (keystroke replays: the world each file
names) with rng seed ``[record.seed, i]`` for its start jitter and noise; nothing depends
on the number of workers, so any ``--workers`` gives the same files. Episodes are written
atomically as they finish; a rerun into the same folder reuses every episode whose spec
(world, seed, pilot and config) is unchanged, so an interrupted run loses nothing it finished.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from avoidcli.config import Config, dump_config, from_dict, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.episode import (
    DEMOS_FORMAT,
    DEMOS_VERSION,
    ENDED,
    EPISODE_FORMAT,
    EPISODE_VERSION,
    read_episode_meta,
)
from avoidcli.formats.keys import trajectory_fingerprint
from avoidcli.formats.shards import collect
from avoidcli.formats.world import load_world
from avoidcli.learn.hardware import torch_threads
from avoidcli.sim.control import NetworkCommander, NoiseBurst
from avoidcli.sim.env import AvoidEnv
from avoidcli.stages.episode_specs import EpisodeSpec, episode_specs, estimate_bytes, pilot_for
from avoidcli.util.fileio import (
    check_free_disk,
    copy_file,
    remove_stale_temps,
    save_npz,
    sha256_file,
    write_json,
    write_text,
)
from avoidcli.util.paths import MANIFEST, RESOLVED_CONFIG, episode_file

# --------------------------------------------------------------------- worker
_ENV_CACHE: dict[str, object] = {}


def _config_from(spec: EpisodeSpec) -> Config:

    return from_dict(Config, spec.config, "episode spec")


def record_episode(spec: EpisodeSpec, out_dir: str) -> dict:
    """Fly one episode and write its file; return its manifest row."""
    cfg = _config_from(spec)
    env = _env_for(spec, cfg)
    rng = np.random.default_rng([cfg.record.seed, spec.index])
    pilot, options, keys, network = pilot_for(spec, cfg, env.world)
    obs, info = env.reset(seed=int(rng.integers(2**31)), options=options)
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
        ("controller", controller),
        ("intervention", intervention),
        ("labelled", labelled),
    ):
        trace[k].append(v)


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
            "meta": np.array(json.dumps(meta)),
        },
    )
    return _row(meta, path)


def _row(meta: dict, path: Path) -> dict:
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


# ------------------------------------------------------------------------ run


def shard_manifest_name(k: int, n: int) -> str:
    return f"manifest.shard-{k}-of-{n}.json"


def run(
    cfg: Config,
    worlds_source: str | Path | None,
    out: str | Path,
    keys_files: list[str] | None = None,
    progress: bool = True,
    shard: tuple[int, int] | None = None,
) -> dict:
    """Record all episodes into ``out`` (with ``shard=(k, n)``: only episodes i with i % n == k,
    and a shard manifest for ``merge``); return a summary (also written as the manifest)."""
    out = Path(out)
    all_specs = episode_specs(cfg, worlds_source, keys_files)
    specs = [s for s in all_specs if shard is None or s.index % shard[1] == shard[0]]
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(out)  # what a killed run was writing; its finished episodes are reused below
    rows = _finished_episodes(specs, out)
    reused = len(rows)
    todo = [s for s in specs if s.index not in rows]
    check_free_disk(out, estimate_bytes(cfg, todo), f"recording {len(todo)} episodes")
    workers = max(1, min(cfg.record.workers, len(todo) or 1))
    t0 = time.perf_counter()
    rows.update(_record_all(todo, out, workers, progress))
    elapsed = time.perf_counter() - t0
    # Episodes of an earlier, longer run that this run does not define are not ours: leave
    # them on disk but out of the manifest.
    worlds = {}
    for s in all_specs:
        worlds[Path(s.world_file).stem if s.pilot != "keys" else load_world(s.world_file).name] = s.world_sha256
    manifest = {
        "format": DEMOS_FORMAT,
        "version": DEMOS_VERSION,
        "pilot": all_specs[0].pilot if all_specs else cfg.record.pilot,
        "seed": cfg.record.seed,
        "config": _run_config(all_specs, cfg),
        "worlds": worlds,
        "episodes": [rows[s.index] for s in specs],
    }
    if shard is None:
        write_json(out / MANIFEST, manifest)
    else:
        shard_fields = {"shard": list(shard), "episodes_total": len(all_specs)}
        write_json(out / shard_manifest_name(*shard), {**manifest, **shard_fields})
    write_text(out / RESOLVED_CONFIG, dump_config(cfg))
    frames_new = sum(rows[s.index]["length"] for s in todo)
    return {
        "manifest": manifest,
        "recorded": len(todo),
        "reused": reused,
        "workers": workers,
        "elapsed_s": elapsed,
        "frames_recorded": frames_new,
        "fps": frames_new / elapsed if elapsed > 0 and frames_new else 0.0,
    }


def _run_config(specs: list[EpisodeSpec], cfg: Config) -> dict:
    """The manifest's config: the episodes' own, with the run's sim section where record.sim_mix
    flew some under another (each of those names its family in its file's meta and manifest row)."""
    if not specs:
        return {}
    return {**specs[0].config, "sim": to_dict(cfg.sim)} if specs[0].sim_family else specs[0].config


def _finished_episodes(specs: list[EpisodeSpec], out: Path) -> dict[int, dict]:
    """The manifest rows of the episodes already in ``out`` whose spec is unchanged (a rerun reuses them)."""
    rows = {}
    for spec in specs:
        path = out / episode_file(spec.index)
        if path.is_file():
            try:
                meta = read_episode_meta(path)
                if meta.get("spec_sha256") == spec.sha256():
                    rows[spec.index] = _row(meta, path)
            except AvoidError:
                pass
    return rows


def _record_all(todo: list[EpisodeSpec], out: Path, workers: int, progress: bool) -> dict[int, dict]:
    """Fly and write every episode of ``todo`` (in ``workers`` processes); their manifest rows by index."""
    from tqdm import tqdm  # only long loops show progress

    rows = {}
    bar = tqdm(total=len(todo), desc="record", unit="episode", disable=not progress)
    if workers == 1:
        for spec in todo:
            rows[spec.index] = record_episode(spec, str(out))
            bar.update()
        bar.close()
        return rows
    # forkserver, not fork: workers fork from a clean server process that has imported
    # the simulator once (fast start), never from this process's torch threads or PyBullet
    # clients; each worker opens its own PyBullet client (and torch, for DAgger).
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(
        ["avoidcli.stages.record", "avoidcli.sim.env", "avoidcli.sim.pilots", "avoidcli.learn.transforms"]
    )
    with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
        futures = [pool.submit(record_episode, s, str(out)) for s in todo]
        try:
            for fut in as_completed(futures):
                row = fut.result()
                rows[row["index"]] = row
                bar.update()
        except BaseException:
            for f in futures:
                f.cancel()
            raise
    bar.close()
    return rows


def merge(shard_dirs: list[str | Path], out: str | Path) -> dict:
    """Merge the folders of ``record --shard K/N`` (K = 0..N-1) into ``out``: the same files,
    byte for byte, as one unsharded run."""

    shards = collect(shard_dirs, "manifest.shard-*-of-*.json", "record", ("config", "seed", "pilot", "worlds"))
    first = shards[0][1]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for k in sorted(shards):
        d, m = shards[k]
        for e in m["episodes"]:
            src = d / e["file"]
            if not src.is_file() or sha256_file(src) != e["sha256"]:
                raise AvoidError(
                    f"{src}: missing or not the file its shard manifest lists (sha256); rerun "
                    f"'avoid record --shard {k}/{m['shard'][1]} --out {d}' (finished episodes are reused)"
                )
            if src.resolve() != (out / e["file"]).resolve():
                copy_file(src, out / e["file"])
            rows.append(e)
    rows.sort(key=lambda e: e["index"])
    if len(rows) != first["episodes_total"]:
        raise AvoidError(
            f"merge: {len(rows)} episodes in the shards, the run has {first['episodes_total']}; a shard is "
            "incomplete (rerun it)"
        )
    manifest = {k: v for k, v in first.items() if k not in ("shard", "episodes_total")}
    manifest["episodes"] = rows
    write_json(out / MANIFEST, manifest)
    cfg_file = shards[0][0] / RESOLVED_CONFIG
    if cfg_file.is_file() and cfg_file.resolve() != (out / RESOLVED_CONFIG).resolve():
        copy_file(cfg_file, out / RESOLVED_CONFIG)
    return manifest
