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
      crashes/            crash forensics of every network crash (avoidcli/flights/forensics.py):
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

import copy
import json
from pathlib import Path
from typing import Callable

import numpy as np

from avoidcli.config import Config, dump_config
from avoidcli.errors import AvoidError
from avoidcli.flights import forensics
from avoidcli.flights.baselines import cached_baseline
from avoidcli.formats.eval_summary import EVAL_FORMAT, EVAL_VERSION, ClosedLoop, EvalRun, EvalSummary, write_summary
from avoidcli.formats.forensics import write_crashes
from avoidcli.formats.shards import collect
from avoidcli.formats.world import World, load_worlds
from avoidcli.learn.hardware import keep_freed_buffers, numerics, resolve_device, torch_threads
from avoidcli.learn.offline import offline_accuracy
from avoidcli.learn.policies import NetworkPolicy, load_policy
from avoidcli.sim.lockstep import FRAMES_KEPT, FlightRecord, fly_lockstep
from avoidcli.stages import gen_world
from avoidcli.util.fileio import copy_file, file_hashes, save_npz, sha256_file, write_json, write_text
from avoidcli.util.paths import CRASHES, REPO_WORLDS, RESOLVED_CONFIG, RESULTS, TRAJECTORIES, TRAJECTORIES_PNG
from avoidcli.util.plots import stack_pictures, trajectories_figure, write_flight_video, write_png
from avoidcli.util.stats import summarise

POLICIES = ("network", "straight", "scripted")
LIVE_WORLDS = 128  # worlds flown at once in closed loop (see run)


# --------------------------------------------------------------------------- run
def world_sources(cfg: Config, extra_sources: list[str] | None = None) -> list[str]:
    """The world files and folders eval flies: the given ones, else eval.worlds with {run_dir} filled in."""
    return (
        [str(s) for s in extra_sources]
        if extra_sources
        else [s.replace("{run_dir}", cfg.run_dir) for s in cfg.eval.worlds]
    )


def gather_worlds(cfg: Config, out: Path, extra_sources: list[str] | None = None) -> tuple[list[World], list[bool]]:
    """The worlds to fly: eval.worlds (and extra sources), the canonical maps, fresh ones."""
    ec = cfg.eval
    kind = None if ec.world_kind == "any" else ec.world_kind
    worlds: list[World] = []
    canonical: list[bool] = []
    for src in world_sources(cfg, extra_sources):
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


def shard_file(k: int, n: int) -> str:
    return f"eval.shard-{k}-of-{n}.json"


def only_these_worlds(cfg: Config, baselines: bool) -> Config:
    """A copy of ``cfg`` whose eval flies only the worlds it is given, as test worlds: no canonical
    maps, no fresh worlds, no offline accuracy; the baselines as asked. What DAgger's validation,
    the suite and the studies fly."""
    c = copy.deepcopy(cfg)
    c.eval.canonical, c.eval.fresh_count, c.eval.offline, c.eval.baselines = False, 0, False, baselines
    c.eval.world_kind = "test"
    return c


def fly_worlds(
    cfg: Config, checkpoint, worlds: str | Path, out: str | Path, baselines: bool = False, progress: bool = True
) -> EvalSummary:
    """``checkpoint`` on exactly the worlds in ``worlds`` (``only_these_worlds``): eval's summary."""
    return run(
        only_these_worlds(cfg, baselines), checkpoint, out, world_sources=[str(worlds)], progress=progress
    ).summary


def _check_privileged_flow(policy, cfg: Config, checkpoint) -> None:
    """A network trained with the privileged flow beside its frames flies only with it, and one
    trained without it only without (the frames would be another width)."""
    flow = getattr(policy, "privileged_flow", False)
    if flow != cfg.sim.privileged_flow:
        raise AvoidError(
            f"{checkpoint}: trained {'with' if flow else 'without'} the privileged flow beside its frames, "
            f"flown {'with' if cfg.sim.privileged_flow else 'without'} it; fly it with "
            f"--set sim.privileged_flow={str(flow).lower()}" + (" --set preprocess.image_size=[32,64]" if flow else "")
        )


def run(
    cfg: Config,
    checkpoint: str | Path,
    out: str | Path,
    clips_dir: str | Path | None = None,
    world_sources: list[str] | None = None,
    video: bool = False,
    progress: bool = True,
    shard: tuple[int, int] | None = None,
    baseline_cache: str | Path | None = None,
    on_flights: Callable[[list[FlightRecord]], None] | None = None,
) -> EvalRun:
    """Evaluate ``checkpoint``; with ``shard=(k, n)`` fly only worlds i with i % n == k and
    leave a shard file for ``merge`` (which writes what one unsharded run writes). With
    ``baseline_cache`` (a folder), the baselines' flights are reused from it where their
    world, simulator and pilot configs are the same (``cached_baseline``), and stored there.
    ``on_flights`` is given each batch of finished flights as they come (the network's, a chunk of
    worlds at a time, then the baselines'): it only reads them (avoid eval --rerun streams them)."""
    ec = cfg.eval
    out = Path(out)
    device = resolve_device(ec.device)
    with torch_threads(ec.threads):
        if device.type == "cpu":
            keep_freed_buffers()  # each decision's activations reuse the last one's pages
        policy = load_policy(checkpoint, device=str(device))
        _check_privileged_flow(policy, cfg, checkpoint)
        all_worlds, all_canonical = gather_worlds(cfg, out, world_sources)
        mine = [i for i in range(len(all_worlds)) if shard is None or i % shard[1] == shard[0]]
        worlds, canonical = [all_worlds[i] for i in mine], [all_canonical[i] for i in mine]
        video_names = _filmed_worlds(cfg, all_worlds, all_canonical, worlds) if video else set()
        out.mkdir(parents=True, exist_ok=True)  # only once every input has been checked
        records, stats = _fly_network(policy, worlds, canonical, cfg, video_names, progress, on_flights)
        if ec.baselines:
            records += _baselines(worlds, canonical, cfg, baseline_cache, on_flights)
        rows = [r.row(1.0 / cfg.sim.control_hz) for r in records]
        crashes = forensics.write_forensics(
            out, [r for r in records if r.policy == "network" and r.outcome == "crash"], cfg
        )
        offline = None
        if (
            ec.offline
            and clips_dir is not None
            and (shard is None or shard[0] == 0)
            and isinstance(policy, NetworkPolicy)
        ):
            offline = offline_accuracy(checkpoint, clips_dir, ec.device, train_sample=ec.offline_train_clips)
        compute = numerics(device, "fp32")  # where the network flew, on the threads it flew on (fp32: NetworkPolicy)
    _write_world_files(out, worlds, records, stats["films"])
    tracks = {f"{r.policy}/{r.world.name}": np.array(r.xy, np.float32) for r in records}
    world_list = [{"name": w.name, "sha256": w.sha256, "canonical": c} for w, c in zip(all_worlds, all_canonical)]
    ck = {"path": str(checkpoint), "sha256": sha256_file(checkpoint), "step": policy.checkpoint["step"]}
    write_text(out / RESOLVED_CONFIG, dump_config(cfg))
    closed_loop = ClosedLoop(decisions=stats["decisions"], elapsed_s=stats["elapsed_s"])
    if shard is not None:
        save_npz(out / f"trajectories.shard-{shard[0]}-of-{shard[1]}.npz", tracks)
        share = {"rows": rows, "offline": offline, "crashes": crashes, "compute": compute}
        header = {"format": EVAL_FORMAT + ".shard", "version": EVAL_VERSION, "shard": list(shard)}
        write_json(out / shard_file(*shard), {**header, "worlds": world_list, "checkpoint": ck, **share})
        return EvalRun(None, out, closed_loop, shard=tuple(shard), flights=len(rows))
    return EvalRun(write_combined(out, world_list, rows, tracks, offline, ck, crashes, compute), out, closed_loop)


def _baselines(worlds, canonical, cfg: Config, baseline_cache, on_flights) -> list[FlightRecord]:
    """Always-straight's and the scripted pilot's flights of ``worlds`` (from the cache where there)."""
    records = []
    for name in ("straight", "scripted"):
        flown = [cached_baseline(name, w, c, cfg, baseline_cache) for w, c in zip(worlds, canonical)]
        records += flown
        if on_flights is not None:
            on_flights(flown)
    return records


def _filmed_worlds(cfg: Config, all_worlds: list[World], all_canonical: list[bool], worlds: list[World]) -> set[str]:
    """The worlds eval films (``eval.video_worlds``, else the first canonical world, else the first),
    chosen among every world of the run, not the shard's: N shards film what one run films."""
    names = set(cfg.eval.video_worlds) or {
        all_worlds[all_canonical.index(True)].name if any(all_canonical) else all_worlds[0].name
    }
    unknown = names - {w.name for w in all_worlds}
    if unknown:
        raise AvoidError(
            f"eval.video_worlds: {', '.join(sorted(unknown))} not among the worlds flown; "
            f"pick from {', '.join(w.name for w in all_worlds[:5])}, ..."
        )
    return names & {w.name for w in worlds}


def _fly_network(policy, worlds, canonical, cfg: Config, video_names: set[str], progress: bool, on_flights=None):
    """The network on ``worlds`` in lockstep, ``LIVE_WORLDS`` at a time: each live world holds a
    PyBullet scene (~25 MB), so a suite of hundreds of worlds at once would need gigabytes; a
    world's flight does not depend on which others fly beside it, so the chunking changes no result."""
    ec = cfg.eval
    records, stats = [], {"films": {}, "decisions": 0, "elapsed_s": 0.0}
    for c in range(0, len(worlds), LIVE_WORLDS):
        recs, st = fly_lockstep(
            policy,
            worlds[c : c + LIVE_WORLDS],
            cfg.sim,
            canonical=canonical[c : c + LIVE_WORLDS],
            batch_size=ec.batch_size,
            video_names=video_names,
            progress=progress,
            workers=ec.workers,
            threads=ec.threads,
        )
        records += recs
        if on_flights is not None:
            on_flights(recs)
        stats["films"].update({name: frames for name, frames in st["films"].items() if frames})
        stats["decisions"] += st["decisions"]
        stats["elapsed_s"] += st["elapsed_s"]
    return records, stats


def _write_world_files(out: Path, worlds: list[World], records: list[FlightRecord], films: dict) -> None:
    """Each world's picture with every policy's path, and the films (a shard writes its own worlds')."""
    by_world: dict[str, list] = {}
    for r in records:
        by_world.setdefault(r.world.name, []).append((r.policy, np.array(r.xy), r.outcome == "crash"))
    (out / "trajectories").mkdir(exist_ok=True)
    for w in worlds:
        write_png(out / "trajectories" / f"{w.name}.png", trajectories_figure(w, by_world[w.name]))
    for name, frames in films.items():
        write_flight_video(out / f"video_{name}.mp4", next(w for w in worlds if w.name == name), frames)


def write_combined(
    out: Path,
    world_list: list[dict],
    rows: list[dict],
    tracks: dict,
    offline,
    checkpoint: dict,
    crashes: list[dict],
    compute: dict | list | None,
) -> EvalSummary:
    """results.jsonl, trajectories.npz, trajectories.png, crashes/crashes.json and summary.json,
    in the run's world order."""
    import cv2  # OpenCV loads only where pictures are made

    order = {w["name"]: i for i, w in enumerate(world_list)}
    pol = {p: i for i, p in enumerate(POLICIES)}
    rows = sorted(rows, key=lambda r: (pol[r["policy"]], order[r["world"]]))
    write_text(out / RESULTS, "".join(json.dumps(r) + "\n" for r in rows))
    save_npz(
        out / "trajectories.npz", {f"{r['policy']}/{r['world']}": tracks[f"{r['policy']}/{r['world']}"] for r in rows}
    )
    canon = [w["name"] for w in world_list if w["canonical"]] or [w["name"] for w in world_list[:3]]
    figs = [cv2.imread(str(out / "trajectories" / f"{n}.png")) for n in canon]
    write_png(out / TRAJECTORIES_PNG, stack_pictures(figs))
    shares = write_crashes(out, sorted(crashes, key=lambda e: order[e["world"]]), FRAMES_KEPT)
    written = [
        RESULTS,
        TRAJECTORIES,
        TRAJECTORIES_PNG,
        RESOLVED_CONFIG,
        CRASHES,
        *sorted(str(p.relative_to(out)) for p in (out / "trajectories").glob("*.png")),
        *sorted(str(p.relative_to(out)) for p in (out / "crashes").glob("*.png")),
        *sorted(p.name for p in out.glob("video_*.mp4")),
    ]
    summary = {
        "format": EVAL_FORMAT,
        "version": EVAL_VERSION,
        "checkpoint": checkpoint,
        "worlds": world_list,
        "policies": summarise(rows, POLICIES),
        "offline": offline,
        "forensics": shares,
        "paper": {"train_accuracy": 0.96, "test_accuracy": 0.81, "test_maps_crossed": "3/3"},
        "compute": compute,  # where the network flew (hardware.numerics); a merge lists each shard's that differs
        "files": file_hashes(out, [f for f in written if (out / f).is_file()]),
    }
    write_summary(out, summary)  # last: an eval folder with summary.json is a finished one
    return summary


def merge(shard_dirs: list[str | Path], out: str | Path) -> EvalSummary:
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
    if (shards[0][0] / RESOLVED_CONFIG).is_file() and (shards[0][0] / RESOLVED_CONFIG).resolve() != (
        out / RESOLVED_CONFIG
    ).resolve():
        copy_file(shards[0][0] / RESOLVED_CONFIG, out / RESOLVED_CONFIG)
    computes = [m.get("compute") for _, (_, m) in sorted(shards.items())]
    distinct = [c for i, c in enumerate(computes) if c not in computes[:i]]
    return write_combined(
        out,
        first["worlds"],
        rows,
        tracks,
        first["offline"],
        first["checkpoint"],
        crashes,
        distinct[0] if len(distinct) == 1 else distinct,
    )
