"""`avoid record`: fly a pilot through worlds and save every episode.

Writes into the output folder::

    <out>/
      episode_00000.npz   one file per episode (its format: avoidcli/flights/episode_flight.py)
      episode_00001.npz
      ...
      manifest.json       format avoid.demos v1: the resolved config (sim, pilot, record),
                          pilot, run seed, worlds (name -> sha256), and per episode: file,
                          index, seed, world, length, outcome, min clearance, sha256 of the file
      config.yaml         the resolved config of this run

The episode files' format: ``avoidcli/flights/episode_flight.py``, which flies and writes them.

Episode ``i`` flies world ``i mod len(worlds)`` (keystroke replays: the world each file
names) with rng seed ``[record.seed, i]`` for its start jitter and noise; nothing depends
on the number of workers, so any ``--workers`` gives the same files. Episodes are written
atomically as they finish; a rerun into the same folder reuses every episode whose spec
(world, seed, pilot and config) is unchanged, so an interrupted run loses nothing it finished.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Callable

from avoidcli.config import Config, dump_config, to_dict
from avoidcli.errors import AvoidError
from avoidcli.flights.episode_flight import manifest_row, record_episode
from avoidcli.flights.episode_specs import EpisodeSpec, episode_specs, estimate_bytes
from avoidcli.formats.episode import (
    DEMOS_FORMAT,
    DEMOS_VERSION,
    read_episode_meta,
)
from avoidcli.formats.shards import collect
from avoidcli.formats.world import load_world
from avoidcli.learn.policies import policy_files
from avoidcli.util import cluster as ray_cluster
from avoidcli.util.fileio import (
    check_free_disk,
    copy_file,
    remove_stale_temps,
    sha256_bytes,
    sha256_file,
    write_bytes,
    write_json,
    write_text,
)
from avoidcli.util.paths import MANIFEST, RESOLVED_CONFIG, episode_file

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
    cluster: ray_cluster.Cluster | None = None,
    on_episode: Callable[[Path], None] | None = None,
) -> dict:
    """Record all episodes into ``out`` (with ``shard=(k, n)``: only episodes i with i % n == k,
    and a shard manifest for ``merge``; with ``cluster``: each episode a task on that Ray cluster,
    the same files); return a summary (also written as the manifest). ``on_episode`` is handed each
    episode file this run flies once it is written (``avoid record --rerun``); it only reads it."""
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
    if cluster is not None:
        rows.update(_record_on_cluster(todo, out, cluster, progress))
    else:
        rows.update(_record_all(todo, out, workers, progress, on_episode))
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
                    rows[spec.index] = manifest_row(meta, path)
            except AvoidError:
                pass
    return rows


def _record_all(todo: list[EpisodeSpec], out: Path, workers: int, progress: bool, on_episode=None) -> dict[int, dict]:
    """Fly and write every episode of ``todo`` (in ``workers`` processes); their manifest rows by index."""
    from tqdm import tqdm  # only long loops show progress

    rows = {}
    bar = tqdm(total=len(todo), desc="record", unit="episode", disable=not progress)
    done = on_episode or (lambda path: None)
    if workers == 1:
        for spec in todo:
            rows[spec.index] = record_episode(spec, str(out))
            done(out / episode_file(spec.index))
            bar.update()
        bar.close()
        return rows
    # forkserver, not fork: workers fork from a clean server process that has imported
    # the simulator once (fast start), never from this process's torch threads or PyBullet
    # clients; each worker opens its own PyBullet client (and torch, for DAgger).
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(
        ["avoidcli.flights.episode_flight", "avoidcli.sim.env", "avoidcli.sim.pilots", "avoidcli.sim.observation"]
    )
    with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
        futures = [pool.submit(record_episode, s, str(out)) for s in todo]
        try:
            for fut in as_completed(futures):
                row = fut.result()
                rows[row["index"]] = row
                done(out / episode_file(row["index"]))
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


# ------------------------------------------------------------------ on a Ray cluster
def _inputs_of(specs: list[EpisodeSpec]) -> list[str]:
    """The files the episodes read: worlds, keystroke files, the network pilot's checkpoint (an
    ensemble's file and its members)."""
    paths = {s.world_file for s in specs} | {s.keys_file for s in specs if s.keys_file}
    for ck in {s.config["record"].get("checkpoint") for s in specs if s.pilot == "network"}:
        paths |= set(policy_files(ck))
    return sorted(paths)


def _named_absolutely(spec: EpisodeSpec) -> EpisodeSpec:
    """The spec with its files named by absolute paths (a node resolves nothing against its own folder)."""
    absolute = ray_cluster.absolute
    record_cfg = {**spec.config["record"], "checkpoint": absolute(spec.config["record"].get("checkpoint"))}
    return dataclasses.replace(
        spec,
        world_file=absolute(spec.world_file),
        keys_file=absolute(spec.keys_file),
        config={**spec.config, "record": record_cfg},
    )


def record_episode_shipped(spec: EpisodeSpec, bundle: ray_cluster.Bundle) -> tuple[dict, bytes]:
    """``record_episode`` on a cluster node: its inputs from ``bundle`` (written on the node), its file
    written in a folder of the task's own and sent back as bytes (the spec's hash names no path, so
    the episode is the same file)."""
    here = bundle.materialize()
    rec = spec.config["record"]
    config = {**spec.config, "record": {**rec, "checkpoint": here(rec.get("checkpoint"))}}
    local = dataclasses.replace(spec, world_file=here(spec.world_file), keys_file=here(spec.keys_file), config=config)
    with ray_cluster.task_tmpdir("record") as tmp:
        row = record_episode(local, tmp)
        return row, (Path(tmp) / row["file"]).read_bytes()


def _record_on_cluster(todo: list[EpisodeSpec], out: Path, cluster, progress: bool) -> dict[int, dict]:
    """Every episode of ``todo`` a task on the cluster; each file written here as it comes back (so a
    driver killed mid-run and started again reuses every episode that came back)."""
    rows: dict[int, dict] = {}

    def write(i: int, value) -> None:
        row, data = value
        if sha256_bytes(data) != row["sha256"]:
            raise AvoidError(f"record on the cluster: episode {row['index']} came back damaged (sha256); run again")
        write_bytes(out / row["file"], data)
        rows[row["index"]] = row

    if todo:
        shipped = [_named_absolutely(s) for s in todo]
        calls = [(s, ("shared", "bundle")) for s in shipped]
        ray_cluster.run_tasks(
            cluster,
            record_episode_shipped,
            calls,
            "record",
            write,
            lambda i: f"episode {todo[i].index} (world {Path(todo[i].world_file).stem}, seed {todo[i].seed})",
            progress,
            shared={"bundle": ray_cluster.Bundle.of(_inputs_of(shipped))},
        )
    return rows
