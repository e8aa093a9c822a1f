"""Human keystroke recordings: a plain-text, versioned format tied to one world.

Format ``avoid-keys 1``::

    avoid-keys 1
    # anything after '#' is a comment; blank lines are ignored
    world train_s0_000 sha256:5f0c...e1     # the world's name and content hash (World.sha256)
    0.000 down left                         # <time_s> <down|up> <left|right>
    0.733 up left
    1.200 down right
    1.900 up right
    30.000 end                              # the recording ends here

Format ``avoid-keys 2`` (what is written now; version 1 files still load) adds optional
lines before the events::

    pilot alice                             # who flew (goes into the manifest)
    synthetic scripted human-like pilot ... # present when no person flew: what made the file
    fingerprint sha256:9a1c... ticks 431 sim sha256:77e0...

Format ``avoid-keys 3`` (written for flights where a network flew too; 1 and 2 still load) adds
a ``checkpoint`` line and three events::

    checkpoint sha256:4be1... models/quick_dagger4.pt  # weights digest of the network that flew, its path then
    start 2.0 -1.25 12.5                    # where the flight started (x_m, y_m, heading_deg), if not the world's start
    3.133 takeover                          # the person takes control (HG-DAgger): keys fly from here
    5.400 handback                          # control goes back to the network (a key, or idle time)
    7.000 noise left 5                      # DART: left is flown for 5 ticks from here, whatever the
                                            # person holds; the person's keys stay the labels

Without a ``checkpoint`` line the person flies throughout, as in versions 1 and 2. With one, the
network flies at the start and between a ``handback`` and the next ``takeover``; ``avoid record``
recomputes its commands from the checkpoint (whose weights digest must match) and the
fingerprint proves the replay is the flight.

``fingerprint`` is ``trajectory_fingerprint`` of the flight as it was flown (its poses, as
float32, and its outcome; in version 3 with a network, also who flew each tick) and ``sim`` the
hash of the simulator parameters it was flown with (``sim_fingerprint``, the camera aside, except
where a network flew): ``avoid record`` checks both on replay and stops, naming the file, if
the world, the simulator or its parameters no longer reproduce the flight.

Times are seconds since the start of the flight, non-decreasing. At control tick
``i`` (time ``i / control_hz``) the command is the most recently pressed key that is
still held, or straight when none is; events at exactly the tick's time count as
having happened. The replayed episode ends at ``end`` (or earlier on a crash or
success). Replay is a pure function of the file and the control rate.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

import numpy as np

from avoidcli import LEFT, RIGHT, STRAIGHT
from avoidcli.config import Config, load_config, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.episode import load_episode
from avoidcli.formats.world import load_worlds
from avoidcli.util.fileio import MAX_NUMBER_DIGITS, read_text
from avoidcli.util.paths import REPO_WORLDS

KEYS_HEADER = "avoid-keys 2"  # what a person's own flight is written as (no network flew)
KEYS_HEADER_NETWORK = "avoid-keys 3"  # a flight a network flew too (takeovers, hand-backs, injected noise)
READABLE_HEADERS = ("avoid-keys 1", "avoid-keys 2", "avoid-keys 3")
COMMAND_CODES = {"left": LEFT, "right": RIGHT, "straight": STRAIGHT}
COMMAND_WORDS = {v: k for k, v in COMMAND_CODES.items()}
KEY_CODES = {"left": LEFT, "right": RIGHT}
MAX_FLIGHT_S = 24 * 3600.0  # a longer recording is a typo (and would be replayed tick by tick)
# the reset seed of every flight avoid fly flies, so of every keystroke file: record replays a file at
# it, in the same sensor draws and gusts as the person flew
FLOWN_SEED = 0


class KeysError(AvoidError):
    pass


@dataclass
class KeyRecording:
    world_name: str
    world_sha256: str
    events: list[tuple[float, str, str]]  # (time_s, 'down'|'up', 'left'|'right')
    end_s: float
    source: str = "<memory>"
    pilot: str = ""  # who flew, if known
    synthetic: str = ""  # what made the file, when no person flew it
    fingerprint: str = ""  # trajectory_fingerprint of the flight as flown ('' = not recorded)
    fingerprint_ticks: int = 0
    sim_sha256: str = ""  # sim_fingerprint of the parameters it was flown with
    checkpoint_sha256: str = ""  # weights digest of the network that flew when the person did not ('' = none)
    checkpoint_path: str = ""  # where that checkpoint was, as flown (a hint for replay; the digest decides)
    control: tuple = ()  # (time_s, 'takeover'|'handback') events, in time order
    noise: tuple = ()  # (time_s, command, ticks) injected bursts, in time order
    start: tuple | None = None  # (x_m, y_m, heading_deg) the flight started from, where not the world's start

    @property
    def version(self) -> int:
        return 3 if (self.checkpoint_sha256 or self.control or self.noise or self.start) else 2

    def schedule(self, rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per control tick: the person's command (``commands``), whether the person is in control
        (with no checkpoint, always), and the injected command (-1 where none)."""
        commands = self.commands(rate_hz)
        n = len(commands)
        person = np.full(n, not self.checkpoint_sha256, dtype=bool)
        injected = np.full(n, -1, dtype=np.int64)
        for t, kind in self.control:  # an event acts from the first tick at or after its time
            person[event_tick(t, rate_hz) :] = kind == "takeover"
        for t, command, length in self.noise:
            start = event_tick(t, rate_hz)
            injected[start : start + length] = command
        return commands, person, injected

    def commands(self, rate_hz: float) -> np.ndarray:
        """One command per control tick, from t=0 up to (not including) the end time."""
        n = int(math.floor(self.end_s * rate_hz + 1e-9))
        out = np.full(n, STRAIGHT, dtype=np.uint8)
        held: list[str] = []  # keys held, most recent last
        j = 0
        for i in range(n):
            t = i / rate_hz
            while j < len(self.events) and self.events[j][0] <= t + 1e-9:
                _, kind, key = self.events[j]
                if key in held:
                    held.remove(key)
                if kind == "down":
                    held.append(key)
                j += 1
            out[i] = KEY_CODES[held[-1]] if held else STRAIGHT
        return out

    def to_text(self, comment: str = "") -> str:
        lines = [KEYS_HEADER_NETWORK if self.version == 3 else KEYS_HEADER]
        for c in comment.splitlines():
            lines.append(f"# {c}")
        lines.append(f"world {self.world_name} sha256:{self.world_sha256}")
        if self.pilot:
            lines.append(f"pilot {self.pilot}")
        if self.synthetic:
            lines.append(f"synthetic {self.synthetic}")
        if self.checkpoint_sha256:
            lines.append(f"checkpoint sha256:{self.checkpoint_sha256} {self.checkpoint_path}".rstrip())
        if self.start is not None:
            lines.append("start " + " ".join(repr(float(v)) for v in self.start))
        if self.fingerprint:
            lines.append(
                f"fingerprint sha256:{self.fingerprint} ticks {self.fingerprint_ticks} sim sha256:{self.sim_sha256}"
            )
        timed = (
            [(t, 0, f"{kind} {key}") for t, kind, key in self.events]
            + [(t, 1, kind) for t, kind in self.control]
            + [(t, 2, f"noise {COMMAND_WORDS[c]} {n}") for t, c, n in self.noise]
        )
        lines += [f"{t:.3f} {text}" for t, _, text in sorted(timed, key=lambda e: (e[0], e[1]))]
        lines.append(f"{self.end_s:.3f} end")
        return "\n".join(lines) + "\n"


def event_tick(t: float, rate_hz: float) -> int:
    """The first control tick at or after time ``t`` (writers floor times to the millisecond, at or
    just before their tick; ``commands`` counts an event at ``i / rate_hz + 1e-9`` as happened)."""
    return max(0, int(math.ceil(t * rate_hz - 1e-6)))


def _clip(text: str, n: int = 60) -> str:
    """A file's text shown in a one-line error, cut to ``n`` characters."""
    return text if len(text) <= n else text[:n] + "..."


def parse_keys(text: str, source: str = "<text>") -> KeyRecording:
    """A keystroke file's text as a ``KeyRecording``; every line checked (an error names the line)."""
    lines = text.splitlines()
    body = [(n, ln.split("#", 1)[0].strip()) for n, ln in enumerate(lines, 1)]
    body = [(n, ln) for n, ln in body if ln]
    if not body or body[0][1] not in READABLE_HEADERS:
        line = body[0][0] if body else 1
        raise KeysError(
            f"{source}: line {line}: expected the header '{KEYS_HEADER}' (or '{READABLE_HEADERS[0]}') as the first line"
        )
    parser = _KeysParser(source, READABLE_HEADERS.index(body[0][1]) + 1)
    for n, ln in body[1:]:
        digits = max((len(d) for d in re.findall(r"\d+", ln)), default=0)
        if digits > MAX_NUMBER_DIGITS:  # int() of such a run stops with a traceback past 4300 digits
            raise KeysError(
                f"{source}: line {n}: a number of {digits:,} digits (at most {MAX_NUMBER_DIGITS} in a "
                "keystroke file): fix the value"
            )
        parts = ln.split()
        if not parser.named_line(n, parts):
            parser.timed_line(n, parts, ln)
    p, extra = parser, parser.extra
    if p.world_name is None:
        raise KeysError(f"{source}: no 'world <name> sha256:<hex>' line; add the world the keys were recorded in")
    if p.end_s is None:
        raise KeysError(f"{source}: line {len(lines)}: missing the final '<time_s> end' line; add it")
    if p.control and "checkpoint_sha256" not in extra:
        raise KeysError(
            f"{source}: takeover and handback events need a 'checkpoint sha256:<hex>' line (the network "
            "that flew); add it, or remove the events"
        )
    return KeyRecording(
        p.world_name, p.world_sha, p.events, p.end_s, source, control=tuple(p.control), noise=tuple(p.noise), **extra
    )


@dataclass
class _KeysParser:
    """What the lines of a keystroke file have said so far (``parse_keys`` feeds it line by line)."""

    source: str
    version: int
    world_name: str | None = None
    world_sha: str | None = None
    extra: dict = field(default_factory=dict)
    events: list[tuple[float, str, str]] = field(default_factory=list)
    control: list[tuple[float, str]] = field(default_factory=list)
    noise: list[tuple[float, int, int]] = field(default_factory=list)
    end_s: float | None = None
    last_t: float = 0.0

    def fail(self, n: int, what: str) -> NoReturn:
        raise KeysError(f"{self.source}: line {n}: {what}")

    def named_line(self, n: int, parts: list[str]) -> bool:
        """A line that starts with its name (world, pilot, synthetic, fingerprint, start, checkpoint)."""
        head, network = parts[0], f"in an '{KEYS_HEADER_NETWORK}' file"
        if head == "world":
            if len(parts) != 3 or not parts[2].startswith("sha256:"):
                self.fail(n, "expected 'world <name> sha256:<hex>'")
            self.world_name, self.world_sha = parts[1], parts[2][len("sha256:") :]
        elif head in ("pilot", "synthetic"):
            if len(parts) < 2:
                self.fail(n, f"expected '{head} <text>'")
            self.extra[head] = " ".join(parts[1:])
        elif head == "fingerprint":
            ok = len(parts) == 6 and parts[1].startswith("sha256:") and parts[2] == "ticks" and parts[3].isdigit()
            if not ok or parts[4] != "sim" or not parts[5].startswith("sha256:"):
                self.fail(n, "expected 'fingerprint sha256:<hex> ticks <n> sim sha256:<hex>'")
            self.extra.update(fingerprint=parts[1][7:], fingerprint_ticks=int(parts[3]), sim_sha256=parts[5][7:])
        elif head == "start":
            try:
                start = tuple(float(v) for v in parts[1:])
            except ValueError:
                start = ()
            if self.version < 3 or len(start) != 3 or not all(math.isfinite(v) for v in start):
                self.fail(n, f"expected 'start <x_m> <y_m> <heading_deg>' {network}")
            self.extra["start"] = start
        elif head == "checkpoint":
            ok = len(parts) in (2, 3) and parts[1].startswith("sha256:") and len(parts[1]) == 71
            if self.version < 3 or not ok:
                self.fail(n, f"expected 'checkpoint sha256:<64 hex> [path]' {network}")
            self.extra.update(checkpoint_sha256=parts[1][7:], checkpoint_path=parts[2] if len(parts) == 3 else "")
        else:
            return False
        return True

    def timed_line(self, n: int, parts: list[str], ln: str) -> None:
        """A line that starts with its time: a key down or up, an event (takeover, handback, noise), the end."""
        if self.end_s is not None:
            self.fail(n, "nothing may follow the 'end' line; remove it")
        try:
            t = float(parts[0])
        except ValueError:
            self.fail(n, f"expected '<time_s> down|up left|right' or '<time_s> end', got {_clip(ln)!r}")
        if not math.isfinite(t) or t < self.last_t:
            self.fail(n, f"time {_clip(parts[0])} goes backwards or is not finite; times must be non-decreasing")
        if t > MAX_FLIGHT_S:
            self.fail(n, f"time {_clip(parts[0])} s is past {MAX_FLIGHT_S:.0f} s (a day); fix the time")
        self.last_t = t
        if parts[1:] == ["end"]:
            self.end_s = t
        elif parts[1] in ("takeover", "handback", "noise"):
            self.event(n, t, parts, ln)
        elif len(parts) != 3 or parts[1] not in ("down", "up") or parts[2] not in KEY_CODES:
            self.fail(n, f"expected '<time_s> down|up left|right', got {_clip(ln)!r}")
        else:
            self.events.append((t, parts[1], parts[2]))

    def event(self, n: int, t: float, parts: list[str], ln: str) -> None:
        if self.version < 3:
            self.fail(n, f"'{parts[1]}' events need the header '{KEYS_HEADER_NETWORK}'")
        if parts[1] == "noise":
            if len(parts) != 4 or parts[2] not in COMMAND_CODES or not parts[3].isdigit() or int(parts[3]) < 1:
                self.fail(n, f"expected '<time_s> noise left|right|straight <ticks >= 1>', got {_clip(ln)!r}")
            self.noise.append((t, COMMAND_CODES[parts[2]], int(parts[3])))
        elif len(parts) != 2:
            self.fail(n, f"expected '<time_s> {parts[1]}', got {_clip(ln)!r}")
        else:
            self.control.append((t, parts[1]))


def trajectory_fingerprint(poses: np.ndarray, outcome: str, controller: np.ndarray | None = None) -> str:
    """SHA-256 over a flight's poses (N, 3: x_m, y_m, heading_rad; as float32, as episode files
    store them) and its outcome: equal fingerprints, the same flight. Where a network flew too
    (version 3), also over who flew each tick (``controller``, uint8: 0 the person, 1 the network),
    so that an edited takeover or hand-back is caught even where it left the path unchanged."""
    h = hashlib.sha256(np.ascontiguousarray(np.asarray(poses, np.float32).reshape(-1, 3)).tobytes())
    h.update(outcome.encode())
    if controller is not None:
        h.update(b"controller")
        h.update(np.ascontiguousarray(np.asarray(controller, np.uint8)).tobytes())
    return h.hexdigest()


# The sim fields that change the pictures only: the camera, its sensor model and the fog
PICTURE_FIELDS = ("camera", "sensor", "fog_visibility_m", "fog_grey")


def sim_fingerprint(sim, with_camera: bool = False) -> str:
    """SHA-256 of the simulator parameters that shape a flight: the ``sim`` section without
    what changes the pictures only (``PICTURE_FIELDS``: never a person's trajectory, which the
    replay flies from the keys; latency does shape it); ``with_camera`` for flights a network
    flew too, whose commands depend on the pictures."""
    params = {k: v for k, v in to_dict(sim).items() if with_camera or k not in PICTURE_FIELDS}
    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()


def expand_keys_sources(sources: list[str]) -> list[str]:
    """Keystroke files, with every folder replaced by the ``*.keys`` files in it (sorted)."""
    out = []
    for src in sources:
        p = Path(src)
        if p.is_dir():
            found = sorted(str(f) for f in p.glob("*.keys"))
            if not found:
                raise KeysError(f"{p}: holds no *.keys files; pass keystroke files or a folder of them to --keys")
            out += found
        else:
            out.append(str(p))
    return out


def load_keys(path: str | Path) -> KeyRecording:
    path = Path(path)
    if not path.is_file():
        raise KeysError(f"{path}: keystroke file not found; pass an existing file to --keys")
    return parse_keys(read_text(path, "keystroke file"), str(path))


def keys_from_commands(commands: np.ndarray, rate_hz: float, world_name: str, world_sha256: str) -> KeyRecording:
    """The keystrokes that replay exactly as ``commands`` (press at a command's first tick,
    release when it changes). Used to turn a flight into an editable keystroke file."""
    events: list[tuple[float, str, str]] = []
    names = {LEFT: "left", RIGHT: "right"}
    held = None
    for i, c in enumerate(commands):
        t = math.floor(i / rate_hz * 1000) / 1000  # at or just before the tick, never after
        want = names.get(int(c))
        if want != held:
            if held is not None:
                events.append((t, "up", held))
            if want is not None:
                events.append((t, "down", want))
            held = want
    end = math.ceil(len(commands) / rate_hz * 1000) / 1000
    return KeyRecording(world_name, world_sha256, events, end)


def keys_from_episode(episode: Path, worlds: Path | None = None) -> tuple[KeyRecording, str]:
    """A recorded flight's commands as an editable keystroke recording, and the note its file starts with
    (`avoid keys-from-episode`). The recording carries the flight's fingerprint when a replay would fly the
    same flight: the episode started at its world's start pose (the world is looked up by name and content
    hash in ``worlds``, then in the repository's worlds/)."""
    episode = Path(episode)
    if not episode.is_file():
        raise AvoidError(f"{episode}: episode file not found; pass a file from an 'avoid record' output folder")
    ep = load_episode(episode)
    meta = ep["meta"]
    cfg = load_config(episode.parent / "config.yaml") if (episode.parent / "config.yaml").is_file() else Config()
    rec = keys_from_commands(ep["actions"], cfg.sim.control_hz, meta["world"], meta["world_sha256"])
    p = ep["poses"][0] if len(ep["poses"]) else None
    note = (
        f"Made by 'avoid keys-from-episode {episode}': the commands flown in that episode ({meta['pilot']} pilot,\n"
        f"outcome {meta['outcome']}), as key presses. Replay starts at the world's start pose"
    )
    if p is not None:
        note += f";\nthe episode started at x={p[0]:.3f} y={p[1]:.3f} heading={float(np.degrees(p[2])):.3f} deg."
    world = None
    for src in ([Path(worlds)] if worlds else []) + [REPO_WORLDS]:
        if src.is_dir():
            world = next(
                (w for w in load_worlds(src) if w.name == meta["world"] and w.sha256 == meta["world_sha256"]), None
            )
            if world:
                break
    start = (
        np.array([world.start_x_m, world.start_y_m, np.radians(world.start_heading_deg)], np.float32) if world else None
    )
    # the fingerprint only when a replay flies the same flight: from the world's start pose, as the episode did
    if p is not None and start is not None and np.array_equal(np.asarray(p, np.float32), start):
        rec.fingerprint = trajectory_fingerprint(ep["poses"], meta["outcome"])
        rec.fingerprint_ticks = len(ep["poses"])
        rec.sim_sha256 = sim_fingerprint(cfg.sim)
        note += "\nIts fingerprint is that flight's: 'avoid record' checks that the replay reproduces it."
    else:
        note += "\nNo fingerprint: " + (
            "the world was not found (pass --worlds)"
            if start is None
            else "the episode did not start at the world's start pose, so a replay flies another flight"
        )
    return rec, note
