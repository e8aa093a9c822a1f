"""Tools: the resolved config and its explainer, and the quadrotor's measured response."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer
from rich.table import Table

from avoidcli.commands.common import ConfigOpt, SetOpt, command_in, config_from, console, fail
from avoidcli.config import config_markdown, dump_config
from avoidcli.config import explain as explain_fields
from avoidcli.config.explain import CONFIG_PAGES

PANEL = "Tools"
command = command_in(PANEL)


@command(
    "config",
    "avoid config                                      # the built-in defaults (= configs/quick.yaml)",
    "avoid config -c configs/paper.yaml --set sim.speed_mps=3",
    "avoid config --explain train                       # every train field: type, default, value, meaning",
    "avoid config --explain --markdown > docs/config.md   # and --page config-learning.md: the docs' reference",
)
def config_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    explain: bool = typer.Option(False, "--explain", help="Every field with its type, default, value and meaning."),
    section: Optional[str] = typer.Argument(
        None, help="With --explain: one section or field, e.g. train or sim.camera."
    ),
    markdown: bool = typer.Option(False, "--markdown", help="With --explain: a page of the docs' config reference."),
    page: str = typer.Option("config.md", "--page", help=f"With --markdown: which page ({', '.join(CONFIG_PAGES)})."),
) -> None:
    """Print the resolved config (after --config and --set) as YAML, or explain its fields."""
    if markdown:
        if page not in CONFIG_PAGES:
            fail(f"--page {page}: not a page of the config reference; one of {', '.join(CONFIG_PAGES)}")
        typer.echo(config_markdown(page), nl=False)
        return
    cfg = config_from(config, set_)
    if not explain:
        if section:
            fail(f"'{section}': a section is shown with --explain, e.g. 'avoid config --explain {section}'")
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


@command(
    "dynamics",
    "avoid dynamics                                    # the quadrotor's response: runs/dynamics/response.json, .png",
    "avoid dynamics --set sim.quadrotor.yaw_bandwidth_rad_s=6 --out runs/dynamics-soft   # a softer yaw loop",
    "avoid dynamics --set sim.speed_mps=4              # the heading steps at 0, 4 and 8 m/s",
)
def dynamics_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    out: Path = typer.Option(Path("runs/dynamics"), "--out", help="Folder for response.json and response.png."),
) -> None:
    """Fly the quadrotor of sim.dynamics (sim.quadrotor's body and controller, whatever sim.dynamics says)
    through hover, heading steps, the paper's commands and gusts, and show its response: the figures as
    a table, the series as response.png."""
    from avoidcli.learn.hardware import machine_info
    from avoidcli.render.console import table
    from avoidcli.sim import response
    from avoidcli.util.fileio import write_json

    cfg = config_from(config, set_)
    result = response.measure(cfg.sim, machine_info())
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "response.json", result)
    response.plot(result, out / "response.png")
    table("quadrotor response", ["manoeuvre", "figure", "value"], response.rows(result))
    console.print(f"written: {out / 'response.json'}, {out / 'response.png'}")
