"""The `avoid` command: one thin subcommand per stage over that stage's ``run``.

A user's mistake (``AvoidError``) prints one line and exits 1; ``--debug`` or
``AVOID_DEBUG=1`` shows its traceback.
"""

from __future__ import annotations

import functools
import os
import sys
import time
from pathlib import Path
from typing import List, Optional

import typer
from rich.console import Console
from rich.table import Table

from avoidcli.config import Config, config_markdown, dump_config, load_config
from avoidcli.config import explain as explain_fields
from avoidcli.errors import AvoidError
from avoidcli.formats.shards import parse_shard
from avoidcli.util.paths import (
    CHECKPOINT,
    CLIPS_DIR,
    CURVES,
    DEMOS_DIR,
    EVAL_DIR,
    METRICS,
    SUITE_WORLDS_CACHE,
    TRAIN_DIR,
    WORLDS_DIR,
    stage_dir,
)
from avoidcli.util.stats import format_group, format_rate

app = typer.Typer(
    name="avoid",
    help=(
        "Teach a simulated drone to avoid obstacles with one camera, by imitating a pilot "
        "(Park & Oh, 3D-CNN), on headless PyBullet.\n\n"
        "Stages run one at a time and talk through files:\n\n"
        "  avoid gen-world --config configs/quick.yaml\n\n"
        "  avoid record --config configs/quick.yaml --workers 2\n\n"
        "  avoid preprocess --config configs/quick.yaml"
    ),
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode="markdown",
)
# Wide enough for the summary tables when output goes to a file or CI log.
console = Console(width=None if sys.stdout.isatty() else 120)
err_console = Console(stderr=True, width=None if sys.stderr.isatty() else 200)
_DEBUG = {"on": bool(os.environ.get("AVOID_DEBUG"))}

ConfigOpt = typer.Option(None, "--config", "-c", help="Pipeline config YAML (default: the built-in quick config).")
SetOpt = typer.Option(None, "--set", "-s", help="Override a config field, e.g. --set sim.speed_mps=3 (repeatable).")
ProgressOpt = typer.Option(True, "--progress/--no-progress", help="Show progress bars.")


def examples(*lines: str) -> str:
    """A command's epilog: its examples, one paragraph each (the help renderer is markdown)."""
    return "Examples:\n\n" + "\n\n".join("  " + line for line in lines)


def out_option(stage_folder: str):
    """--out for a stage whose output goes to <run_dir>/<stage_folder> by default."""
    return typer.Option(None, "--out", "-o", help=f"Output folder (default: <run_dir>/{stage_folder}).")


def _fail(message: str) -> None:
    err_console.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
    raise typer.Exit(1)


def handle_errors(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except AvoidError as e:
            if _DEBUG["on"]:
                raise
            _fail(str(e))
        except KeyboardInterrupt:
            err_console.print("interrupted: finished outputs were kept")
            raise typer.Exit(130) from None

    return wrapper


@app.callback()
def main(debug: bool = typer.Option(False, "--debug", help="Show tracebacks for errors.")) -> None:
    if not sys.stderr.isatty():
        os.environ.setdefault("TQDM_MININTERVAL", "10")  # progress in logs: a line every 10 s, not every tick
    _DEBUG["on"] = debug or bool(os.environ.get("AVOID_DEBUG"))


def _config(config: Optional[Path], overrides: Optional[List[str]]) -> Config:
    return load_config(config, overrides or [])


def _table(title: str, columns: list[str], rows: list[list]) -> None:
    console.print(f"[bold]{title}[/]", highlight=False)
    _table_plain(columns, rows)


def _table_plain(columns: list[str], rows: list[list]) -> None:
    t = Table()
    for c in columns:
        t.add_column(c, justify="right" if c not in ("name", "kind", "world", "split", "outcome") else "left")
    for r in rows:
        t.add_row(*[f"{v:.3f}" if isinstance(v, float) else str(v) for v in r])
    console.print(t)


# ---------------------------------------------------------------------- config
@app.command(
    "config",
    epilog=examples(
        "avoid config                                      # the built-in defaults (= configs/quick.yaml)",
        "avoid config -c configs/paper.yaml --set sim.speed_mps=3",
        "avoid config --explain train                       # every train field: type, default, value, meaning",
        "avoid config --explain --markdown > docs/config.md",
    ),
)
@handle_errors
def config_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    explain: bool = typer.Option(False, "--explain", help="Every field with its type, default, value and meaning."),
    section: Optional[str] = typer.Argument(
        None, help="With --explain: one section or field, e.g. train or sim.camera."
    ),
    markdown: bool = typer.Option(False, "--markdown", help="With --explain: docs/config.md, every section."),
) -> None:
    """Print the resolved config (after --config and --set) as YAML, or explain its fields."""
    if markdown:
        typer.echo(config_markdown(), nl=False)
        return
    cfg = _config(config, set_)
    if not explain:
        if section:
            _fail(f"'{section}': a section is shown with --explain, e.g. 'avoid config --explain {section}'")
        typer.echo(dump_config(cfg), nl=False)
        return
    rows = explain_fields(cfg, section)
    t = Table(title=f"config: {section or 'every section'}", title_justify="left")
    for c in ("field", "type", "default", "value", "meaning"):
        t.add_column(c, overflow="fold")
    for r in rows:
        changed = r["value"] != r["default"]
        t.add_row(r["field"], r["type"], r["default"], f"[bold]{r['value']}[/]" if changed else r["value"], r["doc"])
    console.print(t)


# ------------------------------------------------------------------- gen-world
@app.command(
    "gen-world",
    epilog=examples(
        "avoid gen-world                                     # the quick config's train and test worlds into runs/quick/worlds",
        "avoid gen-world --kind test --count 50 --seed 7 --out /tmp/worlds",
        "avoid gen-world --kind test --count 3 --seed 1000 --prefix canonical --out worlds",
    ),
)
@handle_errors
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
    from avoidcli.stages import gen_world  # the command's stage (and its torch, pybullet) loads only when it runs

    cfg = _config(config, set_)
    out = out or stage_dir(cfg.run_dir, WORLDS_DIR)
    t0 = time.perf_counter()
    rows = gen_world.run(cfg, out, tuple(kind), count, seed, prefix, progress)
    _table(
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
            f"scripted pilot ({100 * st['refused_share']:.1f}% of draws); the pilot crossed raw first draws "
            f"{format_rate(st['raw_crossed'], st['raw_draws'], 1)}",
            highlight=False,
        )


# ---------------------------------------------------------------------- record
@app.command(
    "record",
    epilog=examples(
        "avoid record --workers 2                          # scripted pilot over <run_dir>/worlds",
        "avoid record --set record.episodes=100 --set record.noise.burst_prob=0.03",
        "avoid record --keys examples/keys/train_demo.keys --worlds worlds --out runs/human/demos",
    ),
)
@handle_errors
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
    progress: bool = ProgressOpt,
) -> None:
    """Fly a pilot (scripted, replayed human keystrokes, or a network labelled by the pilot) and save every episode.

    Interrupted (Ctrl-C, a kill, a crash)? Run the same command again: every finished episode
    whose inputs are unchanged is kept, the rest recorded, and the folder ends as an
    uninterrupted run would have left it, byte for byte."""
    from avoidcli.stages import record  # the command's stage (and its torch, pybullet) loads only when it runs

    cfg = _config(config, set_)
    if workers is not None:
        cfg.record.workers = workers
    if checkpoint is not None:
        cfg.record.pilot, cfg.record.checkpoint = "network", str(checkpoint)
    if beta is not None:
        cfg.record.beta = beta
    worlds = worlds or stage_dir(cfg.run_dir, WORLDS_DIR)
    out = out or stage_dir(cfg.run_dir, DEMOS_DIR)
    summary = record.run(cfg, worlds, out, [str(k) for k in keys] if keys else None, progress, shard=parse_shard(shard))
    eps = summary["manifest"]["episodes"]
    outcomes = {}
    for e in eps:
        outcomes[e["outcome"]] = outcomes.get(e["outcome"], 0) + 1
    frames = sum(e["length"] for e in eps)
    _table(
        f"record: {len(eps)} episodes in {out}",
        ["pilot", "episodes", "frames", "recorded", "reused", "workers", "frames/s", "outcomes"],
        [
            [
                summary["manifest"]["pilot"],
                len(eps),
                frames,
                summary["recorded"],
                summary["reused"],
                summary["workers"],
                round(summary["fps"], 1),
                ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())),
            ]
        ],
    )


@app.command(
    "keys-from-episode",
    epilog=("Example:\n\n  avoid keys-from-episode runs/quick/demos/episode_00000.npz --out my_flight.keys"),
)
@handle_errors
def keys_from_episode_cmd(
    episode: Path = typer.Argument(..., help="An episode file written by 'avoid record'."),
    out: Path = typer.Option(..., "--out", "-o", help="Keystroke file to write."),
    worlds: Optional[Path] = typer.Option(
        None, "--worlds", "-w", help="Folder of the episode's world (default: from the demos manifest's config)."
    ),
) -> None:
    """Turn a recorded flight's commands into an editable keystroke file (format: avoidcli/formats/keys.py)."""
    from avoidcli.formats.keys import (
        keys_from_episode,
    )  # the command's stage (and its torch, pybullet) loads only when it runs
    from avoidcli.util.fileio import write_text  # the command's stage (and its torch, pybullet) loads only when it runs

    rec, note = keys_from_episode(episode, worlds)
    write_text(out, rec.to_text(note))
    console.print(
        f"wrote {out}: {len(rec.events)} key events, {rec.end_s:.3f} s, world {rec.world_name}"
        + (", fingerprinted" if rec.fingerprint else "")
    )


@app.command(
    "fly",
    epilog=examples(
        "avoid fly --world worlds/train_arena_000.yaml --out my_flight.keys --pilot alice      # you fly, in the terminal",
        "avoid fly --world worlds/train_arena_000.yaml --out slow.keys --slowmo 2              # at half speed",
        "avoid fly --world worlds/train_arena_001.yaml --out synth.keys --synthetic humanlike  # no person: synthetic",
        "avoid fly --world worlds/train_arena_000.yaml --out fix.keys --checkpoint models/quick_today_dagger4.pt\n"
        "                                    # the network flies; steer to take over, n (or 1.5 s idle) hands back",
        "avoid fly --world worlds/train_arena_000.yaml --out dart.keys --noise 0.04            # DART: random bursts to correct",
        "avoid record --keys my_flight.keys --worlds worlds --out runs/human/demos             # then replay it",
    ),
)
@handle_errors
def fly_cmd(
    world: Path = typer.Option(..., "--world", "-w", help="The world file to fly."),
    out: Path = typer.Option(
        ..., "--out", "-o", help="Keystroke file to write (avoid-keys 2; 3 with --checkpoint or --noise)."
    ),
    pilot: str = typer.Option("", "--pilot", help="Your name, kept in the file and the demos manifest."),
    front_end: str = typer.Option(
        "auto",
        "--front-end",
        help="window (needs a display), terminal, none (synthetic pilots), or auto: window where DISPLAY is set, else terminal.",
    ),
    on_crash: str = typer.Option(
        "ask", "--on-crash", help="ask (r restarts, q saves) or save (save the crashed flight at once)."
    ),
    synthetic: Optional[str] = typer.Option(
        None, "--synthetic", help="'humanlike': the scripted pilot with human reaction lag, not a person."
    ),
    slowmo: float = typer.Option(
        1.0, "--slowmo", help="Wall-clock slow motion for beginners (2 = half speed); the file keeps simulation time."
    ),
    countdown: int = typer.Option(3, "--countdown", help="Seconds of countdown before the flight."),
    seed: int = typer.Option(0, "--seed", help="Seed of the synthetic pilot's misses and of the noise bursts."),
    checkpoint: str = typer.Option(
        "",
        "--checkpoint",
        help="A network flies; steering takes over (HG-DAgger), n or --handback-idle hands back. With --synthetic humanlike the stand-in decides when.",
    ),
    handback_idle: float = typer.Option(
        1.5, "--handback-idle", help="With --checkpoint: seconds without a steering key that hand control back."
    ),
    noise: float = typer.Option(
        0.0,
        "--noise",
        help="DART: chance per tick that a burst of a random command (3-8 ticks) flies while you do; your keys stay the labels.",
    ),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
) -> None:
    """Fly one world with the keyboard (or the synthetic human-like pilot) and save a keystroke file."""
    from avoidcli.stages import fly  # the command's stage (and its torch, pybullet) loads only when it runs

    cfg = _config(config, set_)
    options = fly.FlyOptions(
        front_end=front_end,
        slowmo=slowmo,
        pilot_name=pilot,
        synthetic=synthetic,
        seed=seed,
        countdown_s=countdown,
        on_crash=on_crash,
        checkpoint=checkpoint,
        handback_idle_s=handback_idle,
        noise_prob=noise,
    )  # refuses a bad option before anything flies
    r = fly.run(cfg, world, out, options)
    console.print(
        f"wrote {r['out']}: {r['events']} key events, {r['ticks']} ticks, outcome {r['outcome']}"
        + (f", {r['takeovers']} takeovers, {r['person_ticks']} ticks in your hands" if checkpoint else "")
        + (f", {r['noise_bursts']} noise bursts" if noise else "")
        + (f" ({r['synthetic']})" if r["synthetic"] else ""),
        highlight=False,
    )


@app.command(
    "merge",
    epilog=(
        "Example:\n\n"
        "  avoid merge runs/shard0 runs/shard1 --out runs/quick/demos    # after 'avoid record --shard 0/2' and '--shard 1/2'"
    ),
)
@handle_errors
def merge_cmd(
    shards: List[Path] = typer.Argument(..., help="The output folders of 'avoid record --shard K/N', K = 0..N-1."),
    out: Path = typer.Option(..., "--out", "-o", help="The merged demonstrations folder."),
) -> None:
    """Join sharded record (or eval) runs into the exact output of one unsharded run."""
    from avoidcli.stages import (
        eval as evaluate,  # the command's stage (and its torch, pybullet) loads only when it runs
    )
    from avoidcli.stages import record  # the command's stage (and its torch, pybullet) loads only when it runs

    if any(list(Path(d).glob("eval.shard-*-of-*.json")) for d in shards):
        summary = evaluate.merge(list(shards), out)
        console.print(f"merged {len(shards)} eval shards -> {out}")
        print_eval_summary(summary, out)
        return
    m = record.merge(list(shards), out)
    console.print(f"merged {len(shards)} shards: {len(m['episodes'])} episodes -> {out}")


# ------------------------------------------------------------------ preprocess
@app.command(
    "preprocess",
    epilog=examples(
        "avoid preprocess                                  # <run_dir>/demos -> <run_dir>/clips",
        "avoid preprocess --demos runs/a/demos --demos runs/a/dagger1 --out runs/a/clips",
        "avoid preprocess --set preprocess.clip_length=4 --set preprocess.image_size=[48,48]",
    ),
)
@handle_errors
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
    from avoidcli.stages import (
        preprocess as clips,  # the command's stage (and its torch, pybullet) loads only when it runs
    )

    cfg = _config(config, set_)
    demos = demos or [stage_dir(cfg.run_dir, DEMOS_DIR)]
    out = out or stage_dir(cfg.run_dir, CLIPS_DIR)
    t0 = time.perf_counter()
    meta = clips.run(cfg, list(demos), out, progress)
    c = meta["counts"]
    _table(
        f"preprocess: {meta['frames']} frames, clips of {meta['clip_length']} at "
        f"{meta['image_size'][0]}x{meta['image_size'][1]} in {out} ({time.perf_counter() - t0:.1f} s; "
        f"{meta['excluded_crashed']} crashed episodes excluded)",
        ["split", "episodes", "clips", "left", "right", "straight"],
        [
            [s, c[s]["episodes"], c[s]["clips"], c[s]["left"], c[s]["right"], c[s]["straight"]]
            for s in ("train", "test")
        ],
    )


# ----------------------------------------------------------------------- train
@app.command(
    "train",
    epilog=examples(
        "avoid train                                       # <run_dir>/clips -> <run_dir>/train",
        "avoid train --set train.epochs=20 --set train.class_weights=none --device cpu",
        "avoid train --resume                              # continue from `<out>/checkpoint.pt`",
        "torchrun --nproc_per_node 2 --no-python avoid train   # data-parallel (DDP; gloo on CPU, NCCL on GPUs)",
    ),
)
@handle_errors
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
    from avoidcli.stages import train  # the command's stage (and its torch, pybullet) loads only when it runs

    cfg = _config(config, set_)
    if device:
        cfg.train.device = device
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
    _table_plain(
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


# ------------------------------------------------------------------------ eval
def print_eval_summary(summary: dict, out: Path) -> None:
    rows = []
    for p, groups in summary["policies"].items():
        rows.append(
            [
                p,
                format_group(groups.get("unseen")),
                format_group(groups.get("canonical")),
                f"{groups['all']['mean_progress_frac']:.2f}",
                f"{groups['all']['mean_min_clearance_m']:.2f}",
            ]
        )
    timing = summary.get("_closed_loop")
    speed = f", {timing['decisions'] / max(timing['elapsed_s'], 1e-9):.0f} network decisions/s" if timing else ""
    console.print(
        f"[bold]eval: closed loop on {len(summary['worlds'])} worlds (success, 95% Wilson interval{speed})[/]",
        highlight=False,
    )
    _table_plain(["policy", "unseen worlds", "canonical maps", "mean progress", "mean min clearance (m)"], rows)
    off = summary.get("offline")
    if off:
        _table_plain(
            ["split", "clips", "accuracy", "paper"],
            [
                [s, off[s]["clips"], f"{100 * off[s]['accuracy']:.1f}%", f"{100 * off[s]['paper_accuracy']:.0f}%"]
                for s in ("train", "test")
            ],
        )
    fx = summary.get("forensics")
    if fx and fx["crashes"]:
        console.print(
            f"crash forensics ({fx['crashes']} crashes of the network, {out / 'crashes'}/): {format_forensics(fx)}",
            highlight=False,
        )
    console.print(
        f"pictures: {out / 'trajectories.png'} and {out / 'trajectories'}/; "
        f"results: {out / 'summary.json'}, {out / 'results.jsonl'}"
    )


def format_forensics(fx: dict) -> str:
    pct = lambda v: "-" if v is None else f"{100 * v:.0f}%"  # noqa: E731
    avoidable = ", ".join(f"k={k} {pct(v)}" for k, v in fx["avoidable_share"].items())
    return (
        f"the teacher put at the drone's state k ticks before still crosses: {avoidable}; "
        f"obstacle never in view {pct(fx['out_of_view_share'])}; the teacher disagreed on "
        f"{pct(fx['mean_disagreement_share'])} of the last frames"
    )


@app.command(
    "eval",
    epilog=examples(
        "avoid eval                                        # <run_dir>/train/checkpoint.pt on <run_dir>/worlds + canonical maps",
        "avoid eval --checkpoint ck.pt --fresh 100 --fresh-seed 7 --no-canonical",
        # one flight per world, whatever the batch and the processes: sharding and workers give the same results
        "avoid eval --checkpoint ck.pt --worlds worlds --video --set eval.video_worlds=[canonical_001]",
        "avoid eval --shard 0/2 --out runs/e0 && avoid eval --shard 1/2 --out runs/e1 && avoid merge runs/e0 runs/e1 --out runs/quick/eval",
    ),
)
@handle_errors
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
    progress: bool = ProgressOpt,
) -> None:
    """Offline accuracy and closed-loop flights of the network, beside always-straight and the scripted pilot."""
    from avoidcli.stages import (
        eval as evaluate,  # the command's stage (and its torch, pybullet) loads only when it runs
    )

    cfg = _config(config, set_)
    ec = cfg.eval
    if fresh is not None:
        ec.fresh_count = fresh
    if fresh_seed is not None:
        ec.fresh_seed = fresh_seed
    if canonical is not None:
        ec.canonical = canonical
    if batch_size is not None:
        ec.batch_size = batch_size
    if device:
        ec.device = device
    checkpoint = checkpoint or stage_dir(cfg.run_dir, TRAIN_DIR) / CHECKPOINT
    clips = clips or stage_dir(cfg.run_dir, CLIPS_DIR)
    if not clips.is_dir():
        clips = None
    out = out or stage_dir(cfg.run_dir, EVAL_DIR)
    summary = evaluate.run(
        cfg,
        checkpoint,
        out,
        clips_dir=clips,
        world_sources=[str(w) for w in worlds] if worlds else None,
        video=video,
        progress=progress,
        shard=parse_shard(shard),
    )
    if shard:
        console.print(
            f"eval shard {shard}: {len(summary['rows'])} flights -> {out}; join the shards with 'avoid merge'"
        )
        return
    print_eval_summary(summary, out)


# ---------------------------------------------------------------------- dagger
@app.command(
    "dagger",
    epilog=examples(
        "avoid dagger --checkpoint runs/quick/train/checkpoint.pt --demos runs/quick/demos",
        "avoid dagger --checkpoint ck.pt --demos d1 --set dagger.rounds=4 --set dagger.beta=0.3 --out runs/dagger",
        "avoid dagger --checkpoint ck.pt --demos d1 --labeller human                 # HG-DAgger with the stand-in",
        "avoid dagger --checkpoint ck.pt --demos d1 --labeller human --person alice  # you take over, at the keyboard",
    ),
)
@handle_errors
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
        help="With --labeller human: your name; you fly each round's maps at the keyboard (default: the stand-in).",
    ),
    progress: bool = ProgressOpt,
) -> None:
    """DAgger: rounds of record (network flies, pilot labels; or a person takes over), preprocess (aggregated) and train."""
    from avoidcli.stages import dagger  # the command's stage (and its torch, pybullet) loads only when it runs

    cfg = _config(
        config,
        [
            *(set_ or []),
            *([f"dagger.labeller={labeller}"] if labeller else []),
            *([f"dagger.person={person}"] if person else []),
        ],
    )
    worlds = worlds or stage_dir(cfg.run_dir, WORLDS_DIR)
    out = out or Path(cfg.run_dir)

    def on_round(res):
        console.print(
            f"[bold]dagger round {res['round']}[/] (beta {res['beta']:.3f}): "
            f"{res['train']['train_clips']} train clips, test acc {100 * res['train']['test/acc']:.1f}% "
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
        if res["eval"]:
            print_eval_summary(res["eval"], Path(res["dir"]) / EVAL_DIR)

    dagger.run(cfg, worlds, list(demos), checkpoint, out, evaluate_rounds, progress, on_round)


# -------------------------------------------------------------------- pipeline
@app.command(
    "pipeline",
    epilog=examples(
        "avoid pipeline                                    # the quick run: every stage and remedy, ~10 min on 2 cores",
        "avoid pipeline --config configs/paper.yaml",
    ),
)
@handle_errors
def pipeline_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    reuse_baselines: bool = typer.Option(
        True,
        "--reuse-baselines/--no-reuse-baselines",
        help=(
            "Fly the baselines (always-straight, scripted) once per world and reuse the flights in every "
            "variant's eval; --no-reuse-baselines flies them again each time (same results, slower)."
        ),
    ),
    progress: bool = ProgressOpt,
) -> None:
    """Everything: gen-world, then behaviour cloning and each remedy (record, preprocess, train, eval)."""
    from avoidcli.experiments import pipeline  # the command's stage (and its torch, pybullet) loads only when it runs

    cfg = _config(config, set_)
    t0 = time.perf_counter()
    report = pipeline.run(
        cfg, progress=progress, log=lambda m: console.print(m, highlight=False), reuse_baselines=reuse_baselines
    )
    pct = lambda v: f"{100 * v:.1f}%" if v is not None else "-"  # noqa: E731
    console.print(
        f"[bold]pipeline: closed-loop success on the same unseen worlds (95% Wilson interval), "
        f"{time.perf_counter() - t0:.0f} s[/]",
        highlight=False,
    )
    _table_plain(
        ["variant", "train clips", "test acc (paper 81%)", "train acc (paper 96%)", "unseen worlds", "canonical maps"],
        [
            [
                r["variant"],
                r.get("train_clips", "-"),
                pct(r.get("test_acc")),
                pct(r.get("train_acc")),
                format_group(r["unseen"]),
                format_group(r["canonical"]),
            ]
            for r in report["rows"]
        ],
    )
    final = report["final"]
    console.print(
        f"final network: {final['variant']}; trajectories: {final['eval_dir']}/trajectories.png; "
        f"curves: {Path(final['eval_dir']).parent / 'train' / 'curves.png'}; report: {Path(cfg.run_dir) / 'report.md'}"
    )


@app.command(
    "suite",
    epilog=examples(
        "avoid suite --checkpoint models/paper_3dcnn.pt                  # the leaderboard on the test seeds",
        "avoid suite --checkpoint a.pt --label a --checkpoint b.pt --label b --split validation   # choose between them",
        "avoid suite --checkpoint ck.pt --families denser_2x,textured --set eval.batch_size=128",
    ),
)
@handle_errors
def suite_cmd(
    checkpoint: Optional[List[Path]] = typer.Option(
        None, "--checkpoint", help="Checkpoint to fly (repeatable: one column each)."
    ),
    label: Optional[List[str]] = typer.Option(
        None, "--label", help="Column name per --checkpoint (default: file stem)."
    ),
    suite_file: Path = typer.Option(Path("suites/standard.yaml"), "--suite", help="The suite file (avoid.suite v1)."),
    split: str = typer.Option("test", "--split", help="test (reporting) or validation (choosing; other seeds)."),
    families: Optional[str] = typer.Option(None, "--families", help="Comma-separated families to run (default: all)."),
    worlds_cache: Path = typer.Option(
        Path(SUITE_WORLDS_CACHE),
        "--worlds-cache",
        help="Where families' worlds and baseline flights are cached, by recipe hash.",
    ),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    out: Optional[Path] = typer.Option(
        None, "--out", "-o", help="Report folder (default: runs/suite/NAME-SPLIT, NAME the suite file's stem)."
    ),
    from_run: Optional[Path] = typer.Option(
        None,
        "--from-run",
        help=(
            "Also fly a finished pipeline run's bc and final checkpoints (labels bc and final), before --checkpoint's."
        ),
    ),
    progress: bool = ProgressOpt,
) -> None:
    """The robustness benchmark: success per world family beside the scripted pilot and always-straight."""
    from avoidcli.experiments import studies  # the command's stage (and its torch, pybullet) loads only when it runs
    from avoidcli.stages import suite  # likewise

    cfg = _config(config, set_)
    checkpoint = list(checkpoint or [])
    labels = list(label or [])
    if labels and len(labels) != len(checkpoint):
        _fail(f"suite: {len(labels)} --label for {len(checkpoint)} --checkpoint; give one label per checkpoint")
    labels = labels or [
        c.stem if [x.stem for x in checkpoint].count(c.stem) == 1 else str(c).replace("/", "_") for c in checkpoint
    ]
    if from_run is not None:
        _, final = studies.final_checkpoint(from_run)
        checkpoint = [from_run / "bc" / TRAIN_DIR / CHECKPOINT, final, *checkpoint]
        labels = ["bc", "final", *labels]
    if not checkpoint:
        _fail("suite: nothing to fly; pass --checkpoint CK (repeatable) or --from-run RUN")
    out = out or Path("runs/suite") / f"{suite_file.stem}-{split}"
    report = suite.run(
        cfg,
        list(zip(labels, checkpoint)),
        suite_file,
        out,
        split,
        [f.strip() for f in families.split(",")] if families else None,
        worlds_cache,
        progress,
        log=lambda m: console.print(m, highlight=False),
    )
    cols = [*labels, "scripted", "straight"]
    console.print(
        f"[bold]suite {report['suite']['name']} ({split} seeds): worlds crossed, 95% Wilson interval[/]",
        highlight=False,
    )
    _table_plain(
        ["family", "worlds", *cols, "scripted ceiling (raw draws)"],
        [
            [
                f["name"],
                f["worlds"],
                *[format_group(f["policies"][c]) for c in cols],
                f"{100 * f['ceiling']['raw_success_rate']:.0f}%",
            ]
            for f in report["families"]
        ],
    )
    for f in report["families"]:
        if f["name"] == "all":
            for lb in labels:
                if f["forensics"][lb]["crashes"]:
                    console.print(
                        f"{lb}: {f['forensics'][lb]['crashes']} crashes; {format_forensics(f['forensics'][lb])}",
                        highlight=False,
                    )
    console.print(f"leaderboard: {out / 'suite.md'}, {out / 'suite.json'}; each checkpoint's flights: {out}/<label>/")


@app.command(
    "ship", epilog=examples("avoid ship runs/quick/dagger4/train/checkpoint.pt --to models/quick_today_dagger4.pt")
)
@handle_errors
def ship_cmd(
    checkpoint: Path = typer.Argument(..., help="A trained checkpoint."),
    to: Path = typer.Option(..., "--to", help="Where to ship it (models/NAME.pt); models/manifest.json lists it."),
) -> None:
    """Ship a checkpoint without its optimiser state, with its weights digest, listed in its folder's manifest."""
    from avoidcli.experiments import results  # the command's stage (and its torch) loads only when it runs

    if not checkpoint.is_file():
        _fail(f"{checkpoint}: checkpoint not found; pass the train/checkpoint.pt of a finished run")
    sha = results.ship_checkpoint(checkpoint, to)
    console.print(f"shipped {checkpoint} -> {to} (sha256 {sha[:16]}...), listed in {to.parent / 'manifest.json'}")


@app.command(
    "ensemble",
    epilog=examples(
        "avoid ensemble runs/a/dagger4/train/checkpoint.pt runs/b/dagger4/train/checkpoint.pt --out models/ensemble.json",
        "avoid eval --checkpoint models/ensemble.json --worlds worlds",
    ),
)
@handle_errors
def ensemble_cmd(
    members: List[Path] = typer.Argument(..., help="Two or more checkpoints that see the same clips."),
    out: Path = typer.Option(..., "--out", "-o", help="The ensemble file to write (avoid.ensemble v1, .json)."),
) -> None:
    """An ensemble file: eval and suite fly its members as one policy (softmax averaged each tick)."""
    from avoidcli.learn import models  # the command's stage (and its torch) loads only when it runs

    if out.suffix != ".json":
        _fail(f"{out}: an ensemble file ends in .json (eval and suite tell it from a checkpoint by that)")
    missing = [m for m in members if not m.is_file()]
    if missing:
        _fail(f"{missing[0]}: checkpoint not found; pass two or more trained checkpoints")
    models.write_ensemble(members, out)
    policy = models.EnsemblePolicy(out)  # checked as eval will check it
    console.print(
        f"ensemble of {len(policy.members)} checkpoints ({policy.clip_length} frames of "
        f"{policy.image_size[0]}x{policy.image_size[1]}) -> {out}"
    )


@app.command(
    "export",
    epilog=examples(
        "avoid export runs/quick/bc/demos --worlds runs/quick/worlds --out avoid/quick-bc-v0        # into ~/.minari/datasets",
        "avoid export runs/quick/bc/demos --worlds runs/quick/worlds --out avoid/quick-bc-v0 --root datasets --observation clips",
        "python -c \"import minari; print(minari.load_dataset('avoid/quick-bc-v0'))\"",
        "avoid export runs/quick/bc/demos --worlds runs/quick/worlds --format lerobot --out avoid/quick-bc --root datasets",
    ),
)
@handle_errors
def export_cmd(
    demos: Path = typer.Argument(..., help="A demonstrations folder of avoid record."),
    worlds: Path = typer.Option(..., "--worlds", "-w", help="The worlds it was recorded in."),
    out: str = typer.Option(
        ...,
        "--out",
        "-o",
        help="The dataset id: minari namespace/name-vN (e.g. avoid/quick-bc-v0), "
        "lerobot user/name (e.g. avoid/quick-bc).",
    ),
    fmt: str = typer.Option(
        "minari",
        "--format",
        "-f",
        help="minari (needs avoidcli[minari]) or lerobot (needs the environment of make compat-lerobot).",
    ),
    root: Optional[Path] = typer.Option(
        None,
        "--root",
        help="The datasets folder (default: MINARI_DATASETS_PATH or ~/.minari/datasets; LeRobot's HF_LEROBOT_HOME).",
    ),
    observation: str = typer.Option(
        "frames",
        "--observation",
        help="minari: frames (the camera's RGB) or clips (what the network sees); lerobot writes frames.",
    ),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    progress: bool = ProgressOpt,
) -> None:
    """Demonstrations as a dataset of the field's format. Minari: N+1 observations for N commands, rewards,
    terminations and truncations, the teacher's command and intervention flags in infos. LeRobot: a
    LeRobotDataset v3 of N frames, each with its action, reward, done and success flags."""
    from avoidcli.integrations import (  # the command's stage (and its torch, pybullet) loads only when it runs
        lerobot_export,
        minari_export,
    )

    if fmt not in ("minari", "lerobot"):
        _fail(f"export --format {fmt!r}: use minari or lerobot")
    if not demos.is_dir():
        _fail(f"{demos}: demonstrations folder not found; pass a folder avoid record wrote")
    if fmt == "lerobot":
        if observation != "frames":
            _fail(f"export --observation {observation!r}: the lerobot export writes frames (LeRobot stacks its own)")
        r = lerobot_export.run(demos, worlds, out, root, progress)
        console.print(f"lerobot dataset {r['repo_id']}: {r['episodes']} episodes, {r['frames']} frames -> {r['path']}")
        return
    cfg = _config(config, set_)
    r = minari_export.run(demos, worlds, out, root, observation, cfg, progress)
    console.print(f"minari dataset {r['dataset_id']}: {r['episodes']} episodes, {r['steps']} steps -> {r['path']}")


@app.command(
    "export-policy",
    epilog=examples(
        "avoid export-policy models/quick_density_dagger4.pt --out quick.onnx                  # ONNX, for onnxruntime",
        "avoid export-policy models/quick_density_dagger4.pt --format torchscript --out quick.ts",
        "avoid eval --checkpoint quick.onnx --worlds worlds                                        # fly the exported file",
    ),
)
@handle_errors
def export_policy_cmd(
    checkpoint: Path = typer.Argument(..., help="The checkpoint to export (a .pt of avoid train)."),
    out: Path = typer.Option(..., "--out", "-o", help="The policy file: .onnx or .ts."),
    fmt: str = typer.Option("onnx", "--format", "-f", help="onnx (needs avoidcli[onnx]) or torchscript."),
) -> None:
    """A checkpoint as a file that flies without avoid: uint8 clips in, logits out, its layout,
    normalisation and class names in its metadata (format in avoidcli/learn/export.py)."""
    from avoidcli.learn import export  # the command's stage (and its torch) loads only when it runs

    if not checkpoint.is_file():
        _fail(f"{checkpoint}: checkpoint not found; pass a .pt written by avoid train")
    meta = export.export_policy(checkpoint, out, fmt)
    inp = meta["input"]
    console.print(
        f"{fmt} policy -> {out}: input {inp['name']} {inp['dtype']} {tuple(inp['shape'])}, output logits "
        f"over {', '.join(meta['output']['class_names'])}; normalisation inside the graph "
        f"(mean {meta['normalisation']['mean']:.2f}, std {meta['normalisation']['std']:.2f})"
    )
    if fmt == "torchscript":
        console.print("note: PyTorch deprecates TorchScript; ONNX (--format onnx) is the format that lasts")


@app.command(
    "ablation",
    epilog=examples(
        "avoid ablation ablations/quick.yaml --out docs/ABLATION.md      # run what is missing, then the table",
        "avoid ablation ablations/quick.yaml --only photometric          # one lever's pipeline and suite",
        "avoid ablation ablations/quick.yaml --no-run --out docs/ABLATION.md   # the table from the runs there",
    ),
)
@handle_errors
def ablation_cmd(
    ablation_file: Path = typer.Argument(..., help="The ablation file (avoid.ablation v1), e.g. ablations/quick.yaml."),
    out: Optional[Path] = typer.Option(
        None, "--out", "-o", help="Write the markdown table here (e.g. docs/ABLATION.md)."
    ),
    only: Optional[str] = typer.Option(
        None, "--only", help="Comma-separated levers to run (the table lists every finished one)."
    ),
    run_missing: bool = typer.Option(
        True, "--run/--no-run", help="Run missing pipelines and suites (--no-run: only the table)."
    ),
    worlds_cache: Path = typer.Option(Path(SUITE_WORLDS_CACHE), "--worlds-cache", help="The suite's world cache."),
    progress: bool = ProgressOpt,
) -> None:
    """Every training lever as a whole pipeline, scored on the suite's validation seeds, as one table."""
    from avoidcli.experiments import ablation  # the command's stage (and its torch, pybullet) loads only when it runs

    result = ablation.run(
        ablation_file,
        out,
        [o.strip() for o in only.split(",")] if only else None,
        run_missing,
        worlds_cache,
        progress,
        log=lambda m: console.print(m, highlight=False),
    )
    _table_plain(
        ["lever", "final", "validation suite (all)", "in distribution"],
        [
            [
                r["name"],
                r["final"],
                format_group(r["families"].get("all")),
                format_group(r["families"].get("in_distribution")),
            ]
            for r in result["rows"]
        ],
    )
    console.print(
        f"ablation: {Path(result['rows'][0]['run']).parent if result['rows'] else '-'}/ablation.json; table: {out or '(not written)'}"
    )


@app.command(
    "study",
    epilog=(
        "Examples (each reads a finished 'avoid pipeline' run):\n\n"
        "  avoid study density --config configs/paper.yaml          # success against obstacle density\n\n"
        "  avoid study appearance --config configs/paper.yaml       # unseen grey levels, sizes, shapes\n\n"
        "  avoid study checkpoints --config configs/paper.yaml      # offline accuracy against closed loop\n\n"
        "  avoid study split --config configs/paper.yaml            # split by episode against by clip"
    ),
)
@handle_errors
def study_cmd(
    name: str = typer.Argument(..., help="density, appearance, checkpoints, split, models or data."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    run_dir: Optional[Path] = typer.Option(None, "--run", help="The pipeline run to study (default: run_dir)."),
    progress: bool = ProgressOpt,
) -> None:
    """A measurement of docs/RESULTS.md on a finished pipeline run; writes `<run>/studies/NAME/`."""
    from avoidcli.experiments import studies  # the command's stage (and its torch, pybullet) loads only when it runs

    cfg = _config(config, set_)
    run = run_dir or Path(cfg.run_dir)
    result = studies.run(cfg, name, run, progress=progress, log=lambda m: console.print(m, highlight=False))
    rows = result["rows"]
    cols = [k for k in rows[0] if k not in ("ci95", "sha256", "overrides", "checkpoint")] if rows else []
    fmt = lambda v: f"{v:.3f}" if isinstance(v, float) else str(v)  # noqa: E731
    console.print(f"[bold]study {name}[/] ({run})", highlight=False)
    _table_plain(cols, [[fmt(r[c]) for c in cols] for r in rows])
    console.print(f"wrote {run / 'studies' / name}/study.json and study.png")


@app.command(
    "manifest",
    epilog=examples(
        "avoid manifest runs/quick                          # write runs/quick/run-manifest.json",
        "avoid manifest runs/quick --check                  # has any file changed since it was written?",
        "avoid manifest runs/a --compare runs/b             # are two runs the same, artifact by artifact?",
    ),
)
@handle_errors
def manifest_cmd(
    run_dir: Path = typer.Argument(..., help="A run folder (or, with --compare, a run-manifest.json)."),
    compare: Optional[Path] = typer.Option(None, "--compare", help="Another run folder or run-manifest.json."),
    check: bool = typer.Option(False, "--check", help="Compare the folder with the manifest it holds."),
    progress: bool = ProgressOpt,
) -> None:
    """Content hashes of every artifact of a run (wall times and paths left out), and comparisons.

    Exits 1 and names the first differing artifact when --compare or --check finds a difference."""
    from avoidcli.stages import (
        manifest,  # the command's stage (and its torch, pybullet) loads only when it runs
    )

    if compare is not None or check:
        result = manifest.compare(run_dir, compare) if compare is not None else manifest.check(run_dir)
        what = (
            f"{run_dir} against {compare}" if compare is not None else f"{run_dir} against its {manifest.RUN_MANIFEST}"
        )
        if result["same"]:
            console.print(f"same: {result['compared']} artifacts, {what}", highlight=False)
            return
        for d in result["differences"][:10]:
            err_console.print(f"  {d['artifact']}: {d['what']}", highlight=False, soft_wrap=True)
        first = result["differences"][0]
        _fail(
            f"{len(result['differences'])} of {result['compared']} artifacts differ ({what}); the first: "
            f"{first['artifact']} ({first['what']})"
        )
    path, written = manifest.write(run_dir, progress=progress)
    kinds: dict[str, list[int]] = {}
    for a in written["artifacts"].values():
        row = kinds.setdefault(a["kind"], [0, 0])
        row[0] += 1
        row[1] += a["bytes"]
    _table(f"wrote {path}", ["kind", "artifacts", "MB"], [[k, n, b / 1e6] for k, (n, b) in sorted(kinds.items())])
    console.print(
        f"run digest {manifest.run_digest(written)} (sha256 over every artifact's canonical digest)", highlight=False
    )


@app.command(
    "results",
    epilog=(
        "Examples:\n\n  avoid results --run runs/paper --out docs/RESULTS.md\n\n"
        "  avoid results --robustness runs/suite/standard-test --into README.md --into docs/RESULTS.md\n\n"
        "  avoid results --report runs/human --block human --into docs/HUMAN.md\n\n"
        "  avoid results --ablation docs/ABLATION.md --into README.md --into docs/RESULTS.md\n\n"
        "  avoid results --machines runs/quick --machines runs/quick-sse41 --into README.md"
    ),
)
@handle_errors
def results_cmd(
    run_dir: Path = typer.Option(Path("runs/paper"), "--run", help="A finished paper-scale pipeline run."),
    out: Path = typer.Option(Path("docs/RESULTS.md"), "--out", help="The report to write."),
    robustness: Optional[Path] = typer.Option(
        None,
        "--robustness",
        help="Only rewrite the robustness block (between its markers) of each --into "
        "file, from this suite folder's report and docs/ABLATION.md.",
    ),
    report_run: Optional[Path] = typer.Option(
        None,
        "--report",
        help="Only rewrite the block --block (between its markers) of each --into file "
        "with this pipeline run's report.md.",
    ),
    ablation: Optional[Path] = typer.Option(
        None,
        "--ablation",
        help="Only rewrite the ablation block (between its markers, inside the "
        "robustness block) of each --into file from this table (docs/ABLATION.md).",
    ),
    machines: list[Path] = typer.Option(
        [],
        "--machines",
        help="Two pipeline runs of one config (twice: A, then B) made on two machines or "
        "instruction sets: rewrite the block --block (default machines) with their stage-by-stage comparison.",
    ),
    flights: list[Path] = typer.Option(
        [],
        "--flights",
        help="With --machines: the eval folder of each run's final network on the same worlds (twice, A then B).",
    ),
    block: str = typer.Option(
        "report",
        "--block",
        help="With --report or --machines: the name of the block, marked NAME:begin and NAME:end in the file.",
    ),
    into: list[Path] = typer.Option(
        [], "--into", help="With --robustness or --report: a markdown file holding the block."
    ),
    allow_dirty: bool = typer.Option(
        False,
        "--allow-dirty",
        help="Write into a git work tree with uncommitted changes (also ALLOW_DIRTY=1); "
        "the block says it was written from a modified tree.",
    ),
) -> None:
    """Write docs/RESULTS.md (and its pictures) from a pipeline run and its studies; or, with
    --robustness, the robustness block of the README and RESULTS.md from a suite report."""
    from avoidcli.experiments import results  # the command's stage (and its torch, pybullet) loads only when it runs

    if machines:
        if len(machines) != 2 or len(flights) not in (0, 2) or not into:
            raise AvoidError(
                "results --machines: give two runs (--machines A --machines B), optionally two eval folders "
                "(--flights EA --flights EB), and the files that hold the block (--into FILE)"
            )
        name = "machines" if block == "report" else block
        for target in into:
            results.write_block(
                target, results.machines_block(*machines, *(flights or (None, None)), name=name), name, allow_dirty
            )
            console.print(f"wrote the {name} block of {target}")
        return
    if report_run is not None:
        if not into:
            raise AvoidError("results --report: name the files that hold the block with --into FILE (repeatable)")
        for target in into:
            results.write_block(target, results.report_block(report_run, block), block, allow_dirty)
            console.print(f"wrote the {block} block of {target}")
        return
    if ablation is not None:
        if not into:
            raise AvoidError("results --ablation: name the files that hold the block with --into FILE (repeatable)")
        if not ablation.is_file():
            raise AvoidError(f"{ablation}: not found; write it with 'make ablation'")
        for target in into:
            results.write_block(target, results.ablation_block(ablation), "ablation", allow_dirty)
            console.print(f"wrote the ablation block of {target}")
        return
    if robustness is not None:
        if not into:
            raise AvoidError("results --robustness: name the files that hold the block with --into FILE (repeatable)")
        for target in into:
            results.write_block(
                target,
                results.robustness_block(robustness, Path("docs") / results.ABLATION_MD, target),
                allow_dirty=allow_dirty,
            )
            console.print(f"wrote the robustness block of {target}")
        return
    path = results.write(run_dir, out, allow_dirty=allow_dirty)
    console.print(f"wrote {path}")


@app.command(
    "docs-check",
    epilog=examples(
        "avoid docs-check README.md docs/*.md          # list every generated block: current, or from an older commit",
        "avoid docs-check README.md docs/*.md --mark   # mark the stale blocks as such (and unmark current ones)",
    ),
)
@handle_errors
def docs_check_cmd(
    files: List[Path] = typer.Argument(..., help="Markdown files with generated blocks."),
    mark: bool = typer.Option(
        False,
        "--mark",
        help="Write the stale mark into each stale block, and take it off blocks that are current again.",
    ),
) -> None:
    """Which generated docs blocks come from a run older than the code their numbers depend on.

    Exits 1 when a block names no run commit, or a stale block is not marked as such (or a
    current one is), so that CI catches a docs block that says less than git does."""
    from avoidcli.experiments import docs_check  # the command's stage loads only when it runs

    findings = docs_check.run(files, mark)
    _table_plain(
        ["file", "block", "run", "status", "marked", "detail"],
        [[str(f.file), f.block, f.run[:7], f.status, "yes" if f.marked else "no", f.detail] for f in findings],
    )
    bad = [f for f in findings if not f.ok]
    if bad:
        _fail(
            f"docs-check: {len(bad)} block(s) say less than git does, the first {bad[0].file}: {bad[0].block} "
            f"({bad[0].status}, {'marked' if bad[0].marked else 'not marked'}); run 'avoid docs-check "
            f"{' '.join(map(str, files))} --mark' (or regenerate the block)"
        )
    stale = sum(f.status in ("stale", "unrecorded") for f in findings)
    console.print(f"docs-check: {len(findings)} blocks, {stale} from an older commit (each marked as such)")


if __name__ == "__main__":  # pragma: no cover
    app()
