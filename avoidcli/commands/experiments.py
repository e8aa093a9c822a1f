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
    SetOpt,
    app,
    config_from,
    console,
    examples,
    fail,
    format_forensics,
    handle_errors,
    table_plain,
)
from avoidcli.errors import AvoidError
from avoidcli.util.paths import (
    CHECKPOINT,
    SUITE_WORLDS_CACHE,
    TRAIN_DIR,
)
from avoidcli.util.stats import format_group

PANEL = "Pipeline and experiments"


@app.command(
    "pipeline",
    rich_help_panel=PANEL,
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
    from avoidcli.experiments import pipeline

    cfg = config_from(config, set_)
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
    table_plain(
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
    rich_help_panel=PANEL,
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
    from avoidcli.experiments import studies
    from avoidcli.stages import suite

    cfg = config_from(config, set_)
    checkpoint = list(checkpoint or [])
    labels = list(label or [])
    if labels and len(labels) != len(checkpoint):
        fail(f"suite: {len(labels)} --label for {len(checkpoint)} --checkpoint; give one label per checkpoint")
    labels = labels or [
        c.stem if [x.stem for x in checkpoint].count(c.stem) == 1 else str(c).replace("/", "_") for c in checkpoint
    ]
    if from_run is not None:
        _, final = studies.final_checkpoint(from_run)
        checkpoint = [from_run / "bc" / TRAIN_DIR / CHECKPOINT, final, *checkpoint]
        labels = ["bc", "final", *labels]
    if not checkpoint:
        fail("suite: nothing to fly; pass --checkpoint CK (repeatable) or --from-run RUN")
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
    table_plain(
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
    "ablation",
    rich_help_panel=PANEL,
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
    from avoidcli.experiments import ablation

    result = ablation.run(
        ablation_file,
        out,
        [o.strip() for o in only.split(",")] if only else None,
        run_missing,
        worlds_cache,
        progress,
        log=lambda m: console.print(m, highlight=False),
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
        f"ablation: {Path(result['rows'][0]['run']).parent if result['rows'] else '-'}/ablation.json; table: {out or '(not written)'}"
    )


@app.command(
    "study",
    rich_help_panel=PANEL,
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


@app.command(
    "results",
    rich_help_panel=PANEL,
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
    from avoidcli.experiments import results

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
