"""Property-based fuzzing of every loader of user input (hypothesis).

Random and mutated world files, keystroke files, config files and ``--set`` overrides go to
the loaders. Every input must either load, and then be physically sane (the checks below
recompute what the loader promises), or be refused with an ``AvoidError`` whose message is
one line naming the file (or the ``--set`` item). No input may raise anything else, run past
a time limit, or write a file.

``make test`` runs a bounded, derandomised number of inputs (hypothesis profile ``ci``);
``make fuzz`` runs many more from a fresh seed (profile ``fuzz``). Both print, per loader,
how many inputs were tried, loaded and refused, and how many failed (tests/conftest.py).
"""

from __future__ import annotations

import copy
import math
import os
import signal
import tempfile
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml
from conftest import FUZZ_STATS, REPO
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from avoidcli.config import Config, dump_config, load_config
from avoidcli.errors import AvoidError
from avoidcli.formats.keys import load_keys, parse_keys
from avoidcli.formats.world import START_CLEARANCE_M, load_world

WORLD_TEXT = (REPO / "worlds" / "canonical_000.yaml").read_text()
KEYS_TEXT = (REPO / "examples" / "keys" / "train_arena_000.keys").read_text()
CONFIG_TEXT = (REPO / "configs" / "quick.yaml").read_text()
TIME_LIMIT_S = 10  # per input; the slowest legitimate load here takes milliseconds

pytestmark = pytest.mark.fuzz
fuzz_settings = settings(suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# ----------------------------------------------------------------- the property
@contextmanager
def time_limit(seconds: int):
    def expired(signum, frame):
        raise TimeoutError(f"an input took more than {seconds} s to load")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def files_under(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@contextmanager
def counted(target: str):
    """One input to ``target``, counted in FUZZ_STATS: tried, and failed if the block raises."""
    stats = FUZZ_STATS.setdefault(target, {"tried": 0, "loaded": 0, "refused": 0, "failed": 0})
    stats["tried"] += 1
    try:
        yield stats
    except BaseException:
        stats["failed"] += 1
        raise


def check_loader(target: str, load, name_in_message: str, sane, folder: Path):
    """Run ``load()``: it must return something ``sane`` accepts or raise a one-line AvoidError
    naming ``name_in_message``; nothing else, nothing written under ``folder``."""
    with counted(target) as stats:
        before = files_under(folder)
        with time_limit(TIME_LIMIT_S):
            try:
                obj = load()
            except AvoidError as e:
                msg = str(e)
                assert "\n" not in msg and msg.strip(), f"the error is not one line: {msg!r}"
                assert name_in_message in msg, f"the error does not name {name_in_message!r}: {msg!r}"
                assert len(msg) < 600, f"the error is too long to read: {msg!r}"
                stats["refused"] += 1
            else:
                sane(obj)
                stats["loaded"] += 1
        assert files_under(folder) == before, "loading wrote files"


# --------------------------------------------------------------- the mutations
weird_values = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.integers(-(2**80), 2**80),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.lists(st.one_of(st.integers(-3, 3), st.floats(-2, 2)), max_size=4),
    st.dictionaries(st.text(max_size=6), st.integers(-3, 3), max_size=2),
    st.sampled_from(["", "-1", "1e400", "nan", "[", "~", "yes", "cylinder", "box", "train", "test", "../x"]),
)


def leaf_paths(node, prefix=()):
    """Every path into nested dicts and lists, inner nodes included."""
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += leaf_paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += leaf_paths(v, prefix + (i,))
    return out


def _parent(doc, path):
    for p in path[:-1]:
        doc = doc[p]
    return doc


@st.composite
def mutated_document(draw, doc):
    """``doc`` with 1-4 structural mutations: delete, replace with a weird value, scale a
    number (negative, zero, huge, tiny), rename a key (a typo), add an unknown key."""
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 4))):
        paths = leaf_paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, key = _parent(doc, path), path[-1]
        op = draw(st.sampled_from(["delete", "replace", "scale", "rename", "add"]))
        if op == "delete":
            del parent[key]
        elif op == "replace":
            parent[key] = draw(weird_values)
        elif op == "scale" and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            parent[key] = parent[key] * draw(st.sampled_from([-1, 0, 1e-9, 1e9, -1e9, 0.5, 2, 1e300]))
        elif op == "rename" and isinstance(parent, dict):
            parent[str(key) + draw(st.sampled_from(["_", "s", "x"]))] = parent.pop(key)
        elif op == "add" and isinstance(parent[key], dict):
            parent[key][draw(st.text(min_size=1, max_size=8))] = draw(weird_values)
    return doc


@st.composite
def mutated_text(draw, text):
    """``text`` with 1-3 edits at the character or line level, or, now and then, random text or bytes."""
    kind = draw(st.sampled_from(["edit"] * 8 + ["random_text", "random_bytes"]))
    if kind == "random_text":
        return draw(st.text(max_size=300))
    if kind == "random_bytes":
        return draw(st.binary(max_size=300))
    for _ in range(draw(st.integers(1, 3))):
        lines = text.splitlines(keepends=True) or [""]
        op = draw(
            st.sampled_from(
                [
                    "truncate",
                    "delete",
                    "insert",
                    "dup_line",
                    "drop_line",
                    "swap_lines",
                    "replace_token",
                    "huge_number",
                    "deep_nesting",
                ]
            )
        )
        i = draw(st.integers(0, max(len(text) - 1, 0)))
        if op == "huge_number":  # past Python's 4300-digit int() limit, or just past avoid's own 100
            text = (
                text[:i]
                + draw(st.sampled_from(["9", "1", "-1", "0."]))
                + "7" * draw(st.sampled_from([101, 4301, 5000]))
                + text[i:]
            )
        elif op == "deep_nesting":  # flow brackets, or block items, deeper than PyYAML's recursion
            n = draw(st.sampled_from([33, 500, 5000]))
            nest = draw(st.sampled_from(["[" * n + "]" * n, "{a: " * n + "1" + "}" * n, "\n" + "- " * n + "1\n"]))
            text = text[:i] + nest + text[i:]
        elif op == "truncate":
            text = text[:i]
        elif op == "delete":
            text = text[:i] + text[i + draw(st.integers(1, 20)) :]
        elif op == "insert":
            text = text[:i] + draw(st.text(max_size=10)) + text[i:]
        else:
            j, k = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
            if op == "dup_line":
                lines.insert(j, lines[j])
            elif op == "drop_line":
                del lines[j]
            elif op == "swap_lines":
                lines[j], lines[k] = lines[k], lines[j]
            else:  # a token of a line replaced by a weird one
                parts = lines[j].split(" ")
                parts[draw(st.integers(0, len(parts) - 1))] = draw(
                    st.sampled_from(
                        [
                            "-1",
                            "0",
                            "nan",
                            "inf",
                            "1e308",
                            "-0.001",
                            "down",
                            "up",
                            "end",
                            "left",
                            "right",
                            "world",
                            "x",
                            "",
                        ]
                    )
                )
                lines[j] = " ".join(parts)
            text = "".join(lines)
    return text


def write_input(folder: Path, name: str, content) -> Path:
    path = folder / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8", errors="surrogatepass")
    return path


def dump_yaml(doc) -> str:
    try:
        return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)
    except (yaml.YAMLError, ValueError):
        return repr(doc)  # not representable as YAML (odd keys): its repr is a bad file too


# --------------------------------------------------------------- sanity checks
def sane_world(world) -> None:
    """What a loaded world promises: positive sizes, the goal ahead of the start inside the
    arena, the start pose clear by START_CLEARANCE_M (recomputed with the simulator's
    geometry), and a file that reloads as the same world."""
    assert world.length_m > 0 and world.width_m > 0 and world.wall_height_m > 0
    assert 0 < world.start_x_m < world.goal_x_m < world.length_m
    for o in world.obstacles:
        assert o.height_m > 0 and (o.radius_m > 0 if o.shape == "cylinder" else min(o.size_x_m, o.size_y_m) > 0)
    assert world.geometry().point_distance(world.start_x_m, world.start_y_m) >= START_CLEARANCE_M
    with tempfile.TemporaryDirectory() as d:
        again = Path(d) / f"{world.name}.yaml"
        again.write_text(world.to_yaml())
        assert load_world(again).sha256 == world.sha256


def sane_keys(rec) -> None:
    commands = rec.commands(15.0)
    assert len(commands) == math.floor(rec.end_s * 15.0 + 1e-9)
    assert set(commands.tolist()) <= {0, 1, 2}
    assert all(a[0] <= b[0] for a, b in zip(rec.events, rec.events[1:])) and all(
        t <= rec.end_s for t, _, _ in rec.events
    )
    assert (parse_keys(rec.to_text()).commands(15.0) == commands).all()  # what it writes, it reads back


def sane_config(cfg) -> None:
    assert isinstance(cfg, Config)
    for name in ("speed_mps", "control_hz", "drone_radius_m", "altitude_m"):
        assert getattr(cfg.sim, name) > 0
    assert cfg.model.kind != "cnn3d" or cfg.preprocess.clip_length >= 4
    with tempfile.TemporaryDirectory() as d:
        again = Path(d) / "again.yaml"
        again.write_text(dump_config(cfg))
        assert load_config(again) == cfg


# ------------------------------------------------------------------ the tests
def check_file_loader(target: str, filename: str, content, load, sane) -> None:
    """``content`` written to ``filename`` in a fresh folder, then ``check_loader`` on ``load(path)``."""
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        path = write_input(folder, filename, content)
        check_loader(target, lambda: load(path), str(path), sane, folder)


@fuzz_settings
@given(st.one_of(mutated_document(yaml.safe_load(WORLD_TEXT)).map(dump_yaml), mutated_text(WORLD_TEXT)))
def test_world_files(content):
    check_file_loader("world files", "world.yaml", content, load_world, sane_world)


@fuzz_settings
@given(mutated_text(KEYS_TEXT))
def test_keystroke_files(content):
    check_file_loader("keystroke files", "flight.keys", content, load_keys, sane_keys)


@fuzz_settings
@given(st.one_of(mutated_document(yaml.safe_load(CONFIG_TEXT)).map(dump_yaml), mutated_text(CONFIG_TEXT)))
def test_config_files(content):
    check_file_loader("config files", "config.yaml", content, load_config, sane_config)


config_keys = [
    ".".join(map(str, p)) for p in leaf_paths(yaml.safe_load(CONFIG_TEXT)) if all(isinstance(k, str) for k in p)
]
override_values = st.one_of(
    st.sampled_from(["1", "2", "0.5", "3.0", "true", "false", "8", "[32, 32]", "[0.3, 0.6]", "cnn3d", "episode"]),
    st.sampled_from(
        [
            "-1",
            "0",
            "1e400",
            ".nan",
            "-.inf",
            "[",
            "[1, 2]",
            "{a: 1}",
            "true",
            "null",
            "''",
            "x",
            "1e-12",
            "99999999999999999999999",
            "[-1, 2]",
            "cylinder",
            "2020-01-01",
        ]
    ),
    st.text(max_size=12),
    st.integers(-(10**9), 10**9).map(str),
    st.floats(-1e6, 1e6).map(str),
)
override_keys = st.one_of(
    st.sampled_from(config_keys), st.sampled_from(config_keys).map(lambda k: k + ".x"), st.text(max_size=15)
)


@fuzz_settings
@given(
    st.lists(
        st.one_of(st.tuples(override_keys, override_values).map("=".join), st.text(max_size=15)), min_size=1, max_size=4
    )
)
def test_set_overrides(items):
    with tempfile.TemporaryDirectory() as d:
        check_loader("--set overrides", lambda: load_config(None, items), "--set", sane_config, Path(d))


@settings(fuzz_settings, max_examples=max(10, settings.default.max_examples // 6))  # a whole command per input
@given(st.lists(st.tuples(override_keys, override_values).map("=".join), min_size=1, max_size=3))
def test_set_overrides_through_the_cli(items):
    # The same inputs through the real command: exit 0, or exit 1 with one line on stderr
    from typer.testing import CliRunner

    from avoidcli.cli import app

    with counted("avoid config --set") as stats:
        args = ["config"] + [a for item in items for a in ("--set", item)]
        result = CliRunner().invoke(app, args)
        assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
        assert "Traceback" not in result.output
        if result.exit_code == 0:
            stats["loaded"] += 1
        else:
            assert result.exit_code == 1, result.output
            assert len(result.stderr.strip().splitlines()) == 1, result.stderr
            stats["refused"] += 1


def assume_refused(load, path: Path) -> None:
    """Go on only with inputs the loader refuses: one that loads would run the stage."""
    from hypothesis import assume

    try:
        load(path)
    except AvoidError:
        return
    assume(False)


def check_stage_refuses(target: str, command: list[str], path: Path, folder: Path) -> None:
    """``avoid <command>`` run in ``folder`` must exit 1 with one line naming ``path`` and write nothing."""
    from typer.testing import CliRunner

    from avoidcli.cli import app

    with counted(target) as stats:
        before = files_under(folder)
        cwd = os.getcwd()
        os.chdir(folder)  # anything a stage wrote by a relative path would land here
        try:
            result = CliRunner().invoke(app, command)
        finally:
            os.chdir(cwd)
        assert result.exit_code == 1 and "Traceback" not in result.output, result.output
        assert len(result.stderr.strip().splitlines()) == 1 and str(path) in result.stderr, result.stderr
        assert files_under(folder) == before, f"{command[0]} wrote {files_under(folder) - before}"
        stats["refused"] += 1


STAGE_COMMANDS = (
    ["gen-world"],
    ["record"],
    ["preprocess"],
    ["train"],
    ["eval"],
    ["pipeline"],
    ["fly", "--world", str(REPO / "worlds" / "canonical_000.yaml"), "--synthetic", "humanlike", "--out", "f.keys"],
)


@settings(fuzz_settings, max_examples=max(10, settings.default.max_examples // 6))  # a stage per input
@given(mutated_text(CONFIG_TEXT), st.sampled_from(STAGE_COMMANDS))
def test_refused_configs_stop_every_stage_before_it_writes(content, command):
    # A config the loader refuses, given to a stage: exit 1, one line, and not one file written
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        path = write_input(folder, "config.yaml", content)
        assume_refused(load_config, path)
        check_stage_refuses(
            "stages, bad --config",
            [*command, "--config", str(path), "--set", f"run_dir={folder / 'run'}"],
            path,
            folder,
        )


@settings(fuzz_settings, max_examples=max(10, settings.default.max_examples // 6))  # a stage per input
@given(st.sampled_from(["keys", "world"]), st.data())
def test_refused_keys_and_worlds_stop_the_stages_before_they_write(kind, data):
    # A keystroke file given to record, a world file given to record and eval: exit 1, one
    # line naming the file, and not one file written
    text, load, name = {"keys": (KEYS_TEXT, load_keys, "flight.keys"), "world": (WORLD_TEXT, load_world, "w.yaml")}[
        kind
    ]
    content = data.draw(mutated_text(text))
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        path = write_input(folder, name, content)
        assume_refused(load, path)
        command = (
            ["record", "--keys", str(path), "--worlds", str(REPO / "worlds")]
            if kind == "keys"
            else data.draw(
                st.sampled_from(
                    [
                        ["record", "--worlds", str(path)],
                        [
                            "eval",
                            "--worlds",
                            str(path),
                            "--checkpoint",
                            str(REPO / "models" / "paper_3dcnn.pt"),
                            "--no-canonical",
                        ],
                    ]
                )
            )
        )
        check_stage_refuses(
            "stages, bad keys/world", [*command, "--out", str(folder / "out"), "--no-progress"], path, folder
        )
