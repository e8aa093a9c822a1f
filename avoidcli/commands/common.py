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
from typer.core import TyperArgument, TyperOption

from avoidcli.config import Config, load_config
from avoidcli.errors import AvoidError
from avoidcli.render.console import console, table, table_plain  # noqa: F401 (the commands' console and tables)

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
