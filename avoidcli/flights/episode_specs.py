"""What each episode of ``avoid record`` is: its spec (the world, seed, pilot and config it is flown
with, hashed into the episode file so that a rerun reuses an episode whose spec is unchanged), the
specs of a run (scripted, network or keystroke replays), the disk they will take, and who flies and
labels an episode (``pilot_for``: the scripted pilot, a keystroke file, a network)."""

from __future__ import annotations

import multiprocessing as mp
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avoidcli.config import Config, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.checkpoint import load_checkpoint, weights_digest
from avoidcli.formats.keys import expand_keys_sources, load_keys, sim_fingerprint
from avoidcli.formats.suite_file import load_suite
from avoidcli.formats.world import load_world, load_worlds
from avoidcli.learn.hardware import keep_freed_buffers
from avoidcli.learn.policies import ensemble_members, load_policy
from avoidcli.sim.pilots import ScriptedPilot
from avoidcli.util.fileio import sha256_file
from avoidcli.util.reuse import json_digest


@dataclass
class EpisodeSpec:
    """Everything one episode depends on (and so its hash)."""

    index: int
    seed: int
    world_file: str
    world_sha256: str
    pilot: str  # 'scripted' or 'keys'
    config: dict  # sim, pilot, record sections
    keys_file: str | None = None
    sim_family: str | None = None  # the record.sim_mix family whose sim this episode flies (its config holds it)

    def sha256(self) -> str:
        d = {k: v for k, v in self.__dict__.items() if k not in ("world_file", "keys_file", "sim_family")}
        if self.pilot == "network":  # identified by its weights below, wherever the file lies
            d["config"] = {**d["config"], "record": {**d["config"]["record"], "checkpoint": ""}}
        if self.keys_file:
            d["keys_sha256"] = sha256_file(self.keys_file)
        if self.pilot == "network":
            d["checkpoint_weights"] = _weights_of(self.config["record"]["checkpoint"])
        return json_digest(d)


_WEIGHTS: dict[tuple, str] = {}


def _weights_of(checkpoint: str) -> str:
    """The digest of a checkpoint's weights: what the network pilot flies with. Not the file's
    bytes, which also hold wall-clock metrics and paths, so equal weights give equal episodes."""
    st = Path(checkpoint).stat()
    key = (str(checkpoint), st.st_mtime_ns, st.st_size)
    if key not in _WEIGHTS:
        if str(checkpoint).endswith(".json"):  # an ensemble (EnsembleDAgger's gate): its members' weights, in order
            _WEIGHTS[key] = json_digest([_weights_of(m) for m in ensemble_members(checkpoint)])
        else:
            _WEIGHTS[key] = weights_digest(load_checkpoint(checkpoint)["model_state"])
    return _WEIGHTS[key]


def episode_specs(cfg: Config, worlds_source: str | Path | None, keys_files: list[str] | None) -> list[EpisodeSpec]:
    # Neither the worker count nor the number of episodes changes an episode, so neither
    # is part of its spec: any --workers gives the same bytes, and a longer run reuses a shorter one's.
    rec = {k: v for k, v in to_dict(cfg.record).items() if k not in ("workers", "episodes")}
    conf = {"sim": to_dict(cfg.sim), "pilot": to_dict(cfg.pilot), "record": rec}
    specs = []
    if cfg.record.pilot == "keys" or keys_files:
        return _keys_specs(cfg, conf, worlds_source, keys_files)
    if worlds_source is None:
        raise AvoidError("record: no worlds given; pass --worlds DIR (e.g. the output of 'avoid gen-world')")
    kind = None if cfg.record.world_kind == "any" else cfg.record.world_kind
    worlds = load_worlds(worlds_source, kind=kind) if Path(worlds_source).is_dir() else load_worlds(worlds_source)
    src = Path(worlds_source)
    files = {w.name: (src if src.is_file() else src / f"{w.name}.yaml") for w in worlds}
    for f, w in zip(files.values(), worlds):
        if not f.is_file():
            raise AvoidError(f"{src}: world '{w.name}' is not in a file named {w.name}.yaml; rename the file")
    pilot = cfg.record.pilot
    if pilot == "network":
        if not cfg.record.checkpoint:
            raise AvoidError("record: pilot 'network' needs a checkpoint; pass --checkpoint PATH")
        for ck in (
            ensemble_members(cfg.record.checkpoint)
            if cfg.record.checkpoint.endswith(".json")
            else [cfg.record.checkpoint]
        ):
            load_checkpoint(ck)  # fail now, with its message, not in a worker
        if cfg.record.gate_std and not cfg.record.checkpoint.endswith(".json"):
            raise AvoidError(
                f"config field 'record.gate_std' gates on an ensemble's disagreement, and {cfg.record.checkpoint} "
                "is one network; pass an ensemble file (avoid ensemble) or set record.gate_std=0"
            )
    variants = sim_variants(cfg)
    for i in range(cfg.record.episodes):
        w = worlds[i % len(worlds)]
        family, conf_i = None, conf
        if variants:  # its own stream: the start jitter and noise of episode i draw from [seed, i] as before
            rng = np.random.default_rng([cfg.record.seed, i, 1])
            if rng.random() < cfg.record.sim_mix_share:
                family, sim = variants[int(rng.integers(len(variants)))]
                conf_i = {**conf, "sim": to_dict(sim)}
        specs.append(EpisodeSpec(i, cfg.record.seed, str(files[w.name]), w.sha256, pilot, conf_i, sim_family=family))
    return specs


def _keys_specs(cfg: Config, conf: dict, worlds_source, keys_files) -> list[EpisodeSpec]:
    """The specs of keystroke replays: each file's world, found by name in ``worlds_source`` and checked by sha256."""
    if not keys_files:
        raise AvoidError("record: pilot 'keys' needs keystroke files; pass --keys FILE (repeatable)")
    conf["record"]["pilot"] = "keys"
    if worlds_source is None:
        raise AvoidError("record: keystroke replay needs the worlds they were recorded in; pass --worlds DIR")
    by_name, specs = {}, []
    src = Path(worlds_source)
    files = [src] if src.is_file() else sorted(src.glob("*.yaml"))
    for f in files:
        try:
            by_name[load_world(f).name] = f
        except AvoidError:
            continue

    for i, kf in enumerate(expand_keys_sources(keys_files)):
        rec = load_keys(kf)
        if rec.world_name not in by_name:
            raise AvoidError(
                f"{kf}: line 2: world '{rec.world_name}' is not in {worlds_source}; pass --worlds with the "
                "folder that holds it"
            )
        world = load_world(by_name[rec.world_name])
        if world.sha256 != rec.world_sha256:
            raise AvoidError(
                f"{kf}: line 2: world '{rec.world_name}' has sha256 {world.sha256[:12]}..., not "
                f"{rec.world_sha256[:12]}...; the keys were recorded in another version of that world"
            )
        specs.append(EpisodeSpec(i, cfg.record.seed, str(by_name[rec.world_name]), world.sha256, "keys", conf, str(kf)))
    return specs


def sim_variants(cfg: Config) -> list[tuple[str, object]]:
    """The harder simulators of ``record.sim_mix`` (name, SimConfig): each family of that suite
    file with a ``sim`` mapping, over the config's own sim section; [] when off."""
    if not cfg.record.sim_mix:
        return []
    suite = load_suite(cfg.record.sim_mix)
    chosen = set(cfg.record.sim_mix_families)
    unknown = sorted(chosen - {f.name for f in suite.families})
    if unknown:
        raise AvoidError(
            f"{cfg.record.sim_mix}: config field 'record.sim_mix_families' names {', '.join(unknown)}, not a family "
            f"of that suite; its families: {', '.join(f.name for f in suite.families)}"
        )
    variants = [(f.name, f.sim_over(cfg.sim)) for f in suite.families if f.sim and (not chosen or f.name in chosen)]
    if not variants:
        raise AvoidError(
            f"{cfg.record.sim_mix}: config field 'record.sim_mix' names a suite without a family that sets "
            "'sim:'; name one that does (suites/realism.yaml)"
        )
    return variants


def estimate_bytes(cfg: Config, specs: list[EpisodeSpec]) -> float:
    """About how many bytes the episode files of ``specs`` take: a straight crossing of each
    one's world at sim.speed_mps (a keystroke replay: its recorded length), with a margin for
    turns, in uncompressed RGB frames at the camera's size."""
    cam, hz = cfg.sim.camera, cfg.sim.control_hz
    per_tick = cam.width * cam.height * 3 + 64  # frame, plus label, action, pose, clearance, time
    lengths: dict[str, float] = {}
    total = 0.0
    for s in specs:
        if s.keys_file:
            seconds = load_keys(s.keys_file).end_s
        else:
            if s.world_file not in lengths:
                w = load_world(s.world_file)
                lengths[s.world_file] = (w.goal_x_m - w.start_x_m) / cfg.sim.speed_mps
            seconds = lengths[s.world_file] * 1.2
        total += seconds * hz * per_tick
    return total


_NETWORKS: dict[str, object] = {}


def cached_network(checkpoint: str):
    """The checkpoint's policy, loaded once per worker process."""
    if checkpoint not in _NETWORKS:
        import torch  # torch takes a second to import; modules that only sometimes need it keep it here

        if mp.current_process().name != "MainProcess":
            torch.set_num_threads(1)  # workers share the cores: one thread each (a worker process is ours)
        keep_freed_buffers()  # each decision's activations reuse the last one's pages
        _NETWORKS.clear()
        _NETWORKS[checkpoint] = load_policy(checkpoint)
    return _NETWORKS[checkpoint]


def takeover_network(keys, cfg: Config, keys_file: str):
    """The network a version-3 keystroke file was flown with (record.checkpoint, else the path the
    file names), refused unless its weights are the ones the file names; None where none flew."""
    if not keys.checkpoint_sha256:
        return None
    path = cfg.record.checkpoint or keys.checkpoint_path
    if not path or not Path(path).is_file():
        raise AvoidError(
            f"{keys_file}: was flown with a network ({keys.checkpoint_path or 'path not recorded'}, weights "
            f"sha256 {keys.checkpoint_sha256[:12]}...) that is not here; pass it with --set record.checkpoint=PATH"
        )
    network = cached_network(path)
    if network.weights_sha256 != keys.checkpoint_sha256:
        raise AvoidError(
            f"{keys_file}: was flown with the network of weights sha256 {keys.checkpoint_sha256[:12]}..., "
            f"{path} holds {network.weights_sha256[:12]}...; replay it with the checkpoint it was flown with"
        )
    return network


def pilot_for(spec: EpisodeSpec, cfg: Config, world):
    """Who labels (and flies, unless noise or a network does): the scripted pilot (None for a
    keystroke replay), its reset options, the keystroke recording it replays (or None) and the
    network that flies (or None)."""
    if spec.pilot == "keys":
        keys = load_keys(spec.keys_file)
        ours = sim_fingerprint(
            cfg.sim, with_camera=bool(keys.checkpoint_sha256)
        )  # a network's commands need its camera
        if keys.sim_sha256 and keys.sim_sha256 != ours:
            raise AvoidError(
                f"{spec.keys_file}: flown with other simulator parameters (sim section sha256 "
                f"{keys.sim_sha256[:12]}...{', camera included' if keys.checkpoint_sha256 else ''}) than "
                f"this config's ({ours[:12]}...); record with the sim settings it was flown with, or fly it again"
            )
        options = {"start": keys.start} if keys.start is not None else {}
        return None, options, keys, takeover_network(keys, cfg, spec.keys_file)
    network = cached_network(cfg.record.checkpoint) if spec.pilot == "network" else None
    options = {"jitter": (cfg.record.start_jitter_y_m, cfg.record.start_jitter_heading_deg)}
    return ScriptedPilot(world, cfg.sim, cfg.pilot), options, None, network
