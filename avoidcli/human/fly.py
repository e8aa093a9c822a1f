"""`avoid fly`: a person (or the synthetic human-like pilot) flies one world; the flight is saved
as a keystroke file (format ``avoid-keys 2``, avoidcli/formats/keys.py) that ``avoid record`` replays.

Front ends:

- ``terminal``: the forward camera drawn in the terminal with half-block characters in 24
  grey levels, a status line (distance, heading, command), keys read from the terminal in
  raw mode; works over SSH and without a display. A terminal reports key presses, not
  releases, so a press of left (a, h or the left arrow) or right (d, l or the right arrow)
  holds that command for ``hold_ms`` after the last press or auto-repeat; no key is straight,
  as in the paper. q quits (the flight so far is saved), r restarts after a crash.
- ``window``: PyBullet's GUI where a display exists (the default there): the world from just
  behind the drone, following it, with a status line; arrow keys or a / d, held (the GUI
  reports presses and releases), and a small top-down map (the GUI's RGB preview pane, a
  view from above with the drone as a red marker).
- ``none``: no person; ``--synthetic humanlike`` flies (see ``HumanlikePilot``).

Time: each tick reads the keys that arrived since the last one, so every command is tied to
a tick and the file's timestamps are simulation time (tick / control_hz): replay is exact
whatever ``--slowmo`` paced the person. The file ends with the flight's fingerprint, which
``avoid record`` checks on replay. After a crash and a restart, only the last attempt is saved.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from avoidcli import LEFT, RIGHT, STRAIGHT
from avoidcli.config import Config
from avoidcli.errors import AvoidError
from avoidcli.formats.episode import ENDED
from avoidcli.formats.keys import FLOWN_SEED, keys_from_commands, sim_fingerprint, trajectory_fingerprint
from avoidcli.formats.world import load_world
from avoidcli.human.front_ends import TerminalFrontEnd, WindowFrontEnd
from avoidcli.human.gamepad import DEFAULT_MAPPING, HOLD_HINT, GamepadFrontEnd, load_mapping, require_device
from avoidcli.learn.hardware import keep_freed_buffers, torch_threads
from avoidcli.learn.policies import load_policy
from avoidcli.sim.control import NetworkCommander, NoiseBurst
from avoidcli.sim.env import AvoidEnv, jittered_start
from avoidcli.sim.pilots import GatedHumanlikePilot, HumanlikePilot
from avoidcli.util.fileio import write_text

COMMAND_NAMES = {LEFT: "left", RIGHT: "right", STRAIGHT: "straight"}


@dataclass
class FlyOptions:
    """How `avoid fly` flies, checked when made (the CLI makes one from its options), so that
    ``run`` only flies. ``front_end`` 'auto' resolves here: a window where there is a display,
    else the terminal; 'none' for a synthetic pilot."""

    front_end: str = "auto"  # window, terminal, none (synthetic pilots only) or auto
    input: str = "keyboard"  # keyboard, or gamepad (a joystick, pygame: its own window; avoidcli[gamepad])
    mapping: str = str(DEFAULT_MAPPING)  # with input gamepad: the mapping file avoid fly --calibrate wrote
    no_device: bool = False  # with input gamepad: read the stick's events with no device open (tests post them)
    slowmo: float = 1.0  # wall-clock slow motion (2 = half speed); the file keeps simulation time
    pilot_name: str = ""  # who flew, kept in the file
    synthetic: str | None = None  # 'humanlike': the scripted pilot with a person's reaction lag
    seed: int = 0  # the synthetic pilot's misses
    countdown_s: int = 3
    hold_ms: float = 150.0  # the terminal front end: a key counts as held this long after its last repeat
    on_crash: str = "ask"  # ask (r restarts, q saves) or save
    checkpoint: str = ""  # a network flies; the person takes over by steering, hands back with n or by idling
    handback_idle_s: float = 1.5  # with a checkpoint: control goes back to the network after this long without a key
    noise_prob: float = 0.0  # DART: chance per tick, while the person flies, that a burst of a random command starts
    noise_ticks: tuple = (3, 8)  # a burst's length in ticks, drawn in this range
    start_jitter: tuple = (
        0.0,
        0.0,
    )  # (y_m, heading_deg): the start drawn this far off the world's, seeded (stand-in rounds)
    live: object = None  # --rerun: a viz.live.LiveFlight handed each attempt, tick and outcome (it only reads them)

    def __post_init__(self) -> None:
        if self.synthetic not in (None, "humanlike"):
            raise AvoidError(f"--synthetic {self.synthetic}: unknown; the one synthetic pilot is 'humanlike'")
        if self.input not in ("keyboard", "gamepad"):
            raise AvoidError(f"--input {self.input}: unknown; choose keyboard or gamepad")
        if self.input == "gamepad":
            if self.synthetic:
                raise AvoidError("--input gamepad is a person's; a synthetic pilot needs no input (drop --input)")
            self.front_end = "gamepad"  # the stick's own window; the keyboard front ends are not opened
            if not self.no_device:
                require_device()  # none connected: one line, before the mapping is looked for
            load_mapping(self.mapping)  # a missing or bad mapping fails here, before anything flies
        elif self.front_end not in ("auto", "terminal", "window", "none"):
            raise AvoidError(f"--front-end {self.front_end}: unknown; choose terminal, window, none or auto")
        if self.front_end == "auto":
            self.front_end = "none" if self.synthetic else ("window" if os.environ.get("DISPLAY") else "terminal")
        if self.front_end == "none" and not self.synthetic:
            raise AvoidError("--front-end none needs a pilot that is not a person: add --synthetic humanlike")
        if self.front_end == "terminal" and not (
            os.isatty(sys.stdin.fileno()) or os.environ.get("AVOID_FLY_ANY_STDIN")
        ):
            raise AvoidError(
                "avoid fly: the terminal front end needs a terminal on stdin; run it in a terminal, "
                "or pass --synthetic humanlike --front-end none"
            )
        if self.on_crash not in ("ask", "save"):
            raise AvoidError(f"--on-crash {self.on_crash}: unknown; choose ask (r restarts, q saves) or save")
        if self.checkpoint and not Path(self.checkpoint).is_file():
            raise AvoidError(
                f"--checkpoint {self.checkpoint}: not found; pass a trained checkpoint (.pt) or ensemble (.json)"
            )
        if not 0 <= self.noise_prob < 1 or not 1 <= self.noise_ticks[0] <= self.noise_ticks[1]:
            raise AvoidError(f"--noise {self.noise_prob}: must lie in [0, 1), with burst lengths 1 <= lo <= hi")
        if self.handback_idle_s <= 0:
            raise AvoidError(f"--handback-idle {self.handback_idle_s}: must be > 0 seconds")
        if self.slowmo <= 0:
            raise AvoidError(f"--slowmo {self.slowmo}: must be > 0 (2 = half speed, 0.5 = double speed)")


def run(
    cfg: Config, world_path: str | Path, out: str | Path, options: FlyOptions | None = None, log=print, **option_fields
) -> dict:
    """Fly ``world_path`` once (the last attempt, after restarts) and write the keystroke file ``out``;
    ``options`` (or FlyOptions fields given by name) say how."""
    opts = options or FlyOptions(**option_fields)
    world = load_world(world_path)
    env = AvoidEnv(world, cfg.sim)
    front = opts.front_end
    ui = {
        "terminal": lambda: TerminalFrontEnd(opts.hold_ms),
        "window": lambda: WindowFrontEnd(world, cfg.sim),
        "gamepad": lambda: GamepadFrontEnd(load_mapping(opts.mapping), allow_no_device=opts.no_device),
    }.get(front, lambda: None)()
    network = None
    if opts.checkpoint:
        keep_freed_buffers()  # each decision's activations reuse the last one's pages
        network = load_policy(opts.checkpoint, threads=1)
    try:
        if ui:
            ui.__enter__()
        with torch_threads(1 if network is not None else None):  # one thread: the arithmetic replay repeats
            trace, pilot = _fly_attempts(env, world, cfg, opts, ui, network)
    finally:
        if ui:
            ui.__exit__(None, None, None)
        env.close()
    return _write_keys(out, cfg, world, opts, trace, pilot, network)


@dataclass
class FlightTrace:
    """One attempt, tick by tick: the keys held, what flew, the poses, and the control and noise events."""

    keys: list = field(default_factory=list)  # the key the person (or stand-in) held: their command
    flown: list = field(default_factory=list)
    poses: list = field(default_factory=list)
    control: list = field(default_factory=list)  # (tick, 'takeover'|'handback')
    noise: list = field(default_factory=list)  # (tick, command, ticks)
    outcome: str = "flying"
    start: tuple | None = None  # where the flight started, where not the world's start
    person: list = field(default_factory=list)  # whether the person (or stand-in) was in control, per tick

    @property
    def person_ticks(self) -> int:
        return int(sum(self.person))


def _fly_attempts(env, world, cfg: Config, opts: FlyOptions, ui, network):
    """Attempts until one is kept (a crash with on_crash 'ask' offers a restart): its trace and
    the synthetic pilot that flew it (None for a person)."""
    while True:
        trace, pilot = _fly_once(env, world, cfg, opts, ui, network)
        if ui and trace.outcome == "crash" and opts.on_crash == "ask":
            ui.message("crashed: r to restart, q to save this flight and quit")
            if ui.wait_for("rq") == "r":
                continue
        return trace, pilot


def _fly_once(env, world, cfg: Config, opts: FlyOptions, ui, network):
    """One attempt. Without a network the person (or the synthetic pilot) flies throughout. With
    one, the network flies until the person steers (a takeover), and again after the hand-back key
    (n) or ``handback_idle_s`` without a steering key; the stand-in decides both itself. With
    ``noise_prob``, bursts of a random command are flown while the person is in control (DART):
    the person's keys, reacting to them, stay the labels."""
    dt = 1.0 / cfg.sim.control_hz
    start = _jittered_start(world, cfg, opts)
    obs, info = env.reset(seed=FLOWN_SEED, options={"start": start} if start else None)
    pilot = None
    if opts.synthetic:
        pilot = (GatedHumanlikePilot if network is not None else HumanlikePilot)(world, cfg.sim, cfg.pilot, opts.seed)
    commander = NetworkCommander(network) if network is not None else None
    trace = FlightTrace(start=start)
    noise = NoiseBurst(
        opts.noise_prob, tuple(opts.noise_ticks), np.random.default_rng([opts.seed, 1]), events=trace.noise
    )
    hands = Hands(person=network is None)
    if opts.live:
        opts.live.start(world)
    if ui:
        _countdown(ui, obs, env, world, opts, network is not None)
    t_wall = time.perf_counter()
    while True:
        tick = len(trace.flown)
        net_cmd = commander(obs, info["heading_deg"]) if commander is not None else None  # it sees every frame
        if ui:
            keys = ui.read()
            if ui.pressed(keys, "q"):
                trace.outcome = ENDED
                if opts.live:
                    opts.live.end(ENDED)
                return trace, pilot
            key = hands.person_keys(ui, keys, tick, dt, opts.handback_idle_s, network is not None, trace.control)
        else:
            key = hands.stand_in_keys(pilot, info, net_cmd, tick, trace.control)
        if hands.person:
            noise.maybe_start(tick)
        cmd = noise.fly(key if hands.person else net_cmd)
        trace.keys.append(key)
        trace.flown.append(cmd)
        trace.person.append(hands.person)
        trace.poses.append((info["x_m"], info["y_m"], math.radians(info["heading_deg"])))
        if opts.live:
            opts.live.tick(obs, info, cmd, key, net_cmd, hands.person)
        obs, _, terminated, truncated, info = env.step(cmd)
        if ui:
            _show(ui, obs, env, world, info, cmd, net_cmd, hands.person)
            t_wall += dt * opts.slowmo  # paced in wall time; the file keeps simulation time
            time.sleep(max(0.0, t_wall - time.perf_counter()))
        if terminated or truncated:
            trace.outcome = info["outcome"]
            if opts.live:
                opts.live.end(trace.outcome)
            return trace, pilot


@dataclass
class Hands:
    """Who has the sticks during a flight with a network: the person (or stand-in) or the network;
    each change is logged as (tick, 'takeover' | 'handback'). With a gamepad, the held takeover
    control decides; with a keyboard, a steering key takes over and n or idle time hands back."""

    person: bool
    last_key_tick: int = -1

    def person_keys(self, ui, keys, tick: int, dt: float, handback_idle_s: float, with_network: bool, log) -> int:
        """The key a person holds this tick; steering takes over from the network, the hand-back key
        (n) or ``handback_idle_s`` without steering gives control back."""
        key = ui.command_now(keys, tick * dt)
        if key != STRAIGHT:
            self.last_key_tick = tick
        held = ui.takeover_held() if with_network else None
        if held is not None:  # a gamepad: the person flies exactly while the takeover control is held
            if held != self.person:
                self.person = held
                log.append((tick, "takeover" if held else "handback"))
        elif with_network:
            if not self.person and key != STRAIGHT:
                self.person = True
                log.append((tick, "takeover"))
            elif self.person and (ui.pressed(keys, "n") or (tick - self.last_key_tick) * dt >= handback_idle_s):
                self.person = False
                log.append((tick, "handback"))
        return key

    def stand_in_keys(self, pilot, info: dict, net_cmd: int | None, tick: int, log) -> int:
        """The stand-in's key this tick; watching a network, it decides itself when to take over."""
        if net_cmd is None:
            return pilot.act(info)
        in_control, key = pilot.act(info, net_cmd)
        if in_control != self.person:
            self.person = in_control
            log.append((tick, "takeover" if in_control else "handback"))
        return key


def _jittered_start(world, cfg: Config, opts: FlyOptions):
    """The start drawn off the world's (``start_jitter``), or None: drawn here and written to the file,
    so that replay starts where this flight did."""
    if not any(opts.start_jitter):
        return None
    start = (float(world.start_x_m), world.start_y_m, world.start_heading_deg)
    return jittered_start(world, cfg.sim, np.random.default_rng([opts.seed, 2]), start, opts.start_jitter)


def _countdown(ui, obs, env, world, opts: FlyOptions, with_network: bool) -> None:
    keys = f"(left: a/<-, right: d/->, {'n: hand back, ' if with_network else ''}q: quit)"
    if opts.front_end == "gamepad":
        keys = f"(stick left/right{', ' + HOLD_HINT if with_network else ''}; q: quit)"
    for n in range(opts.countdown_s, 0, -1):
        ui.draw(obs, env.flight.pose, f"{world.name}: starting in {n}   {keys}", env.flight.t_s)
        time.sleep(1.0)


def _show(ui, obs, env, world, info: dict, cmd: int, net_cmd: int | None, person: bool) -> None:
    who = (
        "" if net_cmd is None else f"  [{'YOU' if person else 'network'} flying; network says {COMMAND_NAMES[net_cmd]}]"
    )
    status = (
        f"{world.name}  {info['progress_m']:6.1f} m  heading {info['heading_deg']:+5.1f} deg  "
        f"{COMMAND_NAMES[cmd]:>8}  clearance {info['clearance_m']:4.2f} m{who}"
    )
    ui.draw(obs, env.flight.pose, status, env.flight.t_s)


def fly_stand_in(
    cfg: Config,
    worlds: list,
    out: Path,
    episodes: int,
    seed: int,
    checkpoint: str = "",
    noise_prob: float = 0.0,
    start_jitter: tuple = (0.0, 0.0),
    progress: bool = True,
    person: str = "",
) -> dict:
    """A round of the person's stand-in (or, with ``person``, of that person at the keyboard, in
    the front end ``avoid fly`` opens): ``episodes`` flights, flight ``i`` of world ``i mod
    len(worlds)`` seeded ``[seed, i]``, each written as a keystroke file in ``out``; with
    ``checkpoint`` the network flies and the stand-in takes over (HG-DAgger), with ``noise_prob``
    DART bursts fly while the stand-in does. Returns the files and what the round cost the
    person's attention: flights, minutes of flight watched, ticks at the keys and in control, takeovers."""
    from tqdm import tqdm  # only long loops show progress

    out.mkdir(parents=True, exist_ok=True)
    files, cost = [], {"flights": 0, "ticks": 0, "key_ticks": 0, "person_ticks": 0, "takeovers": 0, "noise_bursts": 0}
    for i in tqdm(range(episodes), desc="stand-in flights", unit="flight", disable=not progress or bool(person)):
        world = Path(worlds[i % len(worlds)])
        path = out / f"flight_{i:05d}_{world.stem}.keys"
        opts = FlyOptions(
            front_end="auto" if person else "none",
            synthetic=None if person else "humanlike",
            seed=int(np.random.default_rng([seed, i]).integers(2**31)),
            checkpoint=str(checkpoint),
            noise_prob=noise_prob,
            start_jitter=tuple(start_jitter),
            pilot_name=person or "synthetic-humanlike",
            on_crash="save",
        )
        r = run(cfg, world, path, opts)
        files.append(str(path))
        cost["flights"] += 1
        for k in ("ticks", "key_ticks", "person_ticks", "takeovers", "noise_bursts"):
            cost[k] += r[k]
    cost["minutes_watched"] = round(cost["ticks"] / cfg.sim.control_hz / 60.0, 2)
    return {"files": files, "attention": cost}


def _tick_time(tick: int, rate_hz: float) -> float:
    """A tick's event time in the file: at or just before the tick, never after (as keys_from_commands)."""
    return math.floor(tick / rate_hz * 1000) / 1000


def _write_keys(out, cfg: Config, world, opts: FlyOptions, trace: FlightTrace, pilot, network) -> dict:
    """The flight as a keystroke file, with who flew it, the network that flew beside them, and
    the fingerprint replay checks."""
    synthetic = opts.synthetic
    rate = cfg.sim.control_hz
    rec = keys_from_commands(np.array(trace.keys, np.uint8), rate, world.name, world.sha256)
    rec.pilot = opts.pilot_name or (f"synthetic-{synthetic}" if synthetic else "")
    rec.synthetic = pilot.description if synthetic else ""
    controller = (~np.array(trace.person, bool)).astype(np.uint8) if network is not None else None
    rec.fingerprint = trajectory_fingerprint(np.array(trace.poses, np.float32), trace.outcome, controller)
    rec.fingerprint_ticks = len(trace.poses)
    rec.sim_sha256 = sim_fingerprint(cfg.sim, with_camera=network is not None)
    if network is not None:
        rec.checkpoint_sha256 = network.weights_sha256
        rec.checkpoint_path = str(opts.checkpoint)
    rec.start = trace.start
    rec.control = tuple((_tick_time(t, rate), kind) for t, kind in trace.control)
    rec.noise = tuple((_tick_time(t, rate), c, n) for t, c, n in trace.noise)
    takeovers = sum(kind == "takeover" for _, kind in trace.control)
    note = (
        f"Flown with 'avoid fly' ({'synthetic: ' + rec.synthetic if synthetic else 'a person at the keyboard'}), "
        f"outcome {trace.outcome} after {len(trace.poses)} ticks"
        + (
            f"; the network flew, {takeovers} takeovers, {trace.person_ticks} ticks in the person's hands"
            if network is not None
            else ""
        )
        + (f"; {len(trace.noise)} noise bursts" if trace.noise else "")
        + "."
    )
    write_text(out, rec.to_text(note))
    return {
        "out": str(out),
        "world": world.name,
        "ticks": len(trace.poses),
        "outcome": trace.outcome,
        "events": len(rec.events),
        "pilot": rec.pilot,
        "synthetic": rec.synthetic,
        "fingerprint": rec.fingerprint,
        "takeovers": takeovers,
        "person_ticks": trace.person_ticks,
        "key_ticks": int(np.count_nonzero(np.array(trace.keys) != STRAIGHT)),
        "noise_bursts": len(trace.noise),
    }
