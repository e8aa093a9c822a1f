"""The stages, one command each over its ``run``: gen-world, record (and merge of its shards),
preprocess, train, eval, dagger."""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path
from typing import List, Optional

import typer

from avoidcli.commands.common import (
    ConfigOpt,
    ProgressOpt,
    RayCpusOpt,
    RayOpt,
    SetOpt,
    command_in,
    config_from,
    console,
    fail,
    out_option,
    set_given,
    table,
    table_plain,
)
from avoidcli.commands.viz import RerunOpt, RerunSaveOpt, RerunSpawnOpt, close_live, live_episodes, live_eval
from avoidcli.formats.shards import parse_shard
from avoidcli.render import console as show
from avoidcli.render.markdown import percent
from avoidcli.util import cluster as ray_cluster
from avoidcli.util.paths import (
    CHECKPOINT,
    CLIPS_DIR,
    CURVES,
    DEMOS_DIR,
    EVAL_DIR,
    METRICS,
    TRAIN_DIR,
    WORLDS_DIR,
    stage_dir,
)
from avoidcli.util.stats import format_rate

PANEL = "Stages"
command = command_in(PANEL)


@command(
    "gen-world",
    "avoid gen-world                                     # the quick config's train and test worlds into "
    "runs/quick/worlds",
    "avoid gen-world --kind test --count 50 --seed 7 --out /tmp/worlds",
    "avoid gen-world --kind test --count 3 --seed 1000 --prefix canonical --out worlds",
)
def gen_world_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    out: Optional[Path] = out_option("worlds"),
    kind: List[str] = typer.Option(
        ["train", "test"], "--kind", "-k", help="'train' arenas, 'test' corridors (repeatable)."
    ),
    count: Optional[int] = typer.Option(
        None, "--count", "-n", help="Worlds per kind (default: gen_world.train_count / test_count)."
    ),
    seed: Optional[int] = typer.Option(None, "--seed", help="Generator seed (default: gen_world.seed)."),
    prefix: Optional[str] = typer.Option(
        None, "--prefix", help="World names are `<prefix>_<index>` (default: `<kind>_s<seed>`)."
    ),
    progress: bool = ProgressOpt,
) -> None:
    """Generate random worlds from a seed, each checked crossable, with a top-down PNG each."""
    from avoidcli.stages import gen_world

    cfg = config_from(config, set_)
    out = out or stage_dir(cfg.run_dir, WORLDS_DIR)
    t0 = time.perf_counter()
    rows = gen_world.run(cfg, out, tuple(kind), count, seed, prefix, progress)
    table(
        f"gen-world: {len(rows)} worlds in {out} ({time.perf_counter() - t0:.1f} s)",
        ["name", "kind", "size (m)", "obstacles", "attempt", "pilot check (ticks)", "pilot min clearance (m)"],
        [
            [
                r["name"],
                r["kind"],
                f"{r['length_m']:g} x {r['width_m']:g}",
                r["obstacles"],
                r["attempt"],
                r["check_steps"],
                r["check_min_clearance_m"],
            ]
            for r in rows
        ],
    )
    st = gen_world.draw_stats(rows)
    if rows:
        console.print(
            f"{st['draws']} draws for {st['worlds']} worlds: {st['refused']} refused as not crossed by the "
            f"scripted pilot ({percent(st['refused_share'], 1)} of draws); the pilot crossed raw first draws "
            f"{format_rate(st['raw_crossed'], st['raw_draws'], 1)}",
            highlight=False,
        )


@command(
    "record",
    "avoid record --workers 2                          # scripted pilot over <run_dir>/worlds",
    "avoid record --set record.episodes=100 --set record.noise.burst_prob=0.03",
    "avoid record --keys examples/keys/train_arena_000.keys --worlds worlds --out runs/human/demos",
    "avoid record --ray local --out runs/quick/demos-ray       # each episode a Ray task: the same files",
    "avoid record --rerun --spawn                      # each episode in Rerun's viewer as it is written",
)
def record_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    worlds: Optional[Path] = typer.Option(
        None, "--worlds", "-w", help="World file or folder (default: <run_dir>/worlds)."
    ),
    out: Optional[Path] = out_option("demos"),
    workers: Optional[int] = typer.Option(None, "--workers", "-j", help="Parallel episodes (default: record.workers)."),
    keys: Optional[List[Path]] = typer.Option(None, "--keys", help="Replay this human keystroke file (repeatable)."),
    checkpoint: Optional[Path] = typer.Option(
        None, "--checkpoint", help="Let this network fly while the scripted pilot labels (DAgger)."
    ),
    beta: Optional[float] = typer.Option(
        None, "--beta", help="With --checkpoint: chance per tick that the pilot flies instead."
    ),
    shard: Optional[str] = typer.Option(
        None, "--shard", help="Record only shard K of N (episodes i with i mod N = K); join with 'avoid merge'."
    ),
    ray: Optional[str] = RayOpt,
    ray_cpus: float = RayCpusOpt,
    rerun: bool = RerunOpt,
    save: Optional[Path] = RerunSaveOpt,
    spawn: bool = RerunSpawnOpt,
    progress: bool = ProgressOpt,
) -> None:
    """Fly a pilot (scripted, replayed human keystrokes, or a network labelled by the pilot) and save every episode.

    Interrupted (Ctrl-C, a kill, a crash)? Run the same command again: every finished episode
    whose inputs are unchanged is kept, the rest recorded, and the folder ends as an
    uninterrupted run would have left it, byte for byte."""
    from avoidcli.stages import record

    cfg = config_from(config, set_)
    set_given(cfg.record, workers=workers, beta=beta)
    if checkpoint is not None:
        cfg.record.pilot, cfg.record.checkpoint = "network", str(checkpoint)
    worlds = worlds or stage_dir(cfg.run_dir, WORLDS_DIR)
    out = out or stage_dir(cfg.run_dir, DEMOS_DIR)
    keys_files, cluster = [str(k) for k in keys] if keys else None, ray_cluster.from_option(ray, ray_cpus)
    live = live_episodes("record", rerun, save, spawn, ray, out, cfg, [Path(worlds)])
    summary = record.run(cfg, worlds, out, keys_files, progress, shard=parse_shard(shard), cluster=cluster, **live)
    close_live(live)
    record_table(summary, out)


def record_table(summary: dict, out: Path) -> None:
    """record's summary table: the run's episodes, frames, what was flown and reused, and the outcomes."""
    eps = summary["manifest"]["episodes"]
    outcomes = Counter(e["outcome"] for e in eps)
    table(
        f"record: {len(eps)} episodes in {out}",
        ["pilot", "episodes", "frames", "recorded", "reused", "workers", "frames/s", "outcomes"],
        [
            [
                summary["manifest"]["pilot"],
                len(eps),
                sum(e["length"] for e in eps),
                summary["recorded"],
                summary["reused"],
                summary["workers"],
                round(summary["fps"], 1),
                ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())),
            ]
        ],
    )


@command(
    "merge",
    "avoid record --shard 0/2 --out runs/shard0 && avoid record --shard 1/2 --out runs/shard1",
    "avoid merge runs/shard0 runs/shard1 --out runs/quick/demos  # the episodes of one unsharded record",
)
def merge_cmd(
    shards: List[Path] = typer.Argument(..., help="The output folders of 'avoid record --shard K/N', K = 0..N-1."),
    out: Path = typer.Option(..., "--out", "-o", help="The merged demonstrations folder."),
) -> None:
    """Join sharded record (or eval) runs into the exact output of one unsharded run."""
    from avoidcli.stages import eval as evaluate
    from avoidcli.stages import record

    if any(list(Path(d).glob("eval.shard-*-of-*.json")) for d in shards):
        summary = evaluate.merge(list(shards), out)
        console.print(f"merged {len(shards)} eval shards -> {out}")
        show.eval_summary(summary, out)
        return
    m = record.merge(list(shards), out)
    console.print(f"merged {len(shards)} shards: {len(m['episodes'])} episodes -> {out}")


@command(
    "preprocess",
    "avoid preprocess                                  # <run_dir>/demos -> <run_dir>/clips",
    "avoid preprocess --demos runs/quick/noise/demos --demos runs/quick/dagger1/demos --out runs/clips",
    "avoid preprocess --set preprocess.clip_length=4 --set preprocess.image_size=[48,48]",
)
def preprocess_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    demos: Optional[List[Path]] = typer.Option(
        None, "--demos", "-d", help="Demonstrations folder (repeatable; aggregated in order)."
    ),
    out: Optional[Path] = out_option("clips"),
    progress: bool = ProgressOpt,
) -> None:
    """Grayscale, resize, cut clips of T frames, and split 7:3 by episode."""
    from avoidcli.stages import preprocess

    cfg = config_from(config, set_)
    demos = demos or [stage_dir(cfg.run_dir, DEMOS_DIR)]
    out = out or stage_dir(cfg.run_dir, CLIPS_DIR)
    t0 = time.perf_counter()
    meta = preprocess.run(cfg, list(demos), out, progress)
    c = meta["counts"]
    table(
        f"preprocess: {meta['frames']} frames, clips of {meta['clip_length']} at "
        f"{meta['image_size'][0]}x{meta['image_size'][1]} in {out} ({time.perf_counter() - t0:.1f} s; "
        f"{meta['excluded_crashed']} crashed episodes excluded)",
        ["split", "episodes", "clips", "left", "right", "straight"],
        [
            [s, c[s]["episodes"], c[s]["clips"], c[s]["left"], c[s]["right"], c[s]["straight"]]
            for s in ("train", "test")
        ],
    )


@command(
    "train",
    "avoid train                                       # <run_dir>/clips -> <run_dir>/train",
    "avoid train --set train.epochs=20 --set train.class_weights=none --device cpu",
    "avoid train --resume                              # continue from `<out>/checkpoint.pt`",
    "torchrun --nproc_per_node 2 --no-python avoid train   # data-parallel (DDP; gloo on CPU, NCCL on GPUs)",
)
def train_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    clips: Optional[Path] = typer.Option(
        None, "--clips", help="preprocess's output folder (default: <run_dir>/clips)."
    ),
    out: Optional[Path] = out_option("train"),
    device: Optional[str] = typer.Option(None, "--device", help="auto (CUDA if present), cpu, cuda, cuda:N."),
    resume: bool = typer.Option(False, "--resume", help="Continue from the checkpoint in --out."),
    progress: bool = ProgressOpt,
) -> None:
    """Train the paper's 3D-CNN on the clips; log metrics, plot curves, write a self-describing checkpoint."""
    from avoidcli.stages import train

    cfg = config_from(config, set_)
    set_given(cfg.train, device=device or None)
    clips = clips or stage_dir(cfg.run_dir, CLIPS_DIR)
    out = out or stage_dir(cfg.run_dir, TRAIN_DIR)
    r = train.run(cfg, clips, out, resume=resume, progress=progress)
    if r.get("rank", 0) != 0:  # under torchrun, rank 0 reports
        return
    if resume:  # says which step the run went on from: 0 means the checkpoint was not there
        console.print(
            f"resumed from step {r['resumed_from_step']} of {out / CHECKPOINT}: {r['steps_run']} steps run now",
            highlight=False,
        )
    console.print(
        f"[bold]train: {r['steps']} steps on {r['device']} ({r['amp']}), "
        f"{r['train_clips']} train / {r['test_clips']} test clips -> {r['checkpoint']}[/]",
        highlight=False,
    )
    table_plain(
        ["step", "epoch", "train loss", "train acc", "test loss", "test acc", "clips/s", "time (s)"],
        [
            [
                r["step"],
                r["epoch"],
                r["train/loss"],
                r["train/acc"],
                r["test/loss"],
                r["test/acc"],
                r["clips_per_s"],
                r["time_s"],
            ]
        ],
    )
    console.print(f"curves: {out / CURVES}; metrics: {out / METRICS}")


@command(
    "eval",
    "avoid eval                                        # <run_dir>/train/checkpoint.pt on <run_dir>/worlds + "
    "canonical maps",
    "avoid eval --checkpoint models/quick_dagger4.pt --fresh 100 --fresh-seed 7 --no-canonical",
    # one flight per world, whatever the batch and the processes: sharding and workers give the same results
    "avoid eval --checkpoint models/quick_dagger4.pt --worlds worlds --video --set eval.video_worlds=[canonical_001]",
    "avoid eval --shard 0/2 --out runs/e0 && avoid eval --shard 1/2 --out runs/e1 && avoid merge runs/e0 "
    "runs/e1 --out runs/quick/eval",
    "avoid eval --checkpoint models/quick_dagger4.pt --ray auto  # shares of the worlds on the Ray cluster here",
    "avoid eval --checkpoint models/quick_dagger4.pt --rerun --save runs/view/live.rrd  # a Rerun recording, live",
)
def eval_cmd(
    checkpoint: Optional[Path] = typer.Option(
        None, "--checkpoint", help="Checkpoint to fly (default: <run_dir>/train/checkpoint.pt)."
    ),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    clips: Optional[Path] = typer.Option(
        None, "--clips", help="preprocess output for offline accuracy (default: <run_dir>/clips; skipped if absent)."
    ),
    worlds: Optional[List[Path]] = typer.Option(
        None, "--worlds", "-w", help="World file or folder to fly (repeatable; default: eval.worlds)."
    ),
    fresh: Optional[int] = typer.Option(None, "--fresh", help="Also fly N freshly generated test worlds."),
    fresh_seed: Optional[int] = typer.Option(None, "--fresh-seed", help="gen-world seed of the fresh worlds."),
    canonical: Optional[bool] = typer.Option(
        None, "--canonical/--no-canonical", help="Also fly the three canonical maps."
    ),
    batch_size: Optional[int] = typer.Option(None, "--batch-size", help="Worlds per forward pass in lockstep."),
    video: bool = typer.Option(False, "--video", help="Film eval.video_worlds (default: the first canonical map)."),
    shard: Optional[str] = typer.Option(
        None, "--shard", help="Fly only shard K of N of the worlds; join with 'avoid merge'."
    ),
    device: Optional[str] = typer.Option(None, "--device", help="auto, cpu, cuda, cuda:N."),
    out: Optional[Path] = out_option("eval"),
    ray: Optional[str] = RayOpt,
    ray_cpus: float = RayCpusOpt,
    rerun: bool = RerunOpt,
    save: Optional[Path] = RerunSaveOpt,
    spawn: bool = RerunSpawnOpt,
    progress: bool = ProgressOpt,
) -> None:
    """Offline accuracy and closed-loop flights of the network, beside always-straight and the scripted pilot."""
    from avoidcli.stages import eval_cluster

    cfg = config_from(config, set_)
    set_given(cfg.eval, fresh_count=fresh, fresh_seed=fresh_seed, canonical=canonical, batch_size=batch_size)
    set_given(cfg.eval, device=device or None)
    checkpoint = checkpoint or stage_dir(cfg.run_dir, TRAIN_DIR) / CHECKPOINT
    clips, out = clips or stage_dir(cfg.run_dir, CLIPS_DIR), out or stage_dir(cfg.run_dir, EVAL_DIR)
    if ray is not None and shard:
        fail("eval: --ray and --shard both split the worlds; pass one of them")
    live = live_eval(rerun, save, spawn, ray, out.name, 1.0 / cfg.sim.control_hz)
    result = eval_cluster.run_eval(
        cfg,
        checkpoint,
        out,
        ray_cluster.from_option(ray, ray_cpus),
        clips_dir=clips if clips.is_dir() else None,
        world_sources=[str(w) for w in worlds] if worlds else None,
        video=video,
        progress=progress,
        shard=parse_shard(shard),
        **live,
    )
    close_live(live)
    if result.shard is not None:
        console.print(f"eval shard {shard}: {result.flights} flights -> {out}; join them with 'avoid merge'")
        return
    show.eval_summary(result.summary, out, result.closed_loop)


@command(
    "dagger",
    "avoid dagger --checkpoint runs/quick/noise/train/checkpoint.pt --demos runs/quick/noise/demos --out runs/dagger",
    "avoid dagger --checkpoint runs/quick/bc/train/checkpoint.pt --demos runs/quick/bc/demos --set dagger.rounds=4 "
    "--set dagger.beta=0.3 --out runs/dagger-bc",
    "avoid dagger --checkpoint runs/quick/bc/train/checkpoint.pt --demos runs/quick/bc/demos --labeller human "
    "--out runs/hg-dagger                 # HG-DAgger with the stand-in",
    "avoid dagger --checkpoint runs/quick/bc/train/checkpoint.pt --demos runs/quick/bc/demos --labeller human "
    "--person alice --out runs/alice      # you take over, at the keyboard",
)
def dagger_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    checkpoint: Path = typer.Option(..., "--checkpoint", help="The round-0 network."),
    demos: List[Path] = typer.Option(..., "--demos", "-d", help="Base demonstrations to aggregate with (repeatable)."),
    worlds: Optional[Path] = typer.Option(None, "--worlds", "-w", help="Worlds to fly (default: <run_dir>/worlds)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Folder for `dagger<r>/` (default: <run_dir>)."),
    evaluate_rounds: bool = typer.Option(True, "--eval/--no-eval", help="Evaluate every round."),
    labeller: Optional[str] = typer.Option(
        None,
        "--labeller",
        help="scripted (labels every state) or human (HG-DAgger: takeovers are the labels); default dagger.labeller.",
    ),
    person: Optional[str] = typer.Option(
        None,
        "--person",
        help="With --labeller human: your name; you fly each round's maps (default: the stand-in).",
    ),
    ray: Optional[str] = RayOpt,
    ray_cpus: float = RayCpusOpt,
    rerun: bool = RerunOpt,
    save: Optional[Path] = RerunSaveOpt,
    spawn: bool = RerunSpawnOpt,
    progress: bool = ProgressOpt,
) -> None:
    """DAgger: rounds of record (the network flies, the pilot labels; or a person takes over),
    preprocess (aggregated) and train."""
    from avoidcli.stages import dagger

    cfg = config_from(
        config,
        [
            *(set_ or []),
            *([f"dagger.labeller={labeller}"] if labeller else []),
            *([f"dagger.person={person}"] if person else []),
        ],
    )
    worlds = worlds or stage_dir(cfg.run_dir, WORLDS_DIR)
    out = out or Path(cfg.run_dir)

    cluster = ray_cluster.from_option(ray, ray_cpus)
    live = live_episodes("dagger", rerun, save, spawn, ray, out, cfg, [Path(worlds)])
    dagger.run(
        cfg, worlds, list(demos), checkpoint, out, evaluate_rounds, progress, print_round, cluster=cluster, **live
    )
    close_live(live)


def print_round(res: dict) -> None:
    """A DAgger round's line as it ends: its data, accuracy and checkpoint, the person's cost, its eval."""
    console.print(
        f"[bold]dagger round {res['round']}[/] (beta {res['beta']:.3f}): "
        f"{res['train']['train_clips']} train clips, test acc {percent(res['train']['test/acc'], 1)} "
        f"-> {res['checkpoint']}",
        highlight=False,
    )
    if "attention" in res:
        a = res["attention"]
        console.print(
            f"  the person's round: {a['flights']} flights, {a['minutes_watched']} min watched, "
            f"{a['person_ticks']} ticks in control, {a['takeovers']} takeovers",
            highlight=False,
        )
    if res["eval"] is not None:
        show.eval_summary(res["eval"].summary, res["eval"].out, res["eval"].closed_loop)
