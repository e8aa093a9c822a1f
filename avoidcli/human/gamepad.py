"""`avoid fly --input gamepad`: a gamepad, or an RC transmitter that presents itself as a USB
joystick, read through pygame's joystick API (the optional extra ``avoidcli[gamepad]``), in a
pygame window of its own that shows the camera, who flies, and the network's command beside the
person's. The keyboard front ends (terminal, PyBullet window) are untouched by it.

The stick's horizontal axis is the command: ``|value| < dead_zone`` is straight, ``|value| >=
threshold`` a turn to that side, and between the two the last command holds (so a stick resting
near the threshold does not chatter). With ``--checkpoint`` the takeover control (a button, or an
analog trigger pressed past ``takeover_above``) must be **held** while the person flies: pressing
it takes over from the network, letting go hands back (the screen says so). A device unplugged
mid-flight ends the flight as 'q' does, and the keystroke file of what was flown is written.
Two buttons may stand for the keyboard's keys, so that the person need not let go of the sticks:
``restart_button`` (r: fly again after a crash) and ``quit_button`` (q: save what was flown and
quit); the window names them after a crash.

The mapping file (``avoid fly --calibrate`` writes it; docs/formats-demos.md shows it), YAML::

    format: avoid.gamepad
    version: 2                       # version 1 (no restart and quit buttons) still loads
    device: "Logitech Dual Action"   # the name the device reported when calibrated
    axis: 0                          # the stick's horizontal axis
    invert: false                    # true where pushing the stick left gives positive values
    dead_zone: 0.2                   # |value| below this: straight
    threshold: 0.5                   # |value| at or above this: a turn
    takeover_button: 5               # held: the person flies (or null, and an axis below)
    takeover_axis: null              # an analog trigger as the takeover control
    takeover_above: 0.5              # the trigger's value past which it counts as held
    restart_button: 3                # the keyboard's r after a crash (or null: the keyboard only)
    quit_button: 2                   # the keyboard's q: save what was flown and quit (or null)

Events are read from pygame's event queue, so tests post them (``pygame.event.post``) under SDL's
dummy drivers and fly without a device (``allow_no_device``).
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import yaml

from avoidcli import LEFT, RIGHT, STRAIGHT
from avoidcli.errors import AvoidError
from avoidcli.formats.header import check_header
from avoidcli.human.front_ends import FrontEnd
from avoidcli.util.fileio import read_text, write_text

MAPPING_FORMAT, MAPPING_VERSION = "avoid.gamepad", 2
READABLE_VERSIONS = (1, 2)  # version 1 has no restart_button or quit_button: they stay null
DEFAULT_MAPPING = Path("~/.config/avoid/gamepad.yaml")
EXTRA = "pip install -c constraints.txt -e '.[gamepad]' (pygame)"
NO_DEVICE = (
    "no gamepad or joystick found (pygame sees none); plug it in (an RC transmitter: in its USB joystick "
    "mode), check that the system lists it (ls /dev/input/js*), then run again"
)
HOLD_HINT = "HOLD the trigger to fly, let go to hand back"


@dataclass
class GamepadMapping:
    """Which axis steers and which control takes over (the module's docstring has the file)."""

    device: str = ""
    axis: int = 0
    invert: bool = False
    dead_zone: float = 0.2
    threshold: float = 0.5
    takeover_button: int | None = 0
    takeover_axis: int | None = None
    takeover_above: float = 0.5
    restart_button: int | None = None
    quit_button: int | None = None

    def buttons_for_keys(self) -> dict[int, str]:
        """The buttons that stand for keyboard keys: button -> key."""
        pairs = ((self.restart_button, "r"), (self.quit_button, "q"))
        return {b: key for b, key in pairs if b is not None}

    def check(self, source) -> GamepadMapping:
        if not 0.0 <= self.dead_zone < self.threshold <= 1.0:
            raise AvoidError(
                f"{source}: dead_zone {self.dead_zone} and threshold {self.threshold}: need 0 <= dead_zone "
                "< threshold <= 1; run 'avoid fly --calibrate' or fix the file"
            )
        if (self.takeover_button is None) == (self.takeover_axis is None):
            raise AvoidError(f"{source}: give one of takeover_button and takeover_axis (the other null)")
        used = [b for b in (self.takeover_button, self.restart_button, self.quit_button) if b is not None]
        if len(set(used)) < len(used):
            raise AvoidError(
                f"{source}: takeover_button, restart_button and quit_button share a button ({used}); "
                "give each its own, or null"
            )
        return self


# the fields that may be null: those typed ``int | None`` (read from the dataclass, so a new one is not forgotten)
NULLABLE = tuple(f.name for f in fields(GamepadMapping) if "None" in str(f.type))


def load_mapping(path: str | Path) -> GamepadMapping:
    """The mapping file, checked: its header, its fields (none unknown, none of the wrong type)."""
    path = Path(path).expanduser()
    if not path.is_file():
        raise AvoidError(f"{path}: no gamepad mapping; make one with 'avoid fly --calibrate --mapping {path}'")
    try:
        data = yaml.safe_load(read_text(path, "gamepad mapping"))
    except yaml.YAMLError as e:
        raise AvoidError(f"{path}: not YAML ({str(e).splitlines()[0]}); run 'avoid fly --calibrate' again") from None
    check_header(data, MAPPING_FORMAT, READABLE_VERSIONS, path, "run 'avoid fly --calibrate' to write one")
    known = {f.name: f for f in fields(GamepadMapping)}
    values = {}
    for key, value in data.items():
        if key in ("format", "version"):
            continue
        if key not in known:
            raise AvoidError(f"{path}: field '{key}' is not a mapping field; the fields: {', '.join(known)}")
        default = getattr(GamepadMapping(), key)
        want = type(default) if default is not None else int
        ok = value is None and key in NULLABLE
        ok = ok or (isinstance(value, want) and not (isinstance(value, bool) and want is not bool))
        ok = ok or (want is float and isinstance(value, int) and not isinstance(value, bool))
        if not ok:
            raise AvoidError(f"{path}: field '{key}': {value!r} is not a {want.__name__}")
        values[key] = float(value) if want is float else value
    return GamepadMapping(**values).check(path)


def mapping_text(m: GamepadMapping) -> str:
    head = {"format": MAPPING_FORMAT, "version": MAPPING_VERSION}
    return (
        "# avoid fly's gamepad mapping (avoidcli/human/gamepad.py); written by avoid fly --calibrate\n"
        + yaml.safe_dump({**head, **asdict(m)}, sort_keys=False)
    )


class StickCommand:
    """The stick's value as a command: dead zone, threshold, and the last command held between them."""

    def __init__(self, m: GamepadMapping):
        self.m, self.command = m, STRAIGHT

    def __call__(self, value: float) -> int:
        v = -value if self.m.invert else value  # from here, negative is left
        if abs(v) < self.m.dead_zone:
            self.command = STRAIGHT
        elif abs(v) >= self.m.threshold:
            self.command = LEFT if v < 0 else RIGHT
        return self.command


def import_pygame():
    """pygame, quietly, with SDL told to deliver the stick's events to a window without focus; a
    missing extra is one line."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
    try:
        import pygame  # the optional extra avoidcli[gamepad]
    except ImportError:
        raise AvoidError(f"avoid fly --input gamepad needs pygame, which is not installed: {EXTRA}") from None
    return pygame


def display_pygame():
    """``import_pygame``'s pygame with its display up: SDL's dummy video driver where there is no
    display (the window draws nowhere, the stick's events still come)."""
    pg = import_pygame()
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    pg.display.init()
    return pg


def open_joystick(pygame, allow_no_device: bool = False, who: str = "avoid fly --input gamepad"):
    """The first joystick pygame sees, opened (None where ``allow_no_device`` and there is none)."""
    pygame.joystick.init()
    if pygame.joystick.get_count() == 0:
        if allow_no_device:
            return None
        raise AvoidError(f"{who}: {NO_DEVICE}")
    stick = pygame.joystick.Joystick(0)
    stick.init()
    return stick


def require_device() -> str:
    """The first device's name, or the one line that none was found and how to check (before a
    mapping is even looked for: a missing device is the likelier fault)."""
    pg = import_pygame()
    stick = open_joystick(pg)
    return stick.get_name()


class GamepadFrontEnd(FrontEnd):
    """The stick and the takeover control read from pygame's events each tick; the camera, the status
    and who flies drawn in a pygame window (SDL's dummy video driver where there is no display)."""

    def __init__(self, mapping: GamepadMapping, allow_no_device: bool = False, scale: int = 6):
        self.m, self.allow_no_device, self.scale = mapping, allow_no_device, scale
        self.stick = StickCommand(mapping)
        self.keys_of = mapping.buttons_for_keys()
        self.axes: dict[int, float] = {}
        self.buttons: set[int] = set()
        self.unplugged = False
        self.frame = None

    def __enter__(self):
        self.pg = pg = display_pygame()
        pg.font.init()
        self.joystick = open_joystick(pg, self.allow_no_device)
        self.name = self.joystick.get_name() if self.joystick is not None else "(none)"
        self.screen = pg.display.set_mode((64 * self.scale, 64 * self.scale + 60))
        pg.display.set_caption(f"avoid fly: {self.name}")
        self.font = pg.font.Font(None, 22)
        return self

    def __exit__(self, *exc):
        self.pg.display.quit()

    def read(self) -> set[str]:
        """The events since the last tick taken into the stick's state; the keyboard keys pressed."""
        pg, keys = self.pg, set()
        for e in pg.event.get():
            if e.type == pg.JOYAXISMOTION:
                self.axes[e.axis] = float(e.value)
            elif e.type == pg.JOYBUTTONDOWN:
                self.buttons.add(e.button)
                if e.button in self.keys_of:  # a button that stands for a keyboard key (r, q)
                    keys.add(self.keys_of[e.button])
            elif e.type == pg.JOYBUTTONUP:
                self.buttons.discard(e.button)
            elif e.type == pg.JOYDEVICEREMOVED:
                self.unplugged = True
            elif e.type == pg.KEYDOWN and e.unicode:
                keys.add(e.unicode.lower())
            elif e.type == pg.QUIT:
                keys.add("q")
        return keys

    def command_now(self, keys, now_s: float) -> int:
        return self.stick(self.axes.get(self.m.axis, 0.0))

    def takeover_held(self) -> bool:
        """Whether the person holds the takeover control now (the person flies while it is held)."""
        if self.m.takeover_button is not None:
            return self.m.takeover_button in self.buttons
        return self.axes.get(self.m.takeover_axis, -1.0) > self.m.takeover_above

    def pressed(self, keys, key: str) -> bool:
        return key in keys or (key == "q" and self.unplugged)  # unplugged: the flight ends, its file written

    def draw(self, frame_rgb, pose, status: str, t_s: float = 0.0) -> None:
        pg = self.pg
        if frame_rgb is not None:
            self.frame = np.asarray(frame_rgb)
        self.screen.fill((20, 20, 20))
        if self.frame is not None:
            image = pg.surfarray.make_surface(np.ascontiguousarray(self.frame.swapaxes(0, 1)))
            self.screen.blit(pg.transform.scale(image, (64 * self.scale, 64 * self.scale)), (0, 0))
        lines = [*status.split("  ["), HOLD_HINT if "network" in status or "YOU" in status else ""]
        for i, line in enumerate(lines[:3]):
            text = self.font.render(line.strip("[] "), True, (240, 240, 240))
            self.screen.blit(text, (6, 64 * self.scale + 4 + 18 * i))
        pg.display.flip()

    def message(self, text: str) -> None:
        named = ", ".join(f"button {b} = {key}" for b, key in sorted(self.keys_of.items()))
        self.draw(None, None, f"{text}  [{named}" if named else text)


def calibrate(
    out: str | Path, log=print, step_s: float = 30.0, allow_no_device: bool = False, optional_s: float = 8.0
) -> GamepadMapping:
    """``avoid fly --calibrate``: names the devices, then asks for the stick pushed fully left, let go,
    the takeover control held, and (each skipped after ``optional_s`` seconds without a press) the
    buttons for the keyboard's r and q, showing the axes and buttons as they move; writes the mapping
    to ``out`` and returns it. Each other step waits up to ``step_s`` seconds for the events that
    answer it."""
    pg = display_pygame()
    try:
        stick = open_joystick(pg, allow_no_device, "avoid fly --calibrate")
        for i in range(pg.joystick.get_count()):
            j = pg.joystick.Joystick(i)
            log(f"device {i}: {j.get_name()} ({j.get_numaxes()} axes, {j.get_numbuttons()} buttons)")
        rest = {i: stick.get_axis(i) for i in range(stick.get_numaxes())} if stick is not None else {}
        watch = _Watch(pg, rest, log, step_s)
        log("1/5: push the steering stick fully LEFT and hold it")
        axis, value = watch.until(lambda e: e.type == pg.JOYAXISMOTION and abs(e.value - rest.get(e.axis, 0.0)) > 0.6)
        log(f"    axis {axis} (left gives {value:+.2f})")
        log("2/5: let go of the stick")
        watch.until(lambda e: e.type == pg.JOYAXISMOTION and e.axis == axis and abs(e.value) < 0.3)
        log("3/5: press and HOLD the takeover button or trigger (the person flies while it is held)")
        took = watch.until(
            lambda e: (
                e.type == pg.JOYBUTTONDOWN
                or (e.type == pg.JOYAXISMOTION and e.axis != axis and abs(e.value - rest.get(e.axis, 0.0)) > 0.6)
            )
        )
        kind = watch.kind
        keys = _key_buttons(watch, pg, {took[0]} if kind == "button" else set(), optional_s)
    finally:
        pg.display.quit()
    noise = max((abs(v) for v in rest.values()), default=0.0)
    m = GamepadMapping(
        device=stick.get_name() if stick is not None else "",
        axis=axis,
        invert=value > 0,
        dead_zone=round(min(0.45, max(0.2, 2 * noise)), 3),
    )
    m.restart_button, m.quit_button = keys
    if kind == "button":
        m.takeover_button = took[0]
    else:  # an analog trigger: held past the middle of its rest and its pressed value
        m.takeover_button, m.takeover_axis = None, took[0]
        m.takeover_above = round((rest.get(took[0], -1.0) + took[1]) / 2, 3)
    write_text(Path(out).expanduser(), mapping_text(m.check(out)))
    log(
        f"wrote {out}: axis {m.axis}{' (inverted)' if m.invert else ''}, dead zone {m.dead_zone}, takeover "
        + (
            f"button {m.takeover_button}"
            if m.takeover_button is not None
            else f"axis {m.takeover_axis} > {m.takeover_above}"
        )
        + "".join(f", {name} button {b}" for name, b in zip(("restart", "quit"), keys) if b is not None)
    )
    return m


def _key_buttons(watch: _Watch, pg, taken: set, wait_s: float) -> tuple[int | None, int | None]:
    """Calibration's optional steps: the buttons for the keyboard's r (restart after a crash) and q
    (save and quit), each a button not yet taken, or None where none was pressed in ``wait_s``."""
    found = []
    for step, what in ((4, "restarts after a crash (the keyboard's r)"), (5, "saves and quits (the keyboard's q)")):
        watch.log(f"{step}/5: press the button that {what}, or wait {wait_s:.0f} s to keep the keyboard's")
        pressed = watch.until(lambda e, t=frozenset(taken): e.type == pg.JOYBUTTONDOWN and e.button not in t, wait_s)
        found.append(pressed[0] if pressed is not None else None)
        taken = taken | {found[-1]}
        watch.log(f"    button {found[-1]}" if found[-1] is not None else "    none: the keyboard's key")
    return found[0], found[1]


class _Watch:
    """The calibration's event loop: events read until one answers the step, the axes and buttons
    shown as they move (at most four times a second)."""

    def __init__(self, pg, rest: dict, log, step_s: float):
        self.pg, self.axes, self.buttons, self.log, self.step_s = pg, dict(rest), set(), log, step_s
        self.kind, self.shown, self.pending = "", 0.0, []

    def until(self, answers, wait_s: float | None = None) -> tuple | None:
        """The answer (a button and 1.0, or an axis and its value); with ``wait_s`` (an optional
        step) None once that long passed without one, else an error after ``step_s``."""
        deadline = time.monotonic() + (self.step_s if wait_s is None else wait_s)
        while time.monotonic() < deadline:
            self.pending += self.pg.event.get()
            while self.pending:  # the events after the answer wait for the next step
                e = self.pending.pop(0)
                if e.type == self.pg.JOYDEVICEREMOVED:
                    raise AvoidError("avoid fly --calibrate: the device was unplugged; plug it in and start again")
                if e.type == self.pg.JOYAXISMOTION:
                    self.axes[e.axis] = e.value
                elif e.type == self.pg.JOYBUTTONDOWN:
                    self.buttons.add(e.button)
                elif e.type == self.pg.JOYBUTTONUP:
                    self.buttons.discard(e.button)
                if answers(e):
                    self.kind = "button" if e.type == self.pg.JOYBUTTONDOWN else "axis"
                    return (e.button, 1.0) if self.kind == "button" else (e.axis, float(e.value))
            if time.monotonic() - self.shown > 0.25:
                self.shown = time.monotonic()
                axes = " ".join(f"{i}:{v:+.2f}" for i, v in sorted(self.axes.items()))
                self.log(f"    axes {axes or '-'} | buttons held {sorted(self.buttons) or '-'}")
            time.sleep(0.02)
        if wait_s is not None:
            return None
        raise AvoidError(
            f"avoid fly --calibrate: nothing moved in {self.step_s:.0f} s; check the device and start again"
        )
