"""Lockstep flight: a network flying many worlds at once, one tick for all of them at a time.

Each tick every flying drone's camera frame goes through ``ClipBuffer`` (the same grayscale,
resize and clip assembly as training) and the clips go through the network in batches. A
world's clip depends on that world alone, so a world's flight does not depend on which worlds
fly beside it, on the batch size, or on the backend that steps them:

- ``together``: every world's environment here, decided together (one process);
- ``shares``: the worlds shared out among worker processes, each with its own copy of the
  network on one thread (what the policy's ``worker_copy`` rebuilds: sim/policy.py), so rendering and
  forward passes fill every core with nothing waiting on one process;
- ``pipelined``: the environments in worker processes, the network here (a GPU, or a policy
  object without a file): this process takes one group's reply, decides for its worlds and
  sends their commands, then takes the next group's, so one group's forward pass runs while
  the others render.

``fly_lockstep`` picks the backend (``backend='auto'``) or is told one; every backend fills the
same ``FlightRecord`` per world, and the tests fly each against ``together``.
"""

from __future__ import annotations

import multiprocessing as mp
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from multiprocessing.connection import wait

import numpy as np

from avoidcli.config import SimConfig
from avoidcli.errors import AvoidError
from avoidcli.formats.world import World
from avoidcli.sim import policy as policy_interface
from avoidcli.sim.env import SUCCESS, AvoidEnv, Flight
from avoidcli.sim.observation import ClipBuffer

FRAMES_KEPT = 20  # the network's last frames kept with each flight (crash forensics shows them)
BACKENDS = ("together", "shares", "pipelined")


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
    views: deque = field(default_factory=lambda: deque(maxlen=FRAMES_KEPT))  # the network's last frames

    def row(self, sim_dt: float) -> dict:
        w = self.world
        xy = np.array(self.xy)
        progress = float(xy[-1, 0] - w.start_x_m) if len(xy) else 0.0
        acts = np.array(self.actions)
        return {
            "world": w.name,
            "world_sha256": w.sha256,
            "canonical": self.canonical,
            "policy": self.policy,
            "outcome": self.outcome,
            "success": self.outcome == SUCCESS,
            "progress_m": round(progress, 3),
            "progress_frac": round(min(1.0, progress / (w.goal_x_m - w.start_x_m)), 4),
            "time_s": round(self.steps * sim_dt, 3),
            "steps": self.steps,
            "min_clearance_m": round(float(self.min_clearance_m), 4),
            "switches": int((np.diff(acts) != 0).sum()) if len(acts) > 1 else 0,
        }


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


def _worker_context(*preload: str):
    """Eval's worker processes fork from a server that has imported this module (and so the
    simulator), and ``preload`` (the module of a policy's worker copy, and so torch), once; never
    from this process's threads or PyBullet clients."""
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["avoidcli.sim.lockstep", *preload])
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
        actions = np.concatenate(
            [
                self.policy.act(clips[j : j + self.batch_size], heading[j : j + self.batch_size])
                for j in range(0, len(active), self.batch_size)
            ]
        )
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


def fly_lockstep(
    policy,
    worlds: list[World],
    sim: SimConfig,
    *,
    canonical: list[bool] | None = None,
    batch_size: int = 64,
    video_names: set[str] | None = None,
    progress: bool = True,
    workers: int = 1,
    threads: int = 0,
    backend: str = "auto",
) -> tuple[list[FlightRecord], dict]:
    """Fly ``policy`` on every world at once; return one ``FlightRecord`` per world (in order) and
    {films: world name -> frames for ``video_names``, decisions, elapsed_s}.

    ``backend`` 'auto': ``together`` for one worker, ``shares`` where the workers can rebuild the
    network from its file on the CPU, else ``pipelined`` (module docstring). ``threads``: the
    pipelined network's CPU threads (0: one, as the renderers take the other cores; a thread
    that waits for the others spins and takes their core)."""
    from tqdm import tqdm  # only long loops show progress

    canonical = canonical or [False] * len(worlds)
    workers = max(1, min(workers, len(worlds)))
    backend = choose_backend(policy, workers) if backend == "auto" else backend
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r}: one of {', '.join(BACKENDS)} or auto")
    items = list(enumerate(worlds))
    filmed = {i for i, w in items if w.name in (video_names or ())}
    records = [FlightRecord(w, "network", c) for w, c in zip(worlds, canonical)]
    films: dict[str, list] = {n: [] for n in (video_names or ())}
    book = _Lockstep(policy, worlds, records, filmed, films, batch_size)
    max_steps = max(Flight(w, sim).max_steps for w in worlds)
    bar = tqdm(total=max_steps, desc="eval (network, lockstep)", unit="tick", disable=not progress)
    t0 = time.perf_counter()
    try:
        if backend == "together":
            _fly_together(book, items, sim, bar.update)
        elif backend == "shares":
            _fly_shares(book, items, sim, workers, bar)
        else:
            _fly_pipelined(book, items, sim, workers, threads, bar)
    finally:
        bar.close()
    return records, {"films": films, "decisions": book.decisions, "elapsed_s": time.perf_counter() - t0}


def choose_backend(policy, workers: int) -> str:
    """``together`` for one worker; ``shares`` where worker processes can build their own copy of
    ``policy`` that flies as it flies here (its ``worker_copy``: a CPU network with a file); else ``pipelined``."""
    if workers <= 1:
        return "together"
    return "shares" if policy_interface.worker_copy(policy) is not None else "pipelined"


def _fly_together(book: _Lockstep, items, sim: SimConfig, on_tick) -> None:
    """``items``' worlds in one ``EnvGroup`` here, decided together tick by tick."""
    group = EnvGroup(items, sim, book.policy.clip_length, book.policy.image_size, book.filmed)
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


class _TickReporter:
    """A share's progress: counts ticks and tells the parent every 25th."""

    def __init__(self, conn):
        self.conn, self.ticks = conn, 0

    def __call__(self, n: int) -> None:
        self.ticks += n
        if self.ticks % 25 == 0:
            self.conn.send(("tick", self.ticks))


def _share_worker(conn, make_policy, items, canonical, sim: SimConfig, batch_size: int, filmed: set) -> None:
    """One process's share of a lockstep flight (``_fly_shares``): its worlds flown together with its
    own copy of the network on one thread (``make_policy``, the policy's ``worker_copy``); sends
    ('tick', n) as it goes, then ('done', flights)."""
    try:
        policy = make_policy()
        records = {i: FlightRecord(w, "network", c) for (i, w), c in zip(items, canonical)}
        films: dict[str, list] = {w.name: [] for i, w in items if i in filmed}
        book = _Lockstep(policy, dict(items), records, filmed, films, batch_size)
        report = _TickReporter(conn)
        _fly_together(book, items, sim, report)
        conn.send(("done", (records, films, book.decisions, report.ticks)))
    except BaseException:  # the parent raises it; a worker's traceback alone would be lost
        conn.send(("error", traceback.format_exc()))
    finally:
        conn.close()


def _fly_shares(book: _Lockstep, items, sim: SimConfig, workers: int, bar) -> None:
    """Each of ``workers`` processes flies every ``workers``-th world with its own network; their
    flights land in ``book``'s records as if flown here."""
    make_policy = policy_interface.worker_copy(book.policy)
    if make_policy is None:
        raise ValueError("lockstep: the shares backend needs a policy with a worker_copy (sim/policy.py)")
    ctx = _worker_context(type(make_policy).__module__)
    conns, procs, ticks = {}, [], [0] * workers
    for w in range(workers):
        parent, child = ctx.Pipe()
        share = items[w::workers]
        canonical = [book.records[i].canonical for i, _ in share]
        args = (child, make_policy, share, canonical, sim, book.batch_size, book.filmed)
        p = ctx.Process(target=_share_worker, daemon=True, args=args)
        p.start()
        child.close()
        conns[parent] = w
        procs.append(p)
    try:
        while conns:
            for conn in wait(list(conns)):
                w = conns[conn]
                kind, payload = _receive(conn, w, workers)
                if kind == "tick":
                    ticks[w] = payload
                else:
                    records, films, decisions, ticks[w] = payload
                    for i, rec in records.items():
                        rec.world = book.worlds[i]  # the caller's World objects, not the worker's copies
                        book.records[i] = rec
                    book.films.update(films)
                    book.decisions += decisions
                    del conns[conn]
                bar.update(max(ticks) - bar.n)
    finally:
        for p in procs:
            p.join(timeout=10)
            if p.is_alive():
                p.kill()


def _receive(conn, w: int, workers: int) -> tuple[str, object]:
    """A share's next message; its death or its exception raised here, with what it said."""
    try:
        kind, payload = conn.recv()
    except EOFError:
        raise AvoidError(
            f"eval: worker {w} of {workers} died without a word (out of memory?); rerun with --set eval.workers=1"
        ) from None
    if kind == "error":
        raise RuntimeError(f"eval worker {w} failed:\n{payload}")
    return kind, payload


def _fly_pipelined(book: _Lockstep, items, sim: SimConfig, workers: int, threads: int, bar) -> None:
    """The worlds' environments in ``workers`` processes, the network here (module docstring)."""
    policy = book.policy
    procs = ProcessGroups(items, sim, policy.clip_length, policy.image_size, book.filmed, workers)
    try:
        with policy_interface.using_threads(policy, threads or 1):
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
        procs.close()
