"""`avoid eval`: offline accuracy, and closed-loop flights of the network on unseen worlds.

Writes into the output folder::

    <out>/
      summary.json        format avoid.eval v1: checkpoint (path, sha256, step), worlds (names,
                          sha256), per policy ('network', 'straight', 'scripted', and for canonical
                          and fresh worlds apart): worlds, successes, success_rate, ci95 [lo, hi]
                          (Wilson), crashes, mean progress; offline: accuracy and confusion matrix
                          (rows true, columns predicted; left, right, straight) on the test and
                          train splits, next to the paper's 81% / 96%
      results.jsonl       one line per (world, policy): world, world_sha256, canonical, policy,
                          outcome, success, progress_m, progress_frac, time_s, steps,
                          min_clearance_m, switches
      trajectories.npz    x_m, y_m per tick for key '<policy>/<world>'
      trajectories.png    the canonical maps from above with every policy's path (the paper's Figure 6)
      trajectories/<world>.png   the same for each world
      video_<world>.mp4   with --video: the camera view the network saw beside the map, the
                          drone's position and the command it chose
      crashes/            crash forensics of every network crash (avoidcli/stages/forensics.py):
                          crashes.json, and <world>.png per crash; summary.json's 'forensics'
                          gives the shares (avoidable at k = 5, 10, 20 ticks before, out of view)
      config.yaml         the resolved config

With ``--shard K/N`` a run flies worlds i with i mod N = K and writes its share (per-world
pictures, ``eval.shard-K-of-N.json``, ``trajectories.shard-K-of-N.npz``); ``avoid merge``
joins the shards into exactly the files above.

Closed loop: all worlds are flown together, in lockstep: each tick every flying drone's
camera frame goes through ``ClipBuffer`` (the same grayscale, resize and clip assembly as
training) and the clips go through the network as batches of ``eval.batch_size``. The
network's input for a drone depends only on that drone's frames, so the outcome of a world
does not depend on the batch size. The baselines (always-straight, the scripted pilot)
need no camera: they fly the same dynamics and geometry without rendering.
"""

from __future__ import annotations

import functools
import inspect
import json
import multiprocessing as mp
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from pathlib import Path

import numpy as np

from avoidcli import CLASS_NAMES
from avoidcli.config import Config, dump_config, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.checkpoint import check_compatible, load_checkpoint
from avoidcli.formats.clips import ClipData
from avoidcli.formats.header import read_json
from avoidcli.formats.shards import collect
from avoidcli.formats.summaries import BASELINE_FORMAT, BASELINE_VERSION, EVAL_FORMAT, EVAL_VERSION
from avoidcli.formats.world import World, load_worlds
from avoidcli.learn.batches import Batches, evaluate_clips
from avoidcli.learn.hardware import numerics, resolve_device
from avoidcli.learn.models import NetworkPolicy, load_policy, model_from_checkpoint
from avoidcli.learn.transforms import ClipBuffer
from avoidcli.sim.env import SUCCESS, AvoidEnv, Flight
from avoidcli.sim.pilots import ScriptedPilot, StraightPilot
from avoidcli.stages import forensics, gen_world
from avoidcli.util.fileio import (
    atomic_path,
    copy_file,
    file_hashes,
    save_npz,
    sha256_file,
    write_json,
    write_text,
)
from avoidcli.util.paths import CRASHES, REPO_WORLDS, RESOLVED_CONFIG, RESULTS, SUMMARY, TRAJECTORIES, TRAJECTORIES_PNG
from avoidcli.util.plots import topdown, trajectories_figure, write_png
from avoidcli.util.reuse import code_digest, json_digest, mismatch
from avoidcli.util.stats import wilson_interval

PAPER_ACCURACY = {"train": 0.96, "test": 0.81}
POLICIES = ("network", "straight", "scripted")
LIVE_WORLDS = 128  # worlds flown at once in closed loop (see run)




@dataclass
class FlightRecord:
    world: World
    policy: str
    canonical: bool
    xy: list = field(default_factory=list)
    actions: list = field(default_factory=list)
    outcome: str = "flying"
    steps: int = 0
    min_clearance_m: float = float("inf")
    poses: list = field(default_factory=list)  # (x_m, y_m, heading_deg) per tick, network flights (forensics)
    views: deque = field(default_factory=lambda: deque(maxlen=forensics.FRAMES))  # the network's last frames

    def row(self, sim_dt: float) -> dict:
        w = self.world
        xy = np.array(self.xy)
        progress = float(xy[-1, 0] - w.start_x_m) if len(xy) else 0.0
        acts = np.array(self.actions)
        return {"world": w.name, "world_sha256": w.sha256, "canonical": self.canonical, "policy": self.policy,
                "outcome": self.outcome, "success": self.outcome == SUCCESS, "progress_m": round(progress, 3),
                "progress_frac": round(min(1.0, progress / (w.goal_x_m - w.start_x_m)), 4),
                "time_s": round(self.steps * sim_dt, 3), "steps": self.steps,
                "min_clearance_m": round(float(self.min_clearance_m), 4),
                "switches": int((np.diff(acts) != 0).sum()) if len(acts) > 1 else 0}


# ------------------------------------------------------------------ closed loop
class EnvGroup:
    """Some worlds' environments and clip buffers, stepped together.

    ``reset()`` and ``step({i: action})`` return, per world index ``i``, the new clip (exactly
    as ``ClipBuffer`` builds it), the info dict, whether the flight ended, and the camera frame
    when ``i`` is filmed.
    """

    def __init__(self, items: list[tuple[int, World]], sim, clip_length: int, image_size, filmed: set[int]):
        self.envs = {i: AvoidEnv(w, sim) for i, w in items}
        self.buffers = {i: ClipBuffer(clip_length, tuple(image_size)) for i, _ in items}
        self.filmed = filmed

    def _out(self, i, o, info, done):
        return self.buffers[i].push(o), info, done, (o if i in self.filmed else None)

    def reset(self) -> dict:
        out = {}
        for i, env in self.envs.items():
            o, info = env.reset(seed=0)
            out[i] = self._out(i, o, info, False)
        return out

    def step(self, actions: dict) -> dict:
        out = {}
        for i, a in actions.items():
            o, _, term, trunc, info = self.envs[i].step(int(a))
            out[i] = self._out(i, o, info, term or trunc)
        return out

    def close(self) -> None:
        for env in self.envs.values():
            env.close()


def _group_worker(conn, items, sim, clip_length, image_size, filmed) -> None:
    group = EnvGroup(items, sim, clip_length, image_size, filmed)
    try:
        while True:
            cmd, arg = conn.recv()
            if cmd == "close":
                break
            conn.send(group.reset() if cmd == "reset" else group.step(arg))
    finally:
        group.close()
        conn.close()


def _worker_context():
    """Eval's worker processes fork from a server that has imported this module (and so the
    simulator and torch) once; never from this process's threads or PyBullet clients."""
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["avoidcli.stages.eval"])
    return ctx


class ProcessGroups:
    """``EnvGroup``s in worker processes: rendering, the bulk of a tick, runs in parallel, and
    each group's reply is asked for apart (``send``, ``recv``), so that this process decides for
    one group while the others render (``fly_network_lockstep``)."""

    def __init__(self, items, sim, clip_length, image_size, filmed, workers: int):
        ctx = _worker_context()
        self.conns, self.procs = [], []
        for w in range(workers):
            mine = items[w::workers]
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_group_worker, args=(child, mine, sim, clip_length, image_size, filmed), daemon=True)
            p.start()
            child.close()
            self.conns.append(parent)
            self.procs.append(p)

    def send(self, w: int, cmd: str, arg=None) -> None:
        self.conns[w].send((cmd, arg))

    def recv(self, w: int) -> dict:
        return self.conns[w].recv()

    def close(self) -> None:
        for c in self.conns:
            c.send(("close", None))
        for p in self.procs:
            p.join(timeout=10)


@dataclass
class _Lockstep:
    """The bookkeeping of a lockstep flight: what each tick's clips and replies add to the records."""

    policy: object
    worlds: list
    records: list
    filmed: set
    films: dict
    batch_size: int
    decisions: int = 0

    def start(self, state: dict) -> list[int]:
        """Record the start poses of ``state``'s worlds; return their indices (all flying)."""
        for i, (_, info, _, _) in state.items():
            self.records[i].xy.append((info["x_m"], info["y_m"]))
            self.records[i].poses.append((info["x_m"], info["y_m"], info["heading_deg"]))
            self.records[i].min_clearance_m = info["clearance_m"]
        return sorted(state)

    def decide(self, state: dict, active: list[int]) -> dict[int, int]:
        """The network's command for each world in ``active`` from its clip in ``state``."""
        clips = np.stack([state[i][0] for i in active])
        heading = np.radians([state[i][1]["heading_deg"] for i in active]).astype(np.float32)
        actions = np.concatenate([self.policy.act(clips[j:j + self.batch_size], heading[j:j + self.batch_size])
                                  for j in range(0, len(active), self.batch_size)])
        self.decisions += len(active)
        for i, a, clip in zip(active, actions, clips):
            self.records[i].views.append(clip[-1].copy())
            if i in self.filmed:
                self.films[self.worlds[i].name].append((state[i][3], clip[-1], int(a), self.records[i].xy[-1]))
        return {i: int(a) for i, a in zip(active, actions)}

    def absorb(self, actions: dict[int, int], state: dict) -> list[int]:
        """Record the tick ``actions`` led to (``state``); return the worlds still flying."""
        still = []
        for i, a in actions.items():
            rec = self.records[i]
            _, info, done, _ = state[i]
            rec.actions.append(a)
            rec.xy.append((info["x_m"], info["y_m"]))
            rec.poses.append((info["x_m"], info["y_m"], info["heading_deg"]))
            rec.steps = info["step"]
            rec.min_clearance_m = min(rec.min_clearance_m, info["clearance_m"])
            if done:
                rec.outcome = info["outcome"]
            else:
                still.append(i)
        return still


def fly_network_lockstep(policy, worlds: list[World], canonical: list[bool], cfg: Config, batch_size: int,
                         video_names: set[str] | None = None, progress: bool = True,
                         workers: int = 1, threads: int = 0) -> tuple[list[FlightRecord], dict]:
    """Fly the network on every world at once; return the flights and any filmed frames.

    With ``workers > 1`` the worlds are shared out among that many processes. A network on the
    CPU that its file rebuilds (``policy.path``) goes with them: each process steps its worlds
    together and decides for them with its own copy on one thread, so rendering and the
    network's forward passes fill both cores with nothing waiting on one process ("shares").
    Otherwise (a GPU, or a policy object without a file) the network stays here and the ticks
    are pipelined: this process takes one group's reply, decides for its worlds and sends their
    commands, then takes the next group's, so the forward pass for one group runs while the
    others render; it runs on ``threads`` CPU threads (0: one, as the renderers take the other
    cores; a thread that waits for the others spins and takes their core). A world's clip
    depends on that world alone: results do not depend on ``workers`` or ``batch_size``.
    """
    from tqdm import tqdm  # only long loops show progress

    items = list(enumerate(worlds))
    filmed = {i for i, w in items if w.name in (video_names or ())}
    workers = max(1, min(workers, len(worlds)))
    records = [FlightRecord(w, "network", c) for w, c in zip(worlds, canonical)]
    films: dict[str, list] = {n: [] for n in (video_names or ())}
    book = _Lockstep(policy, worlds, records, filmed, films, batch_size)
    max_steps = max(Flight(w, cfg.sim).max_steps for w in worlds)
    bar = tqdm(total=max_steps, desc="eval (network, lockstep)", unit="tick", disable=not progress)
    t0 = time.perf_counter()
    try:
        if workers == 1:
            _fly_together(book, items, cfg.sim, policy, filmed, bar.update)
        elif _rebuilt_in_workers(policy):
            _fly_shares(book, items, canonical, cfg, filmed, workers, bar)
        else:
            _fly_pipelined(book, items, cfg.sim, policy, filmed, workers, threads, bar)
    finally:
        bar.close()
    elapsed = time.perf_counter() - t0
    return records, {"films": films, "decisions": book.decisions, "elapsed_s": elapsed}


def _fly_together(book: _Lockstep, items, sim, policy, filmed: set, on_tick) -> None:
    """``items``' worlds in one ``EnvGroup`` here, decided together tick by tick."""
    group = EnvGroup(items, sim, policy.clip_length, policy.image_size, filmed)
    try:
        state = group.reset()
        active = book.start(state)
        while active:
            actions = book.decide(state, active)
            state = group.step(actions)
            active = book.absorb(actions, state)
            on_tick(1)
    finally:
        group.close()


def _rebuilt_in_workers(policy) -> bool:
    """Whether worker processes can load their own copy of ``policy`` and fly it as it flies here."""
    return bool(getattr(policy, "path", "")) and str(getattr(policy, "device", "cpu")).startswith("cpu")


def _share_worker(conn, policy_path: str, items, canonical, cfg: Config, batch_size: int, filmed: set) -> None:
    """One process's share of a lockstep flight (``_fly_shares``): its worlds flown together with its
    own copy of the network on one thread; sends ('tick', n) as it goes, then ('done', flights)."""
    import torch  # the worker's own network

    try:
        torch.set_num_threads(1)  # the share's processes split the cores between them
        policy = load_policy(policy_path, device="cpu")
        records = {i: FlightRecord(w, "network", c) for (i, w), c in zip(items, canonical)}
        films: dict[str, list] = {w.name: [] for i, w in items if i in filmed}
        book = _Lockstep(policy, dict(items), records, filmed, films, batch_size)
        ticks = [0]

        def on_tick(n: int) -> None:
            ticks[0] += n
            if ticks[0] % 25 == 0:
                conn.send(("tick", ticks[0]))

        _fly_together(book, items, cfg.sim, policy, filmed, on_tick)
        conn.send(("done", (records, films, book.decisions, ticks[0])))
    except BaseException:  # the parent raises it; a worker's traceback alone would be lost
        conn.send(("error", traceback.format_exc()))
    finally:
        conn.close()


def _fly_shares(book: _Lockstep, items, canonical, cfg: Config, filmed: set, workers: int, bar) -> None:
    """Each of ``workers`` processes flies every ``workers``-th world with its own network (see
    fly_network_lockstep); their flights land in ``book``'s records as if flown here."""
    ctx = _worker_context()
    conns, procs, ticks = {}, [], [0] * workers
    for w in range(workers):
        parent, child = ctx.Pipe()
        share = items[w::workers]
        p = ctx.Process(target=_share_worker, daemon=True,
                        args=(child, book.policy.path, share, [canonical[i] for i, _ in share], cfg, book.batch_size, filmed))
        p.start()
        child.close()
        conns[parent] = w
        procs.append(p)
    try:
        while conns:
            for conn in wait(list(conns)):
                w = conns[conn]
                try:
                    kind, payload = conn.recv()
                except EOFError:
                    raise AvoidError(f"eval: worker {w} of {workers} died without a word (out of memory?); "
                                     "rerun with --set eval.workers=1") from None
                if kind == "error":
                    raise RuntimeError(f"eval worker {w} failed:\n{payload}")
                if kind == "tick":
                    ticks[w] = payload
                else:
                    records, films, decisions, ticks[w] = payload
                    for i, rec in records.items():
                        rec.world = book.worlds[i]  # the caller's World objects, not the worker's copies
                        book.records[i] = rec
                    for name, frames in films.items():
                        book.films[name] = frames
                    book.decisions += decisions
                    del conns[conn]
                bar.update(max(ticks) - bar.n)
    finally:
        for p in procs:
            p.join(timeout=10)
            if p.is_alive():
                p.kill()


def _fly_pipelined(book: _Lockstep, items, sim, policy, filmed: set, workers: int, threads: int, bar) -> None:
    """The worlds' environments in ``workers`` processes, the network here (see fly_network_lockstep)."""
    import torch  # torch takes a second to import; modules that only sometimes need it keep it here

    procs = ProcessGroups(items, sim, policy.clip_length, policy.image_size, filmed, workers)
    before = torch.get_num_threads()
    torch.set_num_threads(threads or 1)
    try:
        for w in range(workers):
            procs.send(w, "reset")
        state: dict = {}
        sent: dict[int, dict[int, int] | None] = dict.fromkeys(range(workers))  # each group's commands in flight
        ticks = [0] * workers
        while sent:
            for w in list(sent):
                reply = procs.recv(w)
                state.update(reply)
                active = book.start(reply) if sent[w] is None else book.absorb(sent[w], reply)
                for i in set(reply) - set(active):
                    del state[i]  # a world that ended holds no clip any more
                if not active:
                    del sent[w]
                    continue
                sent[w] = book.decide(state, active)
                procs.send(w, "step", sent[w])
                ticks[w] += 1
            bar.update(max(ticks) - bar.n)
    finally:
        torch.set_num_threads(before)
        procs.close()


BASELINE_CODE = ("avoidcli.sim.env", "avoidcli.sim.pilots")  # what flies a baseline, besides fly_baseline


def baseline_key(name: str, world: World, cfg: Config) -> dict:
    """What a baseline's flight depends on: the policy, the world's content, the simulator's
    config, (for the scripted pilot) its config, and the code that flies it (``fly_baseline``
    and the simulator and pilot modules, ``reuse.code_digest``); not the network, the variant
    or eval's options. Equal keys, equal flights: the flight is deterministic in these."""
    return {"policy": name, "world_sha256": world.sha256, "sim_sha256": json_digest(to_dict(cfg.sim)),
            "pilot_sha256": json_digest(to_dict(cfg.pilot)) if name == "scripted" else None,
            "code_sha256": _baseline_code()}


@functools.lru_cache(maxsize=1)
def _baseline_code() -> str:
    return json_digest([code_digest(*BASELINE_CODE), inspect.getsource(_FLOWN_BY)])


def cached_baseline(name: str, world: World, canonical: bool, cfg: Config, cache: Path | None) -> FlightRecord:
    """``fly_baseline``, reusing a flight stored in ``cache`` under the same key (baseline_key).

    Each flight is one file ``<cache>/<policy>-<sha256 first 16 of the key without its code>.json``:
    format avoid.baseline-flight v1, key (policy, world_sha256, sim_sha256, pilot_sha256,
    code_sha256), world (name, for people), outcome, steps, min_clearance_m, actions,
    xy [[x_m, y_m] per tick]. A file whose key differs (other code, say) is flown again and
    overwritten. JSON keeps Python floats exactly, so a reused flight gives the bytes a new one gives."""

    if cache is None:
        return fly_baseline(name, world, canonical, cfg)
    key = baseline_key(name, world, cfg)
    path = Path(cache) / f"{name}-{json_digest({k: v for k, v in key.items() if k != 'code_sha256'})[:16]}.json"
    if path.is_file():
        stored = read_json(path, BASELINE_FORMAT, BASELINE_VERSION, f"delete {path}; eval flies it again")
        if mismatch(stored.get("key"), key) is None:
            rec = FlightRecord(world, name, canonical, xy=[tuple(p) for p in stored["xy"]], actions=stored["actions"],
                               outcome=stored["outcome"], steps=stored["steps"])
            rec.min_clearance_m = stored["min_clearance_m"]
            return rec
    rec = fly_baseline(name, world, canonical, cfg)
    write_json(path, {"format": BASELINE_FORMAT, "version": BASELINE_VERSION, "key": key, "world": world.name,
                      "outcome": rec.outcome, "steps": rec.steps, "min_clearance_m": rec.min_clearance_m,
                      "actions": [int(a) for a in rec.actions], "xy": [list(p) for p in rec.xy]})
    return rec


def fly_baseline(name: str, world: World, canonical: bool, cfg: Config) -> FlightRecord:
    """Always-straight or the scripted pilot, without a camera (they do not look)."""
    flight = Flight(world, cfg.sim)
    pilot = ScriptedPilot(world, cfg.sim, cfg.pilot) if name == "scripted" else StraightPilot()
    rec = FlightRecord(world, name, canonical)
    rec.xy.append((flight.pose.x_m, flight.pose.y_m))
    rec.min_clearance_m = flight.clearance_m
    while flight.outcome == "flying":
        a = pilot.act(None, flight.info())
        flight.step(a)
        rec.actions.append(a)
        rec.xy.append((flight.pose.x_m, flight.pose.y_m))
    rec.outcome, rec.steps, rec.min_clearance_m = flight.outcome, flight.steps, flight.min_clearance_m
    return rec


_FLOWN_BY = fly_baseline  # the function whose source is in the baselines' key (whatever the name is bound to later)


# ----------------------------------------------------------------------- offline
def offline_accuracy(checkpoint_path, clips_dir, device: str, splits: tuple[str, ...] = ("test", "train"),
                     train_sample: int = 0) -> dict:
    """Accuracy, loss and confusion on preprocess's splits. ``train_sample`` > 0: the train split's figures
    from a seeded sample of that many of its clips (all when it holds fewer): the train split of DAgger's
    aggregated data grows to tens of thousands of clips, and its accuracy is a diagnostic; the test split
    is always whole."""

    import torch  # torch takes a second to import; modules that only sometimes need it keep it here

    ck = load_checkpoint(checkpoint_path)
    data = ClipData(clips_dir)
    check_compatible(ck, {"clip_length": data.clip_length, "image_size": list(data.image_size)}, Path(checkpoint_path))
    dev = resolve_device(device)
    model = model_from_checkpoint(ck)
    # in the network's own layout (channels-last 3D for the 3D-CNN): oneDNN's fast convolutions,
    # 1.9x the clips per second of the default layout, in fp32 as the network flies
    channels_last = model.memory_format is torch.channels_last_3d  # every model names its layout
    model = model.to(dev, memory_format=torch.channels_last_3d) if channels_last else model.to(dev)
    batches = Batches(data, 0, 256, False)
    out = {}
    for split in splits:
        clips = data.clips(split)
        of = len(clips)
        if split == "train" and 0 < train_sample < of:  # a fixed seed: the same sample for the same clips
            clips = np.sort(np.random.default_rng([0, 26]).choice(clips, train_sample, replace=False))
        r = evaluate_clips(model, batches, clips, ck["data"]["norm_mean"], ck["data"]["norm_std"],
                           dev, None, channels_last, batch_size=64)  # 64: the fastest on CPU (cache-sized), measured
        out[split] = {"accuracy": r["acc"], "loss": r["loss"], "clips": r["n"], "confusion": r["confusion"],
                      "paper_accuracy": PAPER_ACCURACY[split], **({"sampled_from": of} if r["n"] < of else {})}
    out["clips_dir"] = str(clips_dir)
    out["class_names"] = list(CLASS_NAMES)
    return out


# --------------------------------------------------------------------------- run
def gather_worlds(cfg: Config, out: Path, extra_sources: list[str] | None = None) -> tuple[list[World], list[bool]]:
    """The worlds to fly: eval.worlds (and extra sources), the canonical maps, fresh ones."""
    ec = cfg.eval
    kind = None if ec.world_kind == "any" else ec.world_kind
    worlds: list[World] = []
    canonical: list[bool] = []
    sources = list(extra_sources) if extra_sources else [s.replace("{run_dir}", cfg.run_dir) for s in ec.worlds]
    for src in sources:
        for w in load_worlds(src, kind=kind):
            worlds.append(w)
            canonical.append(False)
    if ec.canonical:
        for w in load_worlds(REPO_WORLDS, kind="test"):
            if w.name.startswith("canonical"):
                worlds.append(w)
                canonical.append(True)
    if ec.fresh_count:

        fresh_dir = out / "fresh_worlds"
        gen_world.run(cfg, fresh_dir, kinds=("test",), count=ec.fresh_count, seed=ec.fresh_seed, progress=False)
        for w in load_worlds(fresh_dir, kind="test"):
            worlds.append(w)
            canonical.append(False)
    # A world listed twice is flown once, and counts as canonical if either listing is (the
    # repository's worlds/ folder holds the canonical maps too)
    canon_sha = {w.sha256 for w, c in zip(worlds, canonical) if c}
    seen = set()
    uniq = [(w, w.sha256 in canon_sha) for w in worlds if not (w.sha256 in seen or seen.add(w.sha256))]
    if not uniq:
        raise AvoidError("eval: no worlds to fly; pass --worlds DIR, or set eval.canonical / eval.fresh_count")
    return [w for w, _ in uniq], [c for _, c in uniq]


def summarise(rows: list[dict]) -> dict:
    out = {}
    for policy in POLICIES:
        for group, keep in (("all", lambda r: True), ("canonical", lambda r: r["canonical"]),
                            ("unseen", lambda r: not r["canonical"])):
            rs = [r for r in rows if r["policy"] == policy and keep(r)]
            if rs:
                out.setdefault(policy, {})[group] = group_stats(rs)
    return out


def group_stats(rs: list[dict]) -> dict:
    """Success with its Wilson interval, crashes, mean progress and clearance over results rows ``rs`` (not empty)."""
    k = sum(r["success"] for r in rs)
    lo, hi = wilson_interval(k, len(rs))
    return {
        "worlds": len(rs), "successes": k, "success_rate": k / len(rs), "ci95": [lo, hi],
        "crashes": sum(r["outcome"] == "crash" for r in rs),
        "mean_progress_frac": float(np.mean([r["progress_frac"] for r in rs])),
        # how far the crashed flights got along the map, in metres (None without crashes)
        "mean_crash_progress_m": (float(np.mean([r["progress_m"] for r in rs if r["outcome"] == "crash"]))
                                  if any(r["outcome"] == "crash" for r in rs) else None),
        "mean_min_clearance_m": float(np.mean([r["min_clearance_m"] for r in rs])),
    }


def shard_file(k: int, n: int) -> str:
    return f"eval.shard-{k}-of-{n}.json"


def run(cfg: Config, checkpoint: str | Path, out: str | Path, clips_dir: str | Path | None = None,
        world_sources: list[str] | None = None, video: bool = False, progress: bool = True,
        shard: tuple[int, int] | None = None, baseline_cache: str | Path | None = None) -> dict:
    """Evaluate ``checkpoint``; with ``shard=(k, n)`` fly only worlds i with i % n == k and
    leave a shard file for ``merge`` (which writes what one unsharded run writes). With
    ``baseline_cache`` (a folder), the baselines' flights are reused from it where their
    world, simulator and pilot configs are the same (``cached_baseline``), and stored there."""

    ec = cfg.eval
    out = Path(out)
    if ec.threads:
        import torch  # torch takes a second to import; modules that only sometimes need it keep it here

        torch.set_num_threads(ec.threads)
    policy = load_policy(checkpoint, device=str(resolve_device(ec.device)))
    compute = numerics(resolve_device(ec.device), "fp32")  # the network flies in fp32 (NetworkPolicy)
    all_worlds, all_canonical = gather_worlds(cfg, out, world_sources)
    mine = [i for i in range(len(all_worlds)) if shard is None or i % shard[1] == shard[0]]
    worlds, canonical = [all_worlds[i] for i in mine], [all_canonical[i] for i in mine]
    video_names = set()
    if video:
        # the default film is chosen among every world of the run, not the shard's: N shards film what one run films
        video_names = set(ec.video_worlds) or {all_worlds[all_canonical.index(True)].name if any(all_canonical)
                                               else all_worlds[0].name}
        unknown = video_names - {w.name for w in all_worlds}
        if unknown:
            raise AvoidError(f"eval.video_worlds: {', '.join(sorted(unknown))} not among the worlds flown; pick from {', '.join(w.name for w in all_worlds[:5])}, ...")
        video_names &= {w.name for w in worlds}
    out.mkdir(parents=True, exist_ok=True)  # only once every input has been checked

    # Worlds fly in chunks: each live world holds a PyBullet scene (~25 MB), so a suite of
    # hundreds of worlds at once would need gigabytes; a world's flight does not depend on
    # which others fly beside it, so the chunking changes no result
    records, stats = [], {"films": {}, "decisions": 0, "elapsed_s": 0.0}
    for c in range(0, len(worlds), LIVE_WORLDS):
        recs, st = fly_network_lockstep(policy, worlds[c:c + LIVE_WORLDS], canonical[c:c + LIVE_WORLDS], cfg,
                                        ec.batch_size, video_names, progress, ec.workers, ec.threads)
        records += recs
        stats["films"].update({name: frames for name, frames in st["films"].items() if frames})
        stats["decisions"] += st["decisions"]
        stats["elapsed_s"] += st["elapsed_s"]
    if ec.baselines:
        for name in ("straight", "scripted"):
            records += [cached_baseline(name, w, c, cfg, baseline_cache) for w, c in zip(worlds, canonical)]
    dt = 1.0 / cfg.sim.control_hz
    rows = [r.row(dt) for r in records]
    crashes = write_forensics(out, [r for r in records if r.policy == "network" and r.outcome == "crash"], cfg)
    offline = None
    if ec.offline and clips_dir is not None and (shard is None or shard[0] == 0) and isinstance(policy, NetworkPolicy):
        offline = offline_accuracy(checkpoint, clips_dir, ec.device, train_sample=ec.offline_train_clips)

    # ---- per-world files (a shard writes its own worlds' share)
    by_world: dict[str, list] = {}
    for r in records:
        by_world.setdefault(r.world.name, []).append((r.policy, np.array(r.xy), r.outcome == "crash"))
    (out / "trajectories").mkdir(exist_ok=True)
    for w in worlds:
        write_png(out / "trajectories" / f"{w.name}.png", trajectories_figure(w, by_world[w.name]))
    for name, frames in stats["films"].items():
        _write_video(out / f"video_{name}.mp4", next(w for w in worlds if w.name == name), frames, policy.image_size)
    tracks = {f"{r.policy}/{r.world.name}": np.array(r.xy, np.float32) for r in records}
    world_list = [{"name": w.name, "sha256": w.sha256, "canonical": c} for w, c in zip(all_worlds, all_canonical)]
    ck = {"path": str(checkpoint), "sha256": sha256_file(checkpoint), "step": policy.checkpoint["step"]}
    if shard is not None:
        save_npz(out / f"trajectories.shard-{shard[0]}-of-{shard[1]}.npz", tracks)
        write_json(out / shard_file(*shard), {"format": EVAL_FORMAT + ".shard", "version": EVAL_VERSION,
                                              "shard": list(shard), "worlds": world_list, "checkpoint": ck,
                                              "rows": rows, "offline": offline, "crashes": crashes,
                                              "compute": compute})
        write_text(out / RESOLVED_CONFIG, dump_config(cfg))
        return {"shard": list(shard), "rows": rows, "closed_loop": stats}
    write_text(out / RESOLVED_CONFIG, dump_config(cfg))
    summary = write_combined(out, world_list, rows, tracks, offline, ck, crashes, compute)
    summary["_closed_loop"] = {"decisions": stats["decisions"], "elapsed_s": stats["elapsed_s"]}
    return summary




def write_forensics(out: Path, crashed: list[FlightRecord], cfg: Config) -> list[dict]:
    """Each crash's forensics entry (``forensics.analyse``) and picture ``crashes/<world>.png``."""
    (out / "crashes").mkdir(parents=True, exist_ok=True)
    entries = []
    for rec in crashed:
        entry, rescues = forensics.analyse(rec, cfg)
        write_png(out / "crashes" / f"{rec.world.name}.png", forensics.picture(rec, entry, rescues))
        entries.append(entry)
    return entries


def write_combined(out: Path, world_list: list[dict], rows: list[dict], tracks: dict, offline, checkpoint: dict,
                   crashes: list[dict], compute: dict | list | None) -> dict:
    """results.jsonl, trajectories.npz, trajectories.png, crashes/crashes.json and summary.json,
    in the run's world order."""
    import cv2  # OpenCV loads only where pictures are made


    order = {w["name"]: i for i, w in enumerate(world_list)}
    pol = {p: i for i, p in enumerate(POLICIES)}
    rows = sorted(rows, key=lambda r: (pol[r["policy"]], order[r["world"]]))
    write_text(out / RESULTS, "".join(json.dumps(r) + "\n" for r in rows))
    save_npz(out / "trajectories.npz", {f"{r['policy']}/{r['world']}": tracks[f"{r['policy']}/{r['world']}"] for r in rows})
    canon = [w["name"] for w in world_list if w["canonical"]] or [w["name"] for w in world_list[:3]]
    figs = [cv2.imread(str(out / "trajectories" / f"{n}.png")) for n in canon]
    write_png(out / TRAJECTORIES_PNG, _stack(figs))
    crashes = sorted(crashes, key=lambda e: order[e["world"]])
    shares = forensics.share_summary(crashes)
    (out / "crashes").mkdir(exist_ok=True)
    write_json(out / CRASHES, {"format": forensics.CRASHES_FORMAT, "version": forensics.CRASHES_VERSION,
                               "ks": list(forensics.KS), "frames": forensics.FRAMES, "shares": shares,
                               "crashes": crashes})
    written = [RESULTS, TRAJECTORIES, TRAJECTORIES_PNG, RESOLVED_CONFIG, CRASHES,
               *sorted(str(p.relative_to(out)) for p in (out / "trajectories").glob("*.png")),
               *sorted(str(p.relative_to(out)) for p in (out / "crashes").glob("*.png")),
               *sorted(p.name for p in out.glob("video_*.mp4"))]
    summary = {
        "format": EVAL_FORMAT, "version": EVAL_VERSION, "checkpoint": checkpoint, "worlds": world_list,
        "policies": summarise(rows), "offline": offline, "forensics": shares,
        "paper": {"train_accuracy": 0.96, "test_accuracy": 0.81, "test_maps_crossed": "3/3"},
        "compute": compute,  # where the network flew (hardware.numerics); a merge lists each shard's that differs
        "files": file_hashes(out, [f for f in written if (out / f).is_file()]),
    }
    write_json(out / SUMMARY, summary)  # last: an eval folder with summary.json is a finished one
    return summary


def merge(shard_dirs: list[str | Path], out: str | Path) -> dict:
    """Join ``eval --shard K/N`` folders into what one unsharded eval writes."""

    shards = collect(shard_dirs, "eval.shard-*-of-*.json", "eval", ("worlds",))
    first = shards[0][1]
    for k, (d, m) in shards.items():  # paths may differ between machines; the weights may not
        if m["checkpoint"]["sha256"] != first["checkpoint"]["sha256"]:
            raise AvoidError(f"{d}: shard {k} flew another checkpoint than shard 0")
    out = Path(out)
    (out / "trajectories").mkdir(parents=True, exist_ok=True)
    rows, tracks, crashes = [], {}, []
    for k, (d, m) in sorted(shards.items()):
        rows += m["rows"]
        crashes += m.get("crashes", [])
        with np.load(d / f"trajectories.shard-{k}-of-{m['shard'][1]}.npz") as z:
            tracks.update({key: z[key] for key in z.files})
        for sub in ("trajectories", "crashes"):
            (out / sub).mkdir(exist_ok=True)
            for png in (d / sub).glob("*.png"):
                if png.resolve() != (out / sub / png.name).resolve():
                    copy_file(png, out / sub / png.name)
        for vid in d.glob("video_*.mp4"):
            if vid.resolve() != (out / vid.name).resolve():
                copy_file(vid, out / vid.name)
    if (shards[0][0] / RESOLVED_CONFIG).is_file() and (shards[0][0] / RESOLVED_CONFIG).resolve() != (out / RESOLVED_CONFIG).resolve():
        copy_file(shards[0][0] / RESOLVED_CONFIG, out / RESOLVED_CONFIG)
    computes = [m.get("compute") for _, (_, m) in sorted(shards.items())]
    distinct = [c for i, c in enumerate(computes) if c not in computes[:i]]
    return write_combined(out, first["worlds"], rows, tracks, first["offline"], first["checkpoint"], crashes,
                          distinct[0] if len(distinct) == 1 else distinct)


def _stack(images: list[np.ndarray]) -> np.ndarray:
    w = max(i.shape[1] for i in images)
    pad = [np.pad(i, ((0, 6), (0, w - i.shape[1]), (0, 0)), constant_values=255) for i in images]
    return np.concatenate(pad, axis=0)


def _write_video(path: Path, world: World, frames: list, image_size) -> None:
    """Camera view (as flown, and as the network saw it) beside the map with position and command."""
    import cv2  # OpenCV loads only where pictures are made


    base, to_px = topdown(world, px_per_m=6.0)
    side = 192
    names = {0: "LEFT", 1: "RIGHT", 2: "STRAIGHT"}
    h = max(side, base.shape[0] + 40)
    width = 2 * side + base.shape[1] + 20
    with atomic_path(path) as tmp:
        vw = cv2.VideoWriter(str(tmp) + ".mp4", cv2.VideoWriter_fourcc(*"mp4v"), 15, (width, h))
        trail = []
        for rgb, seen, action, (x, y) in frames:
            canvas = np.full((h, width, 3), 255, np.uint8)
            canvas[:side, :side] = cv2.resize(rgb[:, :, ::-1], (side, side), interpolation=cv2.INTER_NEAREST)
            canvas[:side, side:2 * side] = cv2.cvtColor(
                cv2.resize(seen, (side, side), interpolation=cv2.INTER_NEAREST), cv2.COLOR_GRAY2BGR)
            m = base.copy()
            trail.append((x, y))
            px, py = to_px(np.array(trail)[:, 0], np.array(trail)[:, 1])
            cv2.polylines(m, [np.stack([px, py], 1).reshape(-1, 1, 2)], False, (200, 80, 20), 2)
            cv2.circle(m, (int(px[-1]), int(py[-1])), 4, (0, 0, 255), -1)
            canvas[40:40 + m.shape[0], 2 * side + 20:2 * side + 20 + m.shape[1]] = m
            cv2.putText(canvas, f"command: {names[action]}", (2 * side + 20, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.7,
                        (0, 0, 0), 2, cv2.LINE_AA)
            vw.write(canvas)
        vw.release()
        Path(str(tmp) + ".mp4").replace(tmp)
