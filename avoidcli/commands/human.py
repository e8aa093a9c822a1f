"""Human flight: a person (or the stand-in) flies a world and leaves a keystroke file; an episode back to keystrokes."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from avoidcli.commands.common import ConfigOpt, SetOpt, command_in, config_from, console, fail
from avoidcli.commands.viz import RerunOpt, RerunSaveOpt, RerunSpawnOpt, live_flight, live_recording

PANEL = "Human flight"
command = command_in(PANEL)
# avoid fly's sticks (avoidcli/human/gamepad.py): which input, the mapping file, and its calibration
InputOpt = typer.Option("keyboard", "--input", help="keyboard, or gamepad (a joystick or RC transmitter; pygame).")
MappingOpt = typer.Option(
    "~/.config/avoid/gamepad.yaml",
    "--mapping",
    help="The gamepad mapping: read by --input gamepad, written by --calibrate.",
)
CalibrateOpt = typer.Option(
    False,
    "--calibrate",
    help="Name the gamepads, show their axes and buttons, ask for the steering axis, the takeover control "
    "and (optional) the buttons for restart and quit, write --mapping; nothing flies.",
)


@command(
    "fly",
    "avoid fly --world worlds/train_arena_000.yaml --out my_flight.keys --pilot alice      # you fly, in the terminal",
    "avoid fly --world worlds/train_arena_000.yaml --out slow.keys --slowmo 2              # at half speed",
    "avoid fly --world worlds/train_arena_001.yaml --out synth.keys --synthetic humanlike  # no person: synthetic",
    "avoid fly --world worlds/train_arena_000.yaml --out fix.keys --checkpoint models/quick_dagger4.pt\n"
    "                                    # the network flies; steer to take over, n (or 1.5 s idle) hands back",
    "avoid fly --world worlds/train_arena_000.yaml --out dart.keys --noise 0.04            # DART: random "
    "bursts to correct",
    "avoid record --keys my_flight.keys --worlds worlds --out runs/human/demos             # then replay it",
    "avoid fly --calibrate                          # your gamepad: which axis steers, which button takes over",
    "avoid fly --world worlds/train_arena_000.yaml --out pad.keys --input gamepad --checkpoint "
    "models/quick_dagger4.pt\n                                    # HOLD the trigger to fly, let go to hand back",
)
def fly_cmd(
    world: Optional[Path] = typer.Option(None, "--world", "-w", help="The world file to fly."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Keystroke file to write (avoid-keys 2; 3, network)."),
    input_: str = InputOpt,
    mapping: str = MappingOpt,
    calibrate: bool = CalibrateOpt,
    pilot: str = typer.Option("", "--pilot", help="Your name, kept in the file and the demos manifest."),
    front_end: str = typer.Option(
        "auto", "--front-end", help="window (needs a display), terminal, none (synthetic pilots), or auto."
    ),
    on_crash: str = typer.Option("ask", "--on-crash", help="ask (r restarts, q saves) or save (at once)."),
    synthetic: Optional[str] = typer.Option(
        None, "--synthetic", help="'humanlike': the scripted pilot with human reaction lag, not a person."
    ),
    slowmo: float = typer.Option(1.0, "--slowmo", help="Slow motion (2 = half speed); the file keeps sim time."),
    countdown: int = typer.Option(3, "--countdown", help="Seconds of countdown before the flight."),
    seed: int = typer.Option(0, "--seed", help="Seed of the synthetic pilot's misses and of the noise bursts."),
    checkpoint: str = typer.Option(
        "", "--checkpoint", help="A network flies; steering takes over (HG-DAgger), n or idling hands back."
    ),
    handback_idle: float = typer.Option(
        1.5, "--handback-idle", help="With --checkpoint: seconds without a steering key that hand control back."
    ),
    noise: float = typer.Option(
        0.0, "--noise", help="DART: chance per tick that a burst of a random command flies; your keys stay labels."
    ),
    rerun: bool = RerunOpt,
    save: Optional[Path] = RerunSaveOpt,
    spawn: bool = RerunSpawnOpt,
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
) -> None:
    """Fly one world with the keyboard, a gamepad (or the synthetic human-like pilot) and save a keystroke file."""
    from avoidcli.human import fly, gamepad

    if calibrate:
        return gamepad.calibrate(mapping, log=lambda line: console.print(line, highlight=False)) and None
    if world is None or out is None:
        fail("avoid fly: give --world FILE and --out FILE.keys (or --calibrate for a gamepad's mapping)")
    cfg = config_from(config, set_)
    live = live_recording("fly", rerun, save, spawn, None, Path(out).stem)
    options = fly.FlyOptions(
        front_end=front_end,
        slowmo=slowmo,
        pilot_name=pilot,
        synthetic=synthetic,
        seed=seed,
        countdown_s=countdown,
        on_crash=on_crash,
        checkpoint=checkpoint,
        handback_idle_s=handback_idle,
        noise_prob=noise,
        input=input_,
        mapping=mapping,
        live=live_flight(live),
    )  # refuses a bad option before anything flies
    r = fly.run(cfg, world, out, options)
    if live is not None:
        options.live.close()
    console.print(flight_line(r, bool(checkpoint), bool(noise)), highlight=False)


def flight_line(r: dict, with_network: bool, with_noise: bool) -> str:
    """fly's summary of the flight written: events, ticks, outcome, who flew how long, the bursts."""
    line = f"wrote {r['out']}: {r['events']} key events, {r['ticks']} ticks, outcome {r['outcome']}"
    if with_network:
        line += f", {r['takeovers']} takeovers, {r['person_ticks']} ticks in your hands"
    return (
        line
        + (f", {r['noise_bursts']} noise bursts" if with_noise else "")
        + (f" ({r['synthetic']})" if r["synthetic"] else "")
    )


@command(
    "keys-from-episode",
    "avoid keys-from-episode runs/quick/bc/demos/episode_00000.npz --out my_flight.keys",
)
def keys_from_episode_cmd(
    episode: Path = typer.Argument(..., help="An episode file written by 'avoid record'."),
    out: Path = typer.Option(..., "--out", "-o", help="Keystroke file to write."),
    worlds: Optional[Path] = typer.Option(
        None, "--worlds", "-w", help="Folder of the episode's world (default: from the demos manifest's config)."
    ),
) -> None:
    """Turn a recorded flight's commands into an editable keystroke file (format: avoidcli/formats/keys.py)."""
    from avoidcli.formats.keys import keys_from_episode
    from avoidcli.util.fileio import write_text

    rec, note = keys_from_episode(episode, worlds)
    write_text(out, rec.to_text(note))
    console.print(
        f"wrote {out}: {len(rec.events)} key events, {rec.end_s:.3f} s, world {rec.world_name}"
        + (", fingerprinted" if rec.fingerprint else "")
    )
