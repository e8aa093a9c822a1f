"""``python -m tools``: the documentation's upkeep, run from the repository's root (the Makefile's
``*-docs`` and ``docs-check`` targets call it). ``results SUBCOMMAND`` writes the results pages and the
docs' generated blocks from a run's own files; ``docs-check`` lists every generated block against git.
Options, errors (one line, exit 1; ``--debug`` shows the traceback) and help read as ``avoid``'s do:
the commands share avoidcli/commands/common.py. Each command imports its module inside its function,
so that ``--help`` starts without torch."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from avoidcli.commands import common
from avoidcli.commands.common import console, err_console, examples, fail, handle_errors, table_plain
from avoidcli.errors import AvoidError

app = typer.Typer(
    name="python -m tools",
    help=(
        "The docs' upkeep (the repository's tools/, not installed with avoid): the results pages and "
        "generated blocks from runs' files, and the check of every block against git."
    ),
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode="markdown",
)


@app.callback()
def main(debug: bool = typer.Option(False, "--debug", help="Show tracebacks for errors.")) -> None:
    common.main(debug)


@app.command(
    "docs-check",
    epilog=examples(
        "python -m tools docs-check README.md docs/*.md          # list every generated block: current, "
        "or from an older commit",
        "python -m tools docs-check README.md docs/*.md --mark   # mark the stale blocks as such (and unmark "
        "current ones)",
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
    current one is), so that CI catches a docs block that says less than git does; and when a
    measured figure (a time, a share, a count k/N, a ratio) stands in the prose outside the blocks."""
    from tools import docs_check, prose_figures  # the command's stage loads only when it runs

    findings = docs_check.run(files, mark)
    table_plain(
        ["file", "block", "run", "status", "marked", "detail"],
        [[str(f.file), f.block, f.run[:7], f.status, "yes" if f.marked else "no", f.detail] for f in findings],
    )
    bad = [f for f in findings if not f.ok]
    if bad:
        fail(
            f"docs-check: {len(bad)} block(s) say less than git does, the first {bad[0].file}: {bad[0].block} "
            f"({bad[0].status}, {'marked' if bad[0].marked else 'not marked'}); run 'python -m tools docs-check "
            f"{' '.join(map(str, files))} --mark' (or regenerate the block)"
        )
    figures = prose_figures.find(files)
    for f in figures[:10]:
        err_console.print(str(f), highlight=False, soft_wrap=True)
    if figures:
        fail(
            f"docs-check: {len(figures)} measured figure(s) typed outside the generated blocks, the first "
            f"{figures[0].file}:{figures[0].line} ('{figures[0].figure}'); put it in a block its command writes, "
            "or say it without the number (allowed constants: tools/prose_figures.py)"
        )
    stale = sum(f.status in ("stale", "unrecorded") for f in findings)
    console.print(
        f"docs-check: {len(findings)} blocks, {stale} from an older commit (each marked as such); "
        "no measured figure outside them"
    )


@app.command(
    "fingerprint",
    epilog=examples(
        "python -m tools fingerprint                 # measure this tree's behaviour; fail where it differs from "
        "tools/fingerprint.json (make repro)",
        "python -m tools fingerprint --write         # store it for this processor kind (make fingerprint)",
        "python -m tools fingerprint --at 5110eea    # what a block's run commit gave, into the history "
        "(make fingerprint-at COMMIT=5110eea)",
    ),
)
@handle_errors
def fingerprint_cmd(
    write: bool = typer.Option(False, "--write", help="Store the measured fingerprint for this processor kind."),
    at: Optional[List[str]] = typer.Option(
        None, "--at", help="Measure the code of this commit (a worktree) and keep it in the history (repeatable)."
    ),
) -> None:
    """The behaviour fingerprint (tools/fingerprint.py): the tiny pipeline's run digest and its flights
    under every suite family's simulator settings, per processor kind, that docs-check reads."""
    from avoidcli.learn.hardware import machine_info
    from avoidcli.util.provenance import code_provenance
    from tools import fingerprint as fp  # the command's module (and torch) loads only when it runs
    from tools.docblocks import describe_machine

    here, stored = fp.kind(), fp.load()
    if at:
        for commit in at:  # each kept as it is measured: a commit that cannot be measured costs only itself
            try:
                full, measured = fp.measure_at(commit)
            except AvoidError as e:
                err_console.print(f"fingerprint at {commit}: not measured ({e})", highlight=False)
                continue
            stored.setdefault("history", {}).setdefault(full, {})[here] = measured
            fp.write(stored)
            parts = ", ".join(measured)
            changed = fp.differs(stored["kinds"].get(here), measured)
            said = f"differs from now in {', '.join(changed)}" if changed else "the same as now"
            console.print(f"fingerprint at {full[:7]} on {here} ({parts}): {said}")
        return
    measured = fp.measure()
    if write:
        commit = code_provenance()["commit"]
        new, dropped = fp.updated(stored, here, measured, commit, describe_machine(machine_info(), threads=False))
        fp.write(new)
        gone = f"; dropped, as unknown under the new behaviour: {', '.join(dropped)}" if dropped else ""
        console.print(f"fingerprint of {here} -> {fp.FINGERPRINT}{gone}")
        return
    why = fp.check(measured, here, stored)
    if why:
        fail(why)
    known = "matches the one stored" if here in stored["kinds"] else "is new: none is stored for it (make fingerprint)"
    console.print(f"fingerprint of {here}: {measured['pipeline'][:12]} / {measured['sim'][:12]} {known}")


@app.command(
    "record-time",
    epilog=examples(
        "python -m tools record-time --out runs/timings/docs.json --seconds 1500.2 --step demo=290.1 "
        "--step realism=1020.4   # what make docs calls once its runs are done",
    ),
)
@handle_errors
def record_time_cmd(
    out: Path = typer.Option(
        ..., "--out", help="The record to write (runs/timings/docs.json; format avoid.docs-timing)."
    ),
    seconds: float = typer.Option(..., "--seconds", help="The runs' wall time from the start, in seconds."),
    step: Optional[List[str]] = typer.Option(None, "--step", help="TARGET=SECONDS, one per step in order."),
) -> None:
    """make docs's wall time and its steps', with this tree's commit and this machine, for the timings block."""
    from tools import timings

    steps = []
    for s in step or []:
        target, _, value = s.partition("=")
        try:
            steps.append((target, float(value)))
        except ValueError:
            fail(f"--step {s}: not TARGET=SECONDS; write it as demo=290.1")
    from avoidcli.util.fileio import write_json

    write_json(out, timings.docs_record(seconds, steps))
    console.print(f"make docs's runs: {seconds:.1f} s -> {out}")


results_app = typer.Typer(
    help="Write the results pages and the docs' generated blocks from a run's own files (one subcommand each).",
    no_args_is_help=True,
    rich_markup_mode="markdown",
)
app.add_typer(results_app, name="results")
IntoOpt = typer.Option(..., "--into", help="A markdown file holding the block between its markers (repeatable).")
AllowDirtyOpt = typer.Option(
    False,
    "--allow-dirty",
    help="Write into a git work tree with uncommitted changes (also ALLOW_DIRTY=1); "
    "the block says it was written from a modified tree.",
)


def _write_blocks(into: list[Path], name: str, make_block, allow_dirty: bool) -> None:
    from tools import blocks

    for target in into:
        blocks.write_block(target, make_block(target), name, allow_dirty)
        console.print(f"wrote the {name} block of {target}")


@results_app.command(
    "page", epilog=examples("python -m tools results page --run runs/paper --out docs/RESULTS.md   # after make paper")
)
@handle_errors
def results_page_cmd(
    run_dir: Path = typer.Option(Path("runs/paper"), "--run", help="A finished paper-scale pipeline run."),
    out: Path = typer.Option(Path("docs/RESULTS.md"), "--out", help="The report to write."),
    allow_dirty: bool = AllowDirtyOpt,
) -> None:
    """docs/RESULTS.md (and its pictures) from a paper-scale pipeline run and its studies."""
    from tools import results_page

    console.print(f"wrote {results_page.write(run_dir, out, allow_dirty=allow_dirty)}")


@results_app.command(
    "report",
    epilog=examples(
        "python -m tools results report runs/quick --block demo --budget-min 5 --into docs/results-summary.md"
        "   # make demo-docs",
        "python -m tools results report runs/quick --block paper-table --into README.md     # make demo-docs",
        "python -m tools results report runs/human --block human --into docs/human-standin.md   # after make human",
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
    from tools import blocks

    if block == "paper-table":
        _write_blocks(into, block, lambda target: blocks.paper_table_block(run, block), allow_dirty)
    else:
        _write_blocks(into, block, lambda target: blocks.report_block(run, block, budget_min), allow_dirty)


@results_app.command(
    "robustness",
    epilog=examples(
        "avoid suite --checkpoint models/quick_dagger4.pt --out runs/suite/standard-test",
        "python -m tools results robustness runs/suite/models-test --into docs/robustness.md"
        "  # after make suite-models",
        "python -m tools results robustness runs/suite/harder-test --block realism --into docs/realism.md"
        "  # after make realism",
    ),
)
@handle_errors
def results_robustness_cmd(
    suite_dir: Path = typer.Argument(..., help="A suite folder (its report) to show with docs/ABLATION.md."),
    block: str = typer.Option(
        "robustness",
        "--block",
        help="'robustness' (docs/robustness.md's, linking the ablation), or another name: the suite alone.",
    ),
    into: list[Path] = IntoOpt,
    allow_dirty: bool = AllowDirtyOpt,
) -> None:
    """The robustness block: the suite's leaderboard and forensics (or, --block NAME, the suite alone)."""
    from tools import blocks

    table = Path("docs") / blocks.ABLATION_MD
    if block != "robustness":
        _write_blocks(into, block, lambda target: blocks.suite_block(suite_dir, block), allow_dirty)
        return
    _write_blocks(into, "robustness", lambda target: blocks.robustness_block(suite_dir, table, target), allow_dirty)


@results_app.command(
    "models",
    epilog=examples(
        "python -m tools results models models --suite runs/suite/models-test --default models/quick_dagger4.pt "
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
    from tools import model_cards

    console.print(f"wrote the models block of {model_cards.write(models_dir, suite_dir, default, into, allow_dirty)}")


@results_app.command(
    "machines",
    epilog=examples(
        "python -m tools results machines runs/quick runs/quick-kernels --flights runs/quick-maps/a/eval "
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
    from tools import blocks

    if len(flights) not in (0, 2):
        raise AvoidError("results machines: give no eval folders or two (--flights EA --flights EB)")
    ends = flights or (None, None)
    _write_blocks(into, block, lambda target: blocks.machines_block(run_a, run_b, *ends, name=block), allow_dirty)


@results_app.command(
    "dynamics",
    epilog=examples(
        "avoid dynamics --out runs/dynamics && python -m tools results dynamics runs/dynamics --into docs/dynamics.md"
        "   # make dynamics-docs"
    ),
)
@handle_errors
def results_dynamics_cmd(
    run_dir: Path = typer.Argument(Path("runs/dynamics"), help="The folder avoid dynamics wrote."),
    into: list[Path] = IntoOpt,
    allow_dirty: bool = AllowDirtyOpt,
) -> None:
    """The dynamics block: the quadrotor's measured response, from avoid dynamics' response.json."""
    from tools import dynamics_block

    _write_blocks(
        into, dynamics_block.BLOCK, lambda target: dynamics_block.dynamics_block(run_dir, target), allow_dirty
    )


@results_app.command(
    "timings",
    epilog=examples(
        "python -m tools results timings --into README.md --into docs/getting-started.md   # make timings-docs",
        "python -m tools results timings --suite runs/suite/standard-test --into /tmp/timings.md   # after make suite",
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
    from tools import timings

    _write_blocks(into, timings.BLOCK, lambda target: timings.timings_block(Path("."), suite_dir), allow_dirty)


if __name__ == "__main__":  # pragma: no cover
    app()
