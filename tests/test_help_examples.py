"""Help that works (issue 28): every example in every command's --help names input files that a fresh
clone holds after `make demo`, and the help shows flags and arguments as click does (no `<bool>` after a
flag, no `{checkpoint}` on a usage line); for `avoid` and for the docs' tools (`python -m tools`) alike."""

from __future__ import annotations

import fnmatch
import re
import shlex
import subprocess
from functools import lru_cache

import pytest
import typer.main
from conftest import REPO
from typer.testing import CliRunner

from avoidcli.cli import app
from avoidcli.config import load_config
from avoidcli.experiments.manifest import RUN_MANIFEST
from avoidcli.util import paths
from tools.__main__ import app as tools_app

runner = CliRunner()

OUTPUT_OPTIONS = {"--out", "-o", "--to", "--into", "--save", ">"}  # what an example writes need not exist yet
NOT_FILES = {"--shard"}  # K/N: a slash, but no path
FILE_SUFFIXES = (".pt", ".yaml", ".yml", ".json", ".jsonl", ".keys", ".npz", ".onnx", ".md")
# The allow-list: runs that another make target writes, not make demo (the commands that read them
# exist for those targets). An example may name one if its comment says which target: `# after make paper`.
OTHER_RUNS = {
    "runs/paper": "make paper",
    "runs/human": "make human",
    "runs/quick-kernels": "make machines",
    "runs/quick-maps": "make machines",
    "runs/suite/harder-test": "make realism",
    "runs/suite/models-test": "make suite-models",
    "runs/suite": "make suite",
}


def all_commands(command=None, path=("avoid",)):
    """(command path, click command) for the app, each command and each subcommand."""
    command = command or typer.main.get_command(app)
    yield path, command
    for name, sub in sorted(getattr(command, "commands", {}).items()):
        yield from all_commands(sub, (*path, name))


APPS = {"avoid": app, "python -m tools": tools_app}
COMMANDS = [c for name, a in APPS.items() for c in all_commands(typer.main.get_command(a), (name,))]
IDS = [" ".join(p) for p, _ in COMMANDS]


def examples_of(command) -> list[str]:
    """The example lines of a command's help text and epilog (built by commands/common.py:examples)."""
    text = f"{command.help or ''}\n{command.epilog or ''}"
    return [line.strip() for line in text.splitlines() if line.strip().startswith(tuple(f"{a} " for a in APPS))]


def looks_like_path(token: str) -> bool:
    return "/" in token or token.endswith(FILE_SUFFIXES)


def named_paths(command: str) -> tuple[list[str], list[str]]:
    """The paths one command (of an example's `&&` chain) reads and writes."""
    reads, writes = [], []
    tokens = shlex.split(command)
    for before, token in zip(["", *tokens], tokens):
        key, is_setting, value = token.partition("=")
        if not is_setting:
            value = token
        if before in NOT_FILES or token.startswith("-"):
            continue
        if before in OUTPUT_OPTIONS or (is_setting and key == "run_dir"):
            writes.append(value.rstrip("/"))
        elif looks_like_path(value):
            reads.append(value.rstrip("/"))
    return reads, writes


@lru_cache(maxsize=1)
def repo_files() -> tuple[str, ...]:
    """What a clone holds: tracked files, and new ones not yet committed but not ignored (runs/ is)."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
            cwd=REPO,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git work tree: cannot tell tracked files from generated ones")
    return tuple(out.splitlines())


@lru_cache(maxsize=1)
def demo_run_paths() -> frozenset[str]:
    """Every path `make demo` writes (avoid pipeline on configs/demo.yaml), from the config (run_dir,
    DAgger rounds, episodes) and the stage layout's names (avoidcli/util/paths.py)."""
    cfg = load_config(REPO / "configs" / "demo.yaml")
    run = str(cfg.run_dir)
    variants = {"bc": cfg.record.episodes, "noise": cfg.record.episodes}  # avoidcli/experiments/pipeline.py
    if cfg.pipeline.dagger:
        variants |= {f"dagger{r}": cfg.dagger.episodes for r in range(1, cfg.dagger.rounds + 1)}
    stage_files = {
        paths.DEMOS_DIR: [paths.MANIFEST],
        paths.CLIPS_DIR: [paths.CLIP_FRAMES, paths.CLIP_INDEX, paths.CLIP_META],
        paths.TRAIN_DIR: [paths.CHECKPOINT, paths.METRICS, paths.CURVES, paths.MANIFEST],
        paths.EVAL_DIR: [paths.SUMMARY, paths.RESULTS, paths.TRAJECTORIES, paths.TRAJECTORIES_PNG],
    }
    top = [paths.WORLDS_DIR, paths.BASELINES_DIR, paths.REPORT_JSON, paths.REPORT_MD, paths.RESOLVED_CONFIG]
    written = {run, *(f"{run}/{name}" for name in [*top, RUN_MANIFEST])}
    for variant, episodes in variants.items():
        written.add(f"{run}/{variant}")
        for stage, files in stage_files.items():
            written.add(f"{run}/{variant}/{stage}")
            written |= {f"{run}/{variant}/{stage}/{name}" for name in [*files, paths.RESOLVED_CONFIG]}
        written |= {f"{run}/{variant}/{paths.DEMOS_DIR}/{paths.episode_file(i)}" for i in range(episodes)}
        crashes = f"{run}/{variant}/{paths.EVAL_DIR}/{paths.CRASHES}"  # written by every eval, crashes or none
        written |= {crashes, crashes.rsplit("/", 1)[0]}
    return frozenset(written)


def under(path: str, folder: str) -> bool:
    return path == folder or path.startswith(folder + "/")


def in_clone(path: str) -> bool:
    """A tracked file or folder (a glob: one file or more)."""
    files = repo_files()
    if any(c in path for c in "*?["):
        return bool(fnmatch.filter(files, path))
    return any(under(f, path) for f in files)


def missing(examples: list[str]) -> list[tuple[str, str]]:
    """(example, path) for each input path that neither a clone after make demo holds nor an earlier
    example (the help reads top to bottom: `--out my.keys`, then `--keys my.keys`) wrote."""
    run, demo_run = str(load_config(REPO / "configs" / "quick.yaml").run_dir), demo_run_paths()
    gone, written = [], []
    for example in examples:
        code, _, comment = example.partition(" #")  # the comment is prose, not searched for paths
        for command in code.split("&&"):
            reads, writes = named_paths(command)
            for path in reads:
                other_run = next((t for r, t in OTHER_RUNS.items() if under(path, r)), None)
                if any(under(path, w) for w in written) or (other_run and other_run in comment):
                    continue
                if not (path in demo_run if under(path, run) else in_clone(path)):
                    gone.append((example, path))
            written += writes
    return gone


@pytest.mark.parametrize("path, command", COMMANDS, ids=IDS)
def test_examples_name_files_that_exist(path, command):
    gone = missing(examples_of(command))
    assert not gone, f"{' '.join(path)} --help: examples name files make demo does not leave: " + "; ".join(
        f"{p!r} in {e!r}" for e, p in gone
    )


def test_the_check_catches_missing_files():
    """The two mistakes issue 28 found: a keys file that does not exist, a DAgger round the quick run has not."""
    assert missing(["avoid record --keys examples/keys/train_demo.keys --worlds worlds"]) == [
        ("avoid record --keys examples/keys/train_demo.keys --worlds worlds", "examples/keys/train_demo.keys")
    ]
    assert [p for _, p in missing(["avoid ship runs/quick/dagger4/train/checkpoint.pt --to models/x.pt"])] == [
        "runs/quick/dagger4/train/checkpoint.pt"
    ]
    # what is there passes: a tracked file, a demo run's file, an earlier example's output, an allowed run
    assert not missing(
        [
            "avoid record --keys examples/keys/train_arena_000.keys --worlds worlds --out runs/h",
            "avoid ship runs/quick/dagger2/train/checkpoint.pt --to models/x.pt && avoid eval --checkpoint models/x.pt",
            "python -m tools results page --run runs/paper   # after make paper",
        ]
    )
    assert missing(["python -m tools results page --run runs/paper"])  # an allowed run needs its make target named


@pytest.mark.parametrize("path, command", COMMANDS, ids=IDS)
def test_help_shows_flags_and_arguments_as_click_does(path, command):
    r = runner.invoke(APPS[path[0]], [*path[1:], "--help"], env={"COLUMNS": "300", "TERMINAL_WIDTH": "300"})
    assert r.exit_code == 0, r.output
    assert "<bool>" not in r.output, f"{' '.join(path)} --help shows a value placeholder after a flag"
    usage = next(line for line in r.output.splitlines() if "Usage:" in line)
    assert "{" not in usage, usage
    for param in command.params:
        if param.param_type_name == "argument":
            assert re.search(rf"\b{re.escape(param.name.upper())}\b", usage), usage
