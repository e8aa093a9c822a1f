"""The experiments over the stages: the whole pipeline, the robustness suite, the ablation, the
studies, and the results pages written from their files."""

from __future__ import annotations

import time
from pathlib import Path
from typing import List, Optional

import typer

from avoidcli.commands.common import (
    ConfigOpt,
    ProgressOpt,
    RayCpusOpt,
    RayOpt,
    SetOpt,
    app,
    command_in,
    config_from,
    console,
    examples,
    fail,
    handle_errors,
    table_plain,
)
from avoidcli.errors import AvoidError
from avoidcli.render import console as show
from avoidcli.util import cluster as ray_cluster
from avoidcli.util.paths import CHECKPOINT, REPORT_MD, SUITE_WORLDS_CACHE, TRAIN_DIR
from avoidcli.util.stats import format_group

PANEL = "Pipeline and experiments"
command = command_in(PANEL)


@command(
    "pipeline",
    "avoid pipeline                                    # the quick run: every stage and remedy (make demo)",
    "avoid pipeline --config configs/paper.yaml",
    "avoid pipeline --ray local --set run_dir=runs/quick-ray   # recordings and evals as Ray tasks: the same files",
)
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
    ray: Optional[str] = RayOpt,
    ray_cpus: float = RayCpusOpt,
    progress: bool = ProgressOpt,
) -> None:
    """Everything: gen-world, then behaviour cloning and each remedy (record, preprocess, train, eval)."""
    from avoidcli.experiments import pipeline

    cfg = config_from(config, set_)
    t0 = time.perf_counter()
    log, cluster = lambda m: console.print(m, highlight=False), ray_cluster.from_option(ray, ray_cpus)
    report = pipeline.run(cfg, progress=progress, log=log, reuse_baselines=reuse_baselines, cluster=cluster)
    show.pipeline_report(report, time.perf_counter() - t0, Path(cfg.run_dir) / REPORT_MD)


@command(
    "suite",
    "avoid suite --checkpoint models/paper_3dcnn.pt                  # the leaderboard on the test seeds",
    "avoid suite --checkpoint models/quick_cosine_dagger2.pt --label cosine --checkpoint models/quick_base_dagger4.pt "
    "--label base --split validation   # choose between them",
    "avoid suite --checkpoint models/quick_cosine_dagger2.pt --families denser_2x,textured --set eval.batch_size=128",
    "avoid suite --checkpoint models/quick_dagger4.pt --ray local   # every eval's shares as Ray tasks",
)
def suite_cmd(
    checkpoint: Optional[List[Path]] = typer.Option(
        None, "--checkpoint", help="Checkpoint to fly (repeatable: one column each)."
    ),
    label: Optional[List[str]] = typer.Option(
        None, "--label", help="Column name per --checkpoint (repeatable; default: file stem)."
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
    ray: Optional[str] = RayOpt,
    ray_cpus: float = RayCpusOpt,
    progress: bool = ProgressOpt,
) -> None:
    """The robustness benchmark: success per world family beside the scripted pilot and always-straight."""
    from avoidcli.stages import suite

    cfg = config_from(config, set_)
    labels, checkpoint = _suite_columns(checkpoint, label, from_run)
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
        cluster=ray_cluster.from_option(ray, ray_cpus),
    )
    show.leaderboard(report)
    console.print(f"leaderboard: {out / 'suite.md'}, {out / 'suite.json'}; each checkpoint's flights: {out}/<label>/")


def _suite_columns(checkpoint, label, from_run) -> tuple[list[str], list[Path]]:
    """The suite's checkpoints and their column labels, from --checkpoint, --label and --from-run."""
    from avoidcli.experiments import studies

    checkpoint = list(checkpoint or [])
    labels = list(label or [])
    if labels and len(labels) != len(checkpoint):
        fail(f"suite: {len(labels)} --label for {len(checkpoint)} --checkpoint; give one label per checkpoint")
    stems = [c.stem for c in checkpoint]
    labels = labels or [c.stem if stems.count(c.stem) == 1 else str(c).replace("/", "_") for c in checkpoint]
    if from_run is not None:
        _, final = studies.final_checkpoint(from_run)
        checkpoint = [from_run / "bc" / TRAIN_DIR / CHECKPOINT, final, *checkpoint]
        labels = ["bc", "final", *labels]
    if not checkpoint:
        fail("suite: nothing to fly; pass --checkpoint CK (repeatable) or --from-run RUN")
    return labels, checkpoint


@command(
    "ablation",
    "avoid ablation ablations/quick.yaml --out docs/ABLATION.md      # run what is missing, then the table",
    "avoid ablation ablations/quick.yaml --only photometric          # one lever's pipeline and suite",
    "avoid ablation ablations/quick.yaml --only photometric --ray auto   # its flights as tasks on the Ray cluster",
    "avoid ablation ablations/quick.yaml --no-run --out docs/ABLATION.md   # the table from the runs there",
)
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
    update_record: bool = typer.Option(
        True, "--record/--no-record", help="Merge the rows scored now into the file's committed record."
    ),
    search: bool = typer.Option(False, "--search", help="Run the file's search: section (Ray Tune, Optuna)."),
    ray: Optional[str] = RayOpt,
    ray_cpus: float = RayCpusOpt,
    progress: bool = ProgressOpt,
) -> None:
    """Every training lever as a whole pipeline, scored on the suite's validation seeds, as one table."""
    from avoidcli.experiments import ablation_cluster

    result = ablation_cluster.run(
        ablation_file,
        out,
        [o.strip() for o in only.split(",")] if only else None,
        run_missing,
        worlds_cache,
        progress,
        log=lambda m: console.print(m, highlight=False),
        update_record=update_record,
        cluster=ray_cluster.from_option(ray, ray_cpus),
        run_search=search,
    )
    table_plain(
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
        f"ablation: {Path(result['rows'][0]['run']).parent if result['rows'] else '-'}/ablation.json; table: "
        f"{out or '(not written)'}"
    )


@command(
    "study",
    "avoid study density --config configs/paper.yaml          # success against obstacle density",
    "avoid study appearance --config configs/paper.yaml       # unseen grey levels, sizes, shapes",
    "avoid study checkpoints --config configs/paper.yaml      # offline accuracy against closed loop",
    "avoid study split --config configs/paper.yaml            # split by episode against by clip",
    "(each reads the config's finished 'avoid pipeline' run: runs/paper after make paper; without --config, "
    "make demo's runs/quick)",
)
def study_cmd(
    name: str = typer.Argument(..., help="density, appearance, checkpoints, split, models or data."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    run_dir: Optional[Path] = typer.Option(None, "--run", help="The pipeline run to study (default: run_dir)."),
    progress: bool = ProgressOpt,
) -> None:
    """A measurement of docs/RESULTS.md on a finished pipeline run; writes `<run>/studies/NAME/`."""
    from avoidcli.experiments import studies

    cfg = config_from(config, set_)
    run = run_dir or Path(cfg.run_dir)
    result = studies.run(cfg, name, run, progress=progress, log=lambda m: console.print(m, highlight=False))
    rows = result["rows"]
    cols = [k for k in rows[0] if k not in ("ci95", "sha256", "overrides", "checkpoint")] if rows else []
    fmt = lambda v: f"{v:.3f}" if isinstance(v, float) else str(v)  # noqa: E731
    console.print(f"[bold]study {name}[/] ({run})", highlight=False)
    table_plain(cols, [[fmt(r[c]) for c in cols] for r in rows])
    console.print(f"wrote {run / 'studies' / name}/study.json and study.png")


results_app = typer.Typer(
    help="Write the results pages and the docs' generated blocks from a run's own files (one subcommand each).",
    no_args_is_help=True,
    rich_markup_mode="markdown",
)
app.add_typer(results_app, name="results", rich_help_panel=PANEL)
IntoOpt = typer.Option(..., "--into", help="A markdown file holding the block between its markers (repeatable).")
AllowDirtyOpt = typer.Option(
    False,
    "--allow-dirty",
    help="Write into a git work tree with uncommitted changes (also ALLOW_DIRTY=1); "
    "the block says it was written from a modified tree.",
)


def _write_blocks(into: list[Path], name: str, make_block, allow_dirty: bool) -> None:
    from avoidcli.experiments import blocks

    for target in into:
        blocks.write_block(target, make_block(target), name, allow_dirty)
        console.print(f"wrote the {name} block of {target}")


@results_app.command(
    "page", epilog=examples("avoid results page --run runs/paper --out docs/RESULTS.md   # after make paper")
)
@handle_errors
def results_page_cmd(
    run_dir: Path = typer.Option(Path("runs/paper"), "--run", help="A finished paper-scale pipeline run."),
    out: Path = typer.Option(Path("docs/RESULTS.md"), "--out", help="The report to write."),
    allow_dirty: bool = AllowDirtyOpt,
) -> None:
    """docs/RESULTS.md (and its pictures) from a paper-scale pipeline run and its studies."""
    from avoidcli.experiments import results

    console.print(f"wrote {results.write(run_dir, out, allow_dirty=allow_dirty)}")


@results_app.command(
    "report",
    epilog=examples(
        "avoid results report runs/quick --block demo --budget-min 5 --into docs/results.md   # make demo-docs",
        "avoid results report runs/quick --block paper-table --into README.md     # make demo-docs",
        "avoid results report runs/human --block human --into docs/HUMAN.md   # after make human",
    ),
)
@handle_errors
def results_report_cmd(
    run: Path = typer.Argument(..., help="A pipeline run folder (its report.md)."),
    block: str = typer.Option(
        "report",
        "--block",
        help="The block's name, marked NAME:begin and NAME:end; 'paper-table': the paper against the run.",
    ),
    into: list[Path] = IntoOpt,
    budget_min: Optional[float] = typer.Option(None, "--budget-min", help="The pipeline's time budget (minutes)."),
    allow_dirty: bool = AllowDirtyOpt,
) -> None:
    """A block with a pipeline run's report (with --budget-min: its wall time against that budget)."""
    from avoidcli.experiments import blocks

    if block == "paper-table":
        _write_blocks(into, block, lambda target: blocks.paper_table_block(run, block), allow_dirty)
    else:
        _write_blocks(into, block, lambda target: blocks.report_block(run, block, budget_min), allow_dirty)


@results_app.command(
    "robustness",
    epilog=examples(
        "avoid suite --checkpoint models/quick_cosine_dagger2.pt --out runs/suite/standard-test",
        "avoid results robustness runs/suite/standard-test --into docs/evaluation.md --into docs/RESULTS.md",
        "avoid results robustness runs/suite/realism-test --block realism --into docs/evaluation.md  # make realism",
    ),
)
@handle_errors
def results_robustness_cmd(
    suite_dir: Path = typer.Argument(..., help="A suite folder (its report) to show with docs/ABLATION.md."),
    block: str = typer.Option(
        "robustness", "--block", help="'robustness' (with the ablation table), or another name: the suite alone."
    ),
    into: list[Path] = IntoOpt,
    allow_dirty: bool = AllowDirtyOpt,
) -> None:
    """The robustness block: the suite's leaderboard and the ablation table (or, --block NAME, the suite alone)."""
    from avoidcli.experiments import blocks

    table = Path("docs") / blocks.ABLATION_MD
    if block != "robustness":
        _write_blocks(into, block, lambda target: blocks.suite_block(suite_dir, block), allow_dirty)
        return
    _write_blocks(into, "robustness", lambda target: blocks.robustness_block(suite_dir, table, target), allow_dirty)


@results_app.command(
    "ablation",
    epilog=examples("avoid results ablation docs/ABLATION.md --into docs/evaluation.md --into docs/RESULTS.md"),
)
@handle_errors
def results_ablation_cmd(
    table: Path = typer.Argument(..., help="The ablation table (docs/ABLATION.md, written by avoid ablation)."),
    into: list[Path] = IntoOpt,
    allow_dirty: bool = AllowDirtyOpt,
) -> None:
    """The ablation block (inside the robustness block), when only the levers changed."""
    from avoidcli.experiments import blocks

    if not table.is_file():
        raise AvoidError(f"{table}: not found; write it with 'make ablation'")
    _write_blocks(into, "ablation", lambda target: blocks.ablation_block(table), allow_dirty)


@results_app.command(
    "models",
    epilog=examples(
        "avoid results models models --suite runs/suite/models-test --default models/quick_cosine_dagger2.pt "
        "--into models/README.md   # after make suite-models (make models-docs)"
    ),
)
@handle_errors
def results_models_cmd(
    models_dir: Path = typer.Argument(Path("models"), help="The folder of shipped checkpoints and ensembles."),
    suite_dir: list[Path] = typer.Option(
        [Path("runs/suite/standard-test")], "--suite", help="A suite folder giving test rows (repeatable: first wins)."
    ),
    default: Path = typer.Option(..., "--default", help="The default checkpoint (MODELS_DIR/NAME.pt): its card first."),
    into: Optional[Path] = typer.Option(
        None, "--into", help="The page to write (default MODELS_DIR/README.md; made with its title if missing)."
    ),
    allow_dirty: bool = AllowDirtyOpt,
) -> None:
    """The model cards page: a card per shipped checkpoint and ensemble, each with its suite row."""
    from avoidcli.experiments import model_cards

    console.print(f"wrote the models block of {model_cards.write(models_dir, suite_dir, default, into, allow_dirty)}")


@results_app.command(
    "machines",
    epilog=examples(
        "avoid results machines runs/quick runs/quick-kernels --flights runs/quick-maps/a/eval "
        "--flights runs/quick-maps/b/eval --into docs/reproducibility.md   # after make machines"
    ),
)
@handle_errors
def results_machines_cmd(
    run_a: Path = typer.Argument(..., help="A pipeline run made on one machine (or instruction set)."),
    run_b: Path = typer.Argument(..., help="The same config's run on the other."),
    flights: list[Path] = typer.Option(
        [], "--flights", help="The eval folder of each run's final network on the same worlds (twice: A, then B)."
    ),
    block: str = typer.Option("machines", "--block", help="The block's name, marked NAME:begin and NAME:end."),
    into: list[Path] = IntoOpt,
    allow_dirty: bool = AllowDirtyOpt,
) -> None:
    """The machines block: one config's runs on two machines, stage by stage."""
    from avoidcli.experiments import blocks

    if len(flights) not in (0, 2):
        raise AvoidError("results machines: give no eval folders or two (--flights EA --flights EB)")
    ends = flights or (None, None)
    _write_blocks(into, block, lambda target: blocks.machines_block(run_a, run_b, *ends, name=block), allow_dirty)


@results_app.command(
    "timings",
    epilog=examples(
        "avoid results timings --into README.md --into docs/getting-started.md   # make timings-docs",
        "avoid results timings --suite runs/suite/standard-test --into /tmp/timings.md   # after make suite",
    ),
)
@handle_errors
def results_timings_cmd(
    suite_dir: Path = typer.Option(
        Path("runs/suite/standard-test"), "--suite", help="The suite folder whose suite.json gives the suite row."
    ),
    into: list[Path] = IntoOpt,
    allow_dirty: bool = AllowDirtyOpt,
) -> None:
    """The timings block: how long set-up, make demo, make test, make repro, make paper, a lever, a suite
    and make bench took, each read from its own latest file (a missing one names its command)."""
    from avoidcli.experiments import timings

    _write_blocks(into, timings.BLOCK, lambda target: timings.timings_block(Path("."), suite_dir), allow_dirty)
