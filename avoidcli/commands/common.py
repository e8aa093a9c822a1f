"""What every `avoid` command shares: the typer app, the consoles, the common options, the error
handling (a user's mistake, ``AvoidError``, prints one line and exits 1; ``--debug`` or
``AVOID_DEBUG=1`` shows its traceback) and the summary tables.

The commands live in the modules beside this one, one per help panel; ``avoidcli/cli.py``
imports them all. Each command imports its stage inside its function, so that ``avoid --help``
and the quick commands start without torch or PyBullet."""

from __future__ import annotations

import functools
import os
import re
import sys
from pathlib import Path
from typing import List, Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table
from typer.core import TyperArgument, TyperOption

from avoidcli.config import Config, load_config
from avoidcli.errors import AvoidError
from avoidcli.util.stats import format_group

# typer 0.29's help shows a value placeholder after every option, flags included (`--check <bool>`,
# `--help <bool>`), the list type of a repeatable one (`<list[Path]>`), and a required argument in
# braces on the usage line (`{checkpoint}`). Every command's help reads as click's instead: a flag
# shows no placeholder, a repeatable option or variadic argument one value's (`<path>`), and the usage
# line names arguments in capitals, optional ones in brackets (`CHECKPOINT`, `[WORLD]`, `RUNS...`).
_typer_option_placeholder = TyperOption.display_type_rich
_typer_argument_placeholder = TyperArgument.display_type_rich


def _one_value(shown: str | None) -> str | None:
    element = re.fullmatch(r"<list\[(\w+)\]>", shown or "")
    return f"<{element[1].lower()}>" if element else shown


def _option_placeholder(self: TyperOption, ctx) -> str | None:
    if self.is_flag or self.count:
        return None  # a flag takes no value
    return _one_value(_typer_option_placeholder(self, ctx))


def _argument_usage(self: TyperArgument, ctx) -> list[str]:
    name = self.metavar or (self.name or "").upper()
    name = name if self.required else f"[{name}]"
    return [name + ("..." if self.nargs != 1 else "")]


TyperOption.display_type_rich = _option_placeholder
TyperArgument.display_type_rich = lambda self, ctx: _one_value(_typer_argument_placeholder(self, ctx))
TyperArgument.get_usage_pieces = _argument_usage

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
DEBUG = bool(os.environ.get("AVOID_DEBUG"))  # set by --debug (main)

ConfigOpt = typer.Option(None, "--config", "-c", help="Pipeline config YAML (default: the built-in quick config).")
SetOpt = typer.Option(None, "--set", "-s", help="Override a config field, e.g. --set sim.speed_mps=3 (repeatable).")
ProgressOpt = typer.Option(True, "--progress/--no-progress", help="Show progress bars.")
RayOpt = typer.Option(
    None,
    "--ray",
    metavar="ADDRESS",
    help="Run the tasks on a Ray cluster, the same files as without: local (a Ray here), auto (the cluster "
    "'ray start' made here) or HOST:PORT (its head). Needs avoidcli[ray]; docs/scaling.md.",
)
RayCpusOpt = typer.Option(1.0, "--ray-cpus", help="With --ray: CPUs each task asks of a node.")


def examples(*lines: str) -> str:
    """A command's epilog: its examples, one paragraph each (the help renderer is markdown)."""
    return "Examples:\n\n" + "\n\n".join("  " + line for line in lines)


def out_option(stage_folder: str):
    """--out for a stage whose output goes to <run_dir>/<stage_folder> by default."""
    return typer.Option(None, "--out", "-o", help=f"Output folder (default: <run_dir>/{stage_folder}).")


def fail(message: str) -> None:
    # escaped: a message's own brackets (pip install 'avoidcli[ray]', a list) are text, not markup
    err_console.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(1)


def handle_errors(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except AvoidError as e:
            if DEBUG:
                raise
            fail(str(e))
        except KeyboardInterrupt:
            err_console.print("interrupted: finished outputs were kept")
            raise typer.Exit(130) from None

    return wrapper


def command_in(panel: str):
    """The decorator of a help panel's commands: ``@command(name, *examples)`` registers the function
    as ``avoid <name>`` in ``panel``, its examples (one per line) as its epilog, and its ``AvoidError``
    as one line (``handle_errors``)."""

    def command(name: str, *example_lines: str):
        def register(fn):
            epilog = examples(*example_lines) if example_lines else None
            return app.command(name, rich_help_panel=panel, epilog=epilog)(handle_errors(fn))

        return register

    return command


@app.callback()
def main(debug: bool = typer.Option(False, "--debug", help="Show tracebacks for errors.")) -> None:
    if not sys.stderr.isatty():
        os.environ.setdefault("TQDM_MININTERVAL", "10")  # progress in logs: a line every 10 s, not every tick
    global DEBUG
    DEBUG = debug or bool(os.environ.get("AVOID_DEBUG"))


def config_from(config: Optional[Path], overrides: Optional[List[str]]) -> Config:
    return load_config(config, overrides or [])


def set_given(section, **flags) -> None:
    """Set each of a config section's fields that a command-line flag gave (None: the flag was not given)."""
    for name, value in flags.items():
        if value is not None:
            setattr(section, name, value)


def table(title: str, columns: list[str], rows: list[list]) -> None:
    console.print(f"[bold]{title}[/]", highlight=False)
    table_plain(columns, rows)


def table_plain(columns: list[str], rows: list[list]) -> None:
    t = Table()
    for c in columns:
        t.add_column(c, justify="right" if c not in ("name", "kind", "world", "split", "outcome") else "left")
    for r in rows:
        t.add_row(*[f"{v:.3f}" if isinstance(v, float) else str(v) for v in r])
    console.print(t)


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
    table_plain(["policy", "unseen worlds", "canonical maps", "mean progress", "mean min clearance (m)"], rows)
    off = summary.get("offline")
    if off:
        table_plain(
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


def print_leaderboard(report: dict, labels: list[str], split: str) -> None:
    """The suite's table (worlds crossed per family and policy) and each checkpoint's crash forensics."""
    cols = [*labels, "scripted", "straight"]
    title = f"suite {report['suite']['name']} ({split} seeds): worlds crossed, 95% Wilson interval"
    console.print(f"[bold]{title}[/]", highlight=False)
    rows = [
        [
            f["name"],
            f["worlds"],
            *[format_group(f["policies"][c]) for c in cols],
            f"{100 * f['ceiling']['raw_success_rate']:.0f}%",
        ]
        for f in report["families"]
    ]
    table_plain(["family", "worlds", *cols, "scripted ceiling (raw draws)"], rows)
    for f in report["families"]:
        if f["name"] != "all":
            continue
        for lb in labels:
            fx = f["forensics"][lb]
            if fx["crashes"]:
                console.print(f"{lb}: {fx['crashes']} crashes; {format_forensics(fx)}", highlight=False)
