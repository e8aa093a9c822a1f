"""`avoid view`: a file the stages wrote as a Rerun recording (the optional extra avoidcli[viz])."""

from __future__ import annotations

import time
from pathlib import Path
from typing import List, Optional

import typer

from avoidcli.commands.common import command_in, console, fail

PANEL = "Tools"
command = command_in(PANEL)
VIZ_EXTRA = "pip install -c constraints.txt -e '.[viz]' (rerun-sdk; make setup installs it)"


def need_rerun(who: str) -> None:
    """One line, exit 1, where the optional extra is missing: checked before any work or flight."""
    try:
        import rerun  # noqa: F401  # the optional extra avoidcli[viz]
    except ImportError:
        fail(f"{who} needs Rerun, which is not installed: {VIZ_EXTRA}")


@command(
    "view",
    "avoid view runs/quick/bc/demos/episode_00000.npz --save runs/view/episode.rrd   # open: rerun FILE",
    "avoid view runs/quick/dagger2/eval --save runs/view/eval.rrd    # every world flown, on a world timeline",
    "avoid view runs/quick/dagger2/eval --serve --port 9090           # over SSH: ssh -L 9090:localhost:9090 ...",
    "avoid view runs/quick/bc/demos/episode_00000.npz --spawn         # the native viewer, on this machine",
    "avoid view runs/suite/models-test/suite.json --save runs/view/suite.rrd   # after make suite: every family",
)
def view_cmd(
    path: Path = typer.Argument(..., help="An episode file (.npz), an eval folder or a suite report (suite.json)."),
    save: Optional[Path] = typer.Option(None, "--save", help="Write the recording to this .rrd file."),
    spawn: bool = typer.Option(False, "--spawn", help="Open Rerun's native viewer with the recording."),
    serve: bool = typer.Option(False, "--serve", help="Serve Rerun's web viewer (for a machine reached over SSH)."),
    port: int = typer.Option(9090, "--port", help="With --serve: the web viewer's port."),
    worlds: Optional[List[Path]] = typer.Option(
        None, "--worlds", help="A folder of world files to find the flights' worlds in (repeatable)."
    ),
) -> None:
    """Show what the drone saw and did: its camera, the network's input, the map and path, the series, the events."""
    need_rerun("avoid view")
    from avoidcli.viz import view  # the command's module loads only when it runs

    summary = view.run(path, save, spawn, serve, port, list(worlds or []))
    what = {"episode": "{ticks} ticks", "eval": "{worlds} worlds", "suite": "{families} families, {flights} flights"}
    what = what[summary["kind"]].format(**summary)
    if save is not None:
        console.print(f"view: {path} ({summary['kind']}, {what}) -> {save}; open it with: rerun {save}")
    elif serve:
        console.print(f"view: serving {path}: open http://localhost:{port} (over SSH: ssh -L {port}:localhost:{port})")
        typer.echo("press Ctrl-C to stop")
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass


def live_eval(rerun: bool, save: Optional[Path], spawn: bool, ray: Optional[str], name: str, sim_dt: float) -> dict:
    """``--rerun`` on avoid eval: eval's ``on_flights``, the recording the flights stream into as eval
    finishes them (``{}`` without --rerun); the options that do not go together, one line each."""
    if (save is not None or spawn) and not rerun:
        fail("eval: --save and --spawn are where --rerun's recording goes; add --rerun")
    if not rerun:
        return {}
    if ray is not None:
        fail(
            "eval: --rerun streams the flights flown here; with --ray they fly on the cluster (view the eval after it)"
        )
    need_rerun("--rerun")
    from avoidcli.viz import live, rrd  # the viewer's modules load only when asked for

    stream = live.LiveEval(rrd.open_recording(name, save, spawn, False, 0), sim_dt)
    if save is not None:
        console.print(f"eval: streaming the flights to Rerun as they finish -> {save} (open it with: rerun {save})")
    return {"on_flights": stream}
