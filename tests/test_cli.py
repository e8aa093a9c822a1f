import pytest
from conftest import REPO, set_args
from typer.testing import CliRunner

from avoidcli.cli import app
from tools.__main__ import app as tools_app

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def one_line_error(result, *fragments):
    assert result.exit_code == 1, (result.output, result.exception)
    err = result.stderr.strip() if result.stderr else result.output.strip()
    assert "Traceback" not in result.output
    assert len(err.splitlines()) == 1, err
    for f in fragments:
        assert f in err, err
    return err


def test_help_lists_the_stages():
    r = invoke("--help")
    assert r.exit_code == 0
    for cmd in ("gen-world", "record", "preprocess"):
        assert cmd in r.output


@pytest.mark.parametrize("cmd", ["gen-world", "record", "preprocess", "config", "keys-from-episode"])
def test_each_command_help_shows_examples(cmd):
    r = invoke(cmd, "--help")
    assert r.exit_code == 0 and "Example" in r.output and "avoid " + cmd in r.output


TINY = [
    "run_dir={run}",
    "gen_world.train_count=1",
    "gen_world.test_count=1",
    "gen_world.train.length_m=20",
    "gen_world.test.length_m=30",
    "sim.camera.width=32",
    "sim.camera.height=32",
    "record.episodes=2",
]


def test_stages_chain_through_files(tmp_path):
    s = set_args([t.format(run=tmp_path / "run") for t in TINY])
    assert invoke("gen-world", *s, "--no-progress").exit_code == 0
    r = invoke("record", *s, "--no-progress", "--workers", "2")
    assert r.exit_code == 0, r.output
    r = invoke("preprocess", *s, "--no-progress")
    assert r.exit_code == 0, r.output
    assert "train" in r.output and "straight" in r.output
    assert (tmp_path / "run" / "clips" / "meta.json").is_file()


def test_unknown_config_key(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("record:\n  epsiodes: 3\n")
    one_line_error(invoke("record", "--config", cfg), str(cfg), "record.epsiodes", "did you mean 'record.episodes'")


def test_missing_input_folder(tmp_path):
    one_line_error(
        invoke("record", "--worlds", tmp_path / "nope", "--out", tmp_path / "d"),
        str(tmp_path / "nope"),
        "avoid gen-world",
    )
    one_line_error(
        invoke("preprocess", "--demos", tmp_path / "nope", "--out", tmp_path / "c"),
        str(tmp_path / "nope"),
        "avoid record",
    )


def test_malformed_world_file(tmp_path):
    wdir = tmp_path / "worlds"
    wdir.mkdir()
    text = (REPO / "worlds" / "train_arena_000.yaml").read_text()
    (wdir / "bad.yaml").write_text(text.replace("radius_m:", "radius_m: -", 1).replace("- ", "", 0))
    (wdir / "bad.yaml").write_text(text.replace("goal_x_m:", "goal_xm:"))
    one_line_error(invoke("record", "--worlds", wdir, "--out", tmp_path / "d"), "bad.yaml", "goal_x_m")
    (wdir / "bad.yaml").write_text("arena: [1,\n")
    one_line_error(invoke("record", "--worlds", wdir, "--out", tmp_path / "d"), "bad.yaml", "line")


def test_malformed_keystroke_file(tmp_path):
    kf = tmp_path / "k.keys"
    kf.write_text("avoid-keys 1\nworld train_arena_000 sha256:ab\n0.5 press left\n1 end\n")
    one_line_error(
        invoke("record", "--keys", kf, "--worlds", REPO / "worlds", "--out", tmp_path / "d"), "k.keys", "line 3"
    )


@pytest.mark.e2e  # a fresh interpreter per case (~7 s): make test-e2e
def test_debug_flag_shows_the_traceback(tmp_path):
    import subprocess
    import sys

    cmd = [
        sys.executable,
        "-m",
        "avoidcli.cli",
        "record",
        "--worlds",
        str(tmp_path / "nope"),
        "--out",
        str(tmp_path / "d"),
    ]
    plain = subprocess.run(cmd, capture_output=True, text=True)
    assert plain.returncode == 1 and "Traceback" not in plain.stderr and len(plain.stderr.strip().splitlines()) == 1
    debug = subprocess.run(cmd[:3] + ["--debug"] + cmd[3:], capture_output=True, text=True)
    assert debug.returncode == 1
    assert "Traceback (most recent call last)" in debug.stderr and "WorldError: " in debug.stderr
    assert "formats/world.py" in debug.stderr and "nope" in debug.stderr  # where it was raised, and its message


def test_a_failed_run_loses_nothing_already_written(tmp_path):
    s = set_args([t.format(run=tmp_path / "run") for t in TINY])
    assert invoke("gen-world", *s, "--no-progress").exit_code == 0
    assert invoke("record", *s, "--no-progress").exit_code == 0
    demos = tmp_path / "run" / "demos"
    before = {p.name: p.read_bytes() for p in demos.iterdir()}
    one_line_error(invoke("record", *s, "--set", "record.pilot=robot"), "record.pilot")
    one_line_error(
        invoke("record", *s, "--keys", tmp_path / "missing.keys", "--worlds", REPO / "worlds"), "missing.keys"
    )
    assert {p.name: p.read_bytes() for p in demos.iterdir()} == before


def _commands():
    """(app, name, command) for each command of avoid and of the docs' tools (python -m tools)."""
    import typer.main

    return [(a, n, c) for a in (app, tools_app) for n, c in sorted(typer.main.get_command(a).commands.items())]


@pytest.mark.parametrize("cli, name, command", _commands(), ids=[n for _, n, _ in _commands()])
def test_every_help_text_renders_whole(cli, name, command):
    """The help renderer (markdown) must not eat text: every word of each option's and argument's
    help, placeholders in angle or square brackets included, and of the command's docstring and
    examples, appears in the rendered --help."""
    import re

    r = runner.invoke(cli, [name, "--help"], env={"COLUMNS": "400", "TERMINAL_WIDTH": "400"})
    assert r.exit_code == 0, r.output
    shown = " ".join(re.sub(r"[│╭╮╰╯─]", " ", r.output).split())
    texts = [p.help for p in command.params if getattr(p, "help", None)]
    texts += [command.help or "", command.epilog or ""]
    for text in texts:
        for word in text.split():
            word = word.replace("`", "").strip("*")  # code spans render without their backticks
            if word and re.search(r"[<>\[\]_]", word):
                assert word in shown, f"{name} --help lost {word!r} of: {text!r}"
