"""Tools: the resolved config and its explainer, and the docs-check of generated blocks."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer
from rich.table import Table

from avoidcli.commands.common import ConfigOpt, SetOpt, command_in, config_from, console, err_console, fail, table_plain
from avoidcli.config import config_markdown, dump_config
from avoidcli.config import explain as explain_fields

PANEL = "Tools"
command = command_in(PANEL)


@command(
    "config",
    "avoid config                                      # the built-in defaults (= configs/quick.yaml)",
    "avoid config -c configs/paper.yaml --set sim.speed_mps=3",
    "avoid config --explain train                       # every train field: type, default, value, meaning",
    "avoid config --explain --markdown > docs/config.md",
)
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
    "docs-check",
    "avoid docs-check README.md docs/*.md          # list every generated block: current, or from an older commit",
    "avoid docs-check README.md docs/*.md --mark   # mark the stale blocks as such (and unmark current ones)",
)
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
    from avoidcli.experiments import docs_check, prose_figures  # the command's stage loads only when it runs

    findings = docs_check.run(files, mark)
    table_plain(
        ["file", "block", "run", "status", "marked", "detail"],
        [[str(f.file), f.block, f.run[:7], f.status, "yes" if f.marked else "no", f.detail] for f in findings],
    )
    bad = [f for f in findings if not f.ok]
    if bad:
        fail(
            f"docs-check: {len(bad)} block(s) say less than git does, the first {bad[0].file}: {bad[0].block} "
            f"({bad[0].status}, {'marked' if bad[0].marked else 'not marked'}); run 'avoid docs-check "
            f"{' '.join(map(str, files))} --mark' (or regenerate the block)"
        )
    figures = prose_figures.find(files)
    for f in figures[:10]:
        err_console.print(str(f), highlight=False, soft_wrap=True)
    if figures:
        fail(
            f"docs-check: {len(figures)} measured figure(s) typed outside the generated blocks, the first "
            f"{figures[0].file}:{figures[0].line} ('{figures[0].figure}'); put it in a block its command writes, "
            "or say it without the number (allowed constants: avoidcli/experiments/prose_figures.py)"
        )
    stale = sum(f.status in ("stale", "unrecorded") for f in findings)
    console.print(
        f"docs-check: {len(findings)} blocks, {stale} from an older commit (each marked as such); "
        "no measured figure outside them"
    )
