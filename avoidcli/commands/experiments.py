"""The experiments over the stages: the whole pipeline, the robustness suite, the ablation and the
studies."""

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
    command_in,
    config_from,
    console,
    fail,
    table_plain,
)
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
    "avoid suite --checkpoint models/quick_dagger4.pt                # the leaderboard on the test seeds",
    "avoid suite --checkpoint models/quick_dagger4.pt --label dagger4 --checkpoint models/paper_3dcnn.pt "
    "--label paper --split validation   # choose between them",
    "avoid suite --checkpoint models/quick_dagger4.pt --families denser_2x,textured --set eval.batch_size=128",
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
    only: Optional[List[str]] = typer.Option(
        None, "--only", help="Levers to run, comma-separated or repeated (the table lists every finished one)."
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
    from avoidcli.experiments import ablation

    result = ablation.run(
        ablation_file,
        out,
        [o.strip() for part in only for o in part.split(",") if o.strip()] if only else None,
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
