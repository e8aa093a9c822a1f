"""`avoid view`: a file the stages wrote as a Rerun recording (the optional extra avoidcli[viz])."""

from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import List, Optional

import typer

from avoidcli.commands.common import command_in, console, fail

PANEL = "Tools"
command = command_in(PANEL)
# --rerun on fly, record, eval and dagger: what they fly streamed to Rerun (live_recording below)
RerunOpt = typer.Option(False, "--rerun", help="Stream what is flown to Rerun as it finishes (avoidcli[viz]).")
RerunSaveOpt = typer.Option(None, "--save", help="With --rerun: write the recording to this .rrd file.")
RerunSpawnOpt = typer.Option(False, "--spawn", help="With --rerun: open Rerun's native viewer.")
VIZ_EXTRA = "pip install -c constraints.txt -e '.[viz]' (rerun-sdk; make setup installs it)"


def need_rerun(who: str) -> None:
    """One line, exit 1, where the optional extra is missing: checked before any work or flight."""
    try:
        import rerun  # noqa: F401  # the optional extra avoidcli[viz]
    except ImportError:
        fail(f"{who} needs Rerun, which is not installed: {VIZ_EXTRA}")


SUMMARY_LINES = {
    "episode": "{ticks} ticks",
    "keys": "replayed: {ticks} ticks",
    "demos": "{episodes} episodes, {ticks} ticks",
    "eval": "{worlds} worlds",
    "crashes": "{crashes} crashes",
    "suite": "{families} families, {flights} flights",
}


@command(
    "view",
    "avoid view runs/quick/bc/demos/episode_00000.npz --save runs/view/episode.rrd   # open: rerun FILE",
    "avoid view runs/quick/bc/demos --save runs/view/demos.rrd       # every episode, a tab each",
    "avoid view runs/quick/dagger2/demos/episode_00000.npz --checkpoint models/quick_dagger4.pt --save ep.rrd"
    "   # how sure the network was, tick by tick",
    "avoid view examples/keys/train_arena_000.keys --save runs/view/keys.rrd   # a keystroke file, replayed",
    "avoid view runs/quick/dagger2/eval/crashes --save runs/view/crashes.rrd   # each crash and its forensics",
    "avoid view runs/quick/dagger2/eval --save runs/view/eval.rrd    # every world flown, on a world timeline",
    "avoid view runs/quick/dagger2/eval --serve --port 9090           # over SSH: forward ports 9090 and 9091",
    "avoid view runs/quick/bc/demos/episode_00000.npz --spawn         # the native viewer, on this machine",
    "avoid view runs/suite/standard-test/suite.json --save runs/view/suite.rrd   # after make suite: every family",
)
def view_cmd(
    path: Path = typer.Argument(
        ..., help="An episode (.npz), demos folder, keystroke file (.keys), eval folder, crashes folder or suite.json."
    ),
    save: Optional[Path] = typer.Option(None, "--save", help="Write the recording to this .rrd file."),
    spawn: bool = typer.Option(False, "--spawn", help="Open Rerun's native viewer with the recording."),
    serve: bool = typer.Option(False, "--serve", help="Serve Rerun's web viewer (for a machine reached over SSH)."),
    port: int = typer.Option(9090, "--port", help="With --serve: the web viewer's port."),
    worlds: Optional[List[Path]] = typer.Option(
        None, "--worlds", help="A folder of world files to find the flights' worlds in (repeatable)."
    ),
    checkpoint: Optional[Path] = typer.Option(
        None, "--checkpoint", help="Episodes: this network's class probabilities at every tick, from its clips."
    ),
) -> None:
    """Show what the drone saw and did: its camera, the network's input, the map and path, the series, the events."""
    need_rerun("avoid view")
    from avoidcli.viz import rrd, view  # the command's modules load only when it runs

    summary = view.run(path, save, spawn, serve, port, list(worlds or []), checkpoint)
    what = SUMMARY_LINES[summary["kind"]].format(**summary)
    if summary.get("network_differs") is not None:
        what += f", the network's command not the label at {summary['network_differs']}"
    if save is not None:
        console.print(f"view: {path} ({summary['kind']}, {what}) -> {save}; open it with: rerun {save}")
    elif serve:
        tunnel = f"ssh -L {port}:127.0.0.1:{port} -L {port + 1}:127.0.0.1:{port + 1} HOST"
        console.print(f"view: serving {path}: open {rrd.viewer_url(port)} (over SSH first: {tunnel})", soft_wrap=True)
        typer.echo("press Ctrl-C to stop")
        serve_until_stopped()


def _stop(signum, frame):
    raise KeyboardInterrupt


def serve_until_stopped() -> None:
    """Serve until Ctrl-C or a kill (SIGTERM). Both handlers are set here: a process started in the
    background by a non-interactive shell (a script's ``avoid view ... --serve &``, CI) inherits
    SIGINT ignored, and Python then never raises KeyboardInterrupt, so Ctrl-C sent to it did nothing."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _stop)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass


def live_recording(who: str, rerun: bool, save: Optional[Path], spawn: bool, ray: Optional[str], name: str):
    """``--rerun``'s recording, opened (None without --rerun); the options that do not go together, one line each."""
    if (save is not None or spawn) and not rerun:
        fail(f"{who}: --save and --spawn are where --rerun's recording goes; add --rerun")
    if not rerun:
        return None
    if ray is not None:
        fail(f"{who}: --rerun streams what is flown here; with --ray it flies on the cluster (view the files after it)")
    need_rerun("--rerun")
    from avoidcli.viz import rrd  # the viewer's modules load only when asked for

    rec = rrd.open_recording(name, save, spawn, False, 0)
    if save is not None:
        console.print(f"{who}: streaming to Rerun as it flies -> {save} (open it with: rerun {save})")
    return rec


def live_eval(rerun: bool, save: Optional[Path], spawn: bool, ray: Optional[str], name: str, sim_dt: float) -> dict:
    """``--rerun`` on avoid eval: eval's ``on_flights``, the recording the flights stream into as eval
    finishes them (``{}`` without --rerun)."""
    rec = live_recording("eval", rerun, save, spawn, ray, name)
    if rec is None:
        return {}
    from avoidcli.viz import live  # the viewer's modules load only when asked for

    return {"on_flights": live.LiveEval(rec, sim_dt)}


def live_episodes(who: str, rerun, save, spawn, ray, root: Path, cfg, worlds: list[Path]) -> dict:
    """``--rerun`` on avoid record and avoid dagger: their ``on_episode``, each episode file under
    ``root`` logged once written (``{}`` without --rerun)."""
    rec = live_recording(who, rerun, save, spawn, ray, Path(root).name)
    if rec is None:
        return {}
    from avoidcli.viz import live  # the viewer's modules load only when asked for

    return {"on_episode": live.LiveEpisodes(rec, root, cfg, worlds)}


def live_flight(rec):
    """``--rerun`` on avoid fly: the ``FlyOptions.live`` each tick goes to (None without --rerun)."""
    if rec is None:
        return None
    from avoidcli.viz import live  # the viewer's modules load only when asked for

    return live.LiveFlight(rec)


def close_live(live: dict) -> None:
    """``--rerun``'s recordings finished (a file: its footer written), once the stage is done."""
    for stream in live.values():
        stream.close()
