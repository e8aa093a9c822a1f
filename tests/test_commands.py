"""Every `avoid` command in each of its modes, run through the CLI (typer's CliRunner on
``avoidcli.cli.app``, in this process) on tiny inputs that the CLI itself made: the ``tiny`` fixture
runs gen-world, record, preprocess, train and eval in their plain modes once for the file.

What it guarantees, command by command and mode by mode: the command exits 0 (or 1, with one line,
where a mode must refuse), writes the files it names, and they parse; and where a mode promises the
plain mode's files (``--workers 2``, ``--shard K/N`` joined by ``avoid merge``, ``--rerun --save``,
``--video``, ``--device cpu``, a record run again after an interruption, ``train --resume``, an
exported, shipped or ensembled policy, ``--no-reuse-baselines``, ``--ray local``) it writes the same
bytes, or, where a file records where it ran, everything but that. The stages' own tests
(test_record.py, test_eval.py, ...) check their numbers through the Python API; this file checks
that the command line reaches them in every mode.

The modes that take seconds each (worker processes, an ONNX export, a second pipeline, the studies,
the ablation) are marked ``e2e`` (make test-e2e, which CI runs after make test). The ``--ray local``
modes are marked ``ray`` (make compat-ray; make test leaves them out): the first starts a local Ray
in this process, the others join it, and it is shut down after them. Not here: ``python -m tools
results`` and ``docs-check`` (the docs' upkeep, outside the package: test_results.py,
test_docs_check.py); what needs a person or a device (``fly`` at the keyboard, ``--input gamepad``,
``--calibrate``, ``dagger --person``), ``--spawn`` and ``view --serve`` (test_view.py serves one);
``ablation --search`` (make compat-ray-search); torchrun's data-parallel train (test_ddp.py); and,
for make test's time, what other files run through the API at seconds each: ``export-policy --format
torchscript`` (test_export.py), the appearance, models and data studies (test_studies.py), a crashes
folder in ``avoid view`` (test_view.py; the tiny network crashes nowhere)."""

from __future__ import annotations

import json
import re
import shutil
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import REPO
from typer.testing import CliRunner

from avoidcli.cli import app

runner = CliRunner()

# conftest.py's tiny_config and TINY_TRAIN as a config file, smaller still: one arena, two test
# corridors, two episodes, clips of 4 frames at 16x16, one epoch; everything in this process
# (workers 1), so that only a mode that asks for workers starts any; a constant learning rate (the
# cosine schedule spans a run's epochs: a run of one epoch would not be the first half of a run of
# two, and train --resume could not be checked against one); a pipeline of bc and noise
# (avoid dagger's tests fly DAgger rounds; conftest's tiny_pipeline the pipeline's); the studies at
# their smallest (one fresh world per point, one density).
TINY_YAML = """\
run_dir: {run}
gen_world:
  train_count: 1
  test_count: 2
  train: {{length_m: 20.0, width_m: 8.0}}
  test: {{length_m: 30.0, width_m: 8.0}}
sim:
  camera: {{width: 32, height: 32}}
record: {{episodes: 2, workers: 1}}
preprocess: {{clip_length: 4, image_size: [16, 16]}}
train: {{epochs: 1, batch_size: 32, eval_every: 5, threads: 1, keep_checkpoints: true, lr_schedule: constant}}
eval: {{canonical: false, batch_size: 4, workers: 1, threads: 1}}
dagger: {{rounds: 1, episodes: 2, epochs: 1}}
pipeline: {{dagger: false}}
study: {{worlds_per_point: 1, densities: [2.0]}}
"""

# Two families of one corridor each (one under a simulator setting), on both splits.
TINY_SUITE = """\
format: avoid.suite
version: 1
name: tiny
base: {length_m: 30.0, width_m: 8.0}
families:
- name: plain
  test: {seed: 11, count: 1}
  validation: {seed: 21, count: 1}
- name: late
  sim: {latency_ticks: 2}
  test: {seed: 12, count: 1}
  validation: {seed: 22, count: 1}
"""


def avoid(*args, code: int = 0):
    """``avoid ARGS``; fails the test with the output and the traceback unless it exits ``code``. Its
    ``said``: the output with the console's line breaks undone (it wraps at 120 columns, long paths
    anywhere), for the lines that are prose, not tables."""
    r = runner.invoke(app, [str(a) for a in args])
    if r.exit_code != code:
        tb = ""
        if r.exc_info is not None and not isinstance(r.exception, SystemExit):
            tb = "".join(traceback.format_exception(*r.exc_info))
        pytest.fail(f"avoid {' '.join(map(str, args))}: exit {r.exit_code}, not {code}\n{r.output[-4000:]}\n{tb}")
    r.said = " ".join(r.output.split())
    return r


def sets(*overrides: str) -> list[str]:
    return [a for o in overrides for a in ("--set", o)]


def one_line_error(r, *fragments: str) -> None:
    """A refusal as avoid makes one: one line on stderr naming each fragment, no traceback."""
    err = r.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in r.output, r.output
    for f in fragments:
        assert f in err, err


def files_of(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def same_bytes(a: Path, b: Path, but: tuple[str, ...] = ()) -> None:
    """The same file names under ``a`` and ``b``, each with the same bytes (but those in ``but``)."""
    fa, fb = files_of(a), files_of(b)
    assert sorted(fa) == sorted(fb)
    assert [n for n in fa if fa[n] != fb[n] and n not in but] == []


def yaml_of(path: Path) -> dict:
    return yaml.safe_load(path.read_text())


def json_of(path: Path) -> dict:
    return json.loads(path.read_text())


def jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def table_row(output: str, *cells) -> bool:
    """Whether one of the output's tables has a row starting with these cells."""
    pattern = r"\s*│\s*".join(re.escape(str(c)) if c is not None else r"[^│]*" for c in cells)
    return re.search(r"│\s*" + pattern + r"\s*│", output) is not None


def rrd_entities(path: Path) -> set[str]:
    """The entity paths of a Rerun recording, read back with Rerun's own reader."""
    from rerun.chunk import RrdReader

    return {chunk.entity_path for chunk in RrdReader(path).stream()}


def same_weights(a: Path, b: Path) -> bool:
    import torch

    wa, wb = (torch.load(p, weights_only=False, map_location="cpu")["model_state"] for p in (a, b))
    return sorted(wa) == sorted(wb) and all(torch.equal(wa[k], wb[k]) for k in wa)


@dataclass
class Tiny:
    """The tiny run the CLI made: its config file, its folders, and what each stage printed."""

    root: Path
    cfg: Path
    run: Path
    printed: dict

    worlds = property(lambda self: self.run / "worlds")
    demos = property(lambda self: self.run / "demos")
    clips = property(lambda self: self.run / "clips")
    ck = property(lambda self: self.run / "train" / "checkpoint.pt")
    eval = property(lambda self: self.run / "eval")
    arena = property(lambda self: self.run / "worlds" / "train_s0_000.yaml")

    def eval_args(self, out: Path, *more) -> list:
        """The tiny network on the tiny test corridors into ``out``, as the known bug's report runs it."""
        where = ["--checkpoint", self.ck, "--worlds", self.worlds, "--no-canonical", "--out", out]
        return ["eval", "-c", self.cfg, *where, "--no-progress", *more]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Tiny:
    """The five stages through the CLI, each in its plain mode, on the tiny config."""
    root = tmp_path_factory.mktemp("commands")
    cfg = root / "tiny.yaml"
    cfg.write_text(TINY_YAML.format(run=root / "run"))
    stages = ("gen-world", "record", "preprocess", "train", "eval")
    printed = {name: avoid(name, "-c", cfg, "--no-progress") for name in stages}
    return Tiny(root, cfg, root / "run", printed)


@pytest.fixture(scope="module")
def pipe(tiny) -> Path:
    """``avoid pipeline`` on the tiny config (bc and noise): the finished run that study, suite
    --from-run and the other pipelines are checked against."""
    run = tiny.root / "pipe"
    r = avoid("pipeline", "-c", tiny.cfg, "--set", f"run_dir={run}", "--no-progress")
    assert table_row(r.output, "noise", None) and "final network: noise" in r.said
    assert "same:" in avoid("manifest", run, "--check").said  # its run-manifest.json: every file as written
    return run


@pytest.fixture(scope="module")
def suite_file(tiny) -> Path:
    path = tiny.root / "tiny_suite.yaml"
    path.write_text(TINY_SUITE)
    return path


def suite_args(tiny: Tiny, suite_file: Path, out: Path, *more, cache: Path | None = None) -> list:
    cache = ["--worlds-cache", cache or tiny.root / "suite-cache"]
    return ["suite", "-c", tiny.cfg, "--suite", suite_file, *cache, "--out", out, "--no-progress", *more]


@pytest.fixture(scope="module")
def suite_run(tiny, suite_file) -> Path:
    """``avoid suite`` of the tiny network, labelled, on the tiny suite's test seeds."""
    out = tiny.root / "suite"
    r = avoid(*suite_args(tiny, suite_file, out, "--checkpoint", tiny.ck, "--label", "net"))
    assert "suite tiny (test seeds)" in r.said and table_row(r.output, "plain", 1)
    return out


def ablation_file(tiny: Tiny, suite_file: Path, runs: Path) -> Path:
    """One lever, the tiny config as it is, scored on the tiny suite's validation seeds."""
    path = runs.parent / f"{runs.name}.yaml"
    path.write_text(
        f"format: avoid.ablation\nversion: 1\nconfig: {tiny.cfg}\nsuite: {suite_file}\nsplit: validation\n"
        f"runs_dir: {runs}\nrecord: {runs}.record.json\nbaseline: base\n"
        "levers:\n- {name: base, description: the tiny recipe, set: []}\n"
    )
    return path


def ablation_rows(runs: Path) -> list[dict]:
    """The table's rows as a lever's numbers: what does not name its folder, day or commit."""
    keep = ("name", "set", "final", "unseen", "canonical", "families", "config_sha256", "status")
    return [{k: row[k] for k in keep} for row in json_of(runs / "ablation.json")["rows"]]


@pytest.fixture(scope="module")
def ablation_run(tiny, suite_file) -> Path:
    """``avoid ablation`` running its one lever (a pipeline and its validation suite), the table written."""
    runs = tiny.root / "ablation"
    path = ablation_file(tiny, suite_file, runs)
    cache = ["--worlds-cache", tiny.root / "suite-cache"]
    r = avoid("ablation", path, "--only", "base", "--out", tiny.root / "ABLATION.md", *cache, "--no-progress")
    assert table_row(r.output, "base", "noise")
    return runs


def dagger_args(tiny: Tiny, out: Path, *more) -> list:
    start = ["--checkpoint", tiny.ck, "--demos", tiny.demos, "--worlds", tiny.worlds]
    return ["dagger", "-c", tiny.cfg, *start, "--out", out, "--no-progress", *more]


@pytest.fixture(scope="module")
def dagger_run(tiny) -> Path:
    """One scripted DAgger round from the tiny network, with its eval."""
    out = tiny.root / "dagger"
    r = avoid(*dagger_args(tiny, out))
    assert "dagger round 1" in r.said and "eval: closed loop on 2 worlds" in r.said
    return out


# ---------------------------------------------------------------- the stages in their plain modes
def test_the_five_stages_chain_through_their_files(tiny):
    worlds = ("test_s0_000", "test_s0_001", "train_s0_000")
    assert sorted(files_of(tiny.worlds)) == ["manifest.json"] + [
        f"{w}.{ext}" for w in worlds for ext in ("png", "yaml")
    ]
    assert "gen-world: 3 worlds" in tiny.printed["gen-world"].said and yaml_of(tiny.arena)["kind"] == "train"
    assert sorted(p.name for p in tiny.demos.iterdir()) == ["config.yaml", "episode_00000.npz"] + [
        "episode_00001.npz",
        "manifest.json",
    ]
    assert table_row(tiny.printed["record"].output, "scripted", 2)
    meta = json_of(tiny.clips / "meta.json")
    assert meta["clip_length"] == 4 and meta["image_size"] == [16, 16] and (tiny.clips / "frames.npy").is_file()
    assert sorted(p.name for p in tiny.ck.parent.iterdir()) == [
        "checkpoint.pt",
        "checkpoints",  # train.keep_checkpoints, for the checkpoints study
        "config.yaml",
        "curves.png",
        "manifest.json",
        "metrics.jsonl",
    ]
    assert "train: 4 steps on cpu" in tiny.printed["train"].said
    summary = json_of(tiny.eval / "summary.json")
    assert [w["name"] for w in summary["worlds"]] == ["test_s0_000", "test_s0_001"]  # eval.worlds: the run's
    assert summary["offline"]["test"]["clips"] > 0  # from the clips at <run_dir>/clips
    flights = {(r["policy"], r["world"]) for r in jsonl(tiny.eval / "results.jsonl")}
    assert flights == {(p, w) for p in ("network", "straight", "scripted") for w in ("test_s0_000", "test_s0_001")}
    assert "eval: closed loop on 2 worlds" in tiny.printed["eval"].said and table_row(
        tiny.printed["eval"].output, "network"
    )


# ---------------------------------------------------------------- gen-world
def test_gen_world_one_kind_from_a_seed_under_a_prefix_gives_the_same_files_twice(tiny, tmp_path):
    for name in ("a", "b"):
        args = ["--kind", "test", "--count", 2, "--seed", 7, "--prefix", "maps", "--out", tmp_path / name]
        assert "gen-world: 2 worlds in" in avoid("gen-world", "-c", tiny.cfg, *args).said
    names = ["manifest.json", "maps_000.png", "maps_000.yaml", "maps_001.png", "maps_001.yaml"]
    assert sorted(files_of(tmp_path / "a")) == names and yaml_of(tmp_path / "a" / "maps_001.yaml")["kind"] == "test"
    same_bytes(tmp_path / "a", tmp_path / "b")


@pytest.mark.e2e  # worker processes (~2 s): make test-e2e
# ---------------------------------------------------------------- record and merge
def test_record_with_two_workers_writes_the_episodes_of_one(tiny, tmp_path):
    r = avoid("record", "-c", tiny.cfg, "--workers", 2, "--out", tmp_path, "--no-progress")
    assert table_row(r.output, "scripted", 2, None, 2, 0, 2)  # 2 episodes, 2 recorded, 0 reused, 2 workers
    same_bytes(tiny.demos, tmp_path, but=("config.yaml",))
    a, b = yaml_of(tiny.demos / "config.yaml"), yaml_of(tmp_path / "config.yaml")
    assert (a["record"].pop("workers"), b["record"].pop("workers")) == (1, 2) and a == b  # the config it ran, else


def test_record_run_again_keeps_what_it_finished_and_records_the_rest(tiny, tmp_path):
    """An interrupted record, run again: the finished episode reused, the missing one recorded, and
    the folder as the uninterrupted run left it."""
    shutil.copytree(tiny.demos, tmp_path / "demos")
    (tmp_path / "demos" / "episode_00001.npz").unlink()
    r = avoid("record", "-c", tiny.cfg, "--out", tmp_path / "demos", "--no-progress")
    assert table_row(r.output, "scripted", 2, None, 1, 1), r.output
    same_bytes(tiny.demos, tmp_path / "demos")


def test_record_shards_merged_are_the_unsharded_record(tiny, tmp_path):
    for k in range(2):
        avoid("record", "-c", tiny.cfg, "--shard", f"{k}/2", "--out", tmp_path / f"s{k}", "--no-progress")
        assert [p.name for p in (tmp_path / f"s{k}").glob("episode_*.npz")] == [f"episode_0000{k}.npz"]
    r = avoid("merge", tmp_path / "s0", tmp_path / "s1", "--out", tmp_path / "merged")
    assert "merged 2 shards: 2 episodes" in r.said
    same_bytes(tiny.demos, tmp_path / "merged")


def test_record_with_rerun_saves_a_recording_and_the_same_episodes(tiny, tmp_path):
    rrd = tmp_path / "record.rrd"
    avoid("record", "-c", tiny.cfg, "--out", tmp_path / "demos", "--rerun", "--save", rrd, "--no-progress")
    same_bytes(tiny.demos, tmp_path / "demos")
    assert {"/episode_00000/camera", "/episode_00001/camera"} <= rrd_entities(rrd)


def test_record_with_a_network_flying_and_the_pilot_labelling(tiny, tmp_path):
    r = avoid("record", "-c", tiny.cfg, "--checkpoint", tiny.ck, "--beta", 0.5, "--out", tmp_path, "--no-progress")
    assert table_row(r.output, "network", 2)
    assert json_of(tmp_path / "manifest.json")["pilot"] == "network"
    assert yaml_of(tmp_path / "config.yaml")["record"]["beta"] == 0.5
    with np.load(tmp_path / "episode_00000.npz") as ep:
        assert len(ep["actions"]) == len(ep["labels"]) == len(ep["controller"]) > 0


def test_record_refuses_save_without_rerun_in_one_line(tiny, tmp_path):
    r = avoid("record", "-c", tiny.cfg, "--save", tmp_path / "x.rrd", "--out", tmp_path / "x", code=1)
    one_line_error(r, "add --rerun")
    assert not (tmp_path / "x").exists()


# ---------------------------------------------------------------- human flight and keystroke files
def test_fly_without_a_person_writes_files_that_record_replays(tiny, tmp_path):
    """The synthetic pilot (seeded: twice the same file; --rerun only reads what it flies), then the
    same pilot gating the network (HG-DAgger's takeovers) with DART's bursts; record replays both,
    checking each flight against the fingerprint in its file."""
    fly = ["fly", "-c", tiny.cfg, "--world", tiny.arena, "--synthetic", "humanlike", "--front-end", "none"]
    fly += ["--seed", 1]
    r = avoid(*fly, "--out", tmp_path / "a.keys")
    assert re.search(r": \d+ key events, \d+ ticks, outcome \w+", r.said), r.output
    avoid(*fly, "--out", tmp_path / "b.keys", "--rerun", "--save", tmp_path / "fly.rrd")
    assert (tmp_path / "a.keys").read_bytes() == (tmp_path / "b.keys").read_bytes()
    assert "/camera" in rrd_entities(tmp_path / "fly.rrd")
    r = avoid(*fly, "--checkpoint", tiny.ck, "--noise", 0.05, "--out", tmp_path / "gated.keys")
    assert re.search(r"\d+ takeovers, \d+ ticks in your hands, \d+ noise bursts", r.said), r.output
    for name in ("a", "gated"):
        out = tmp_path / f"replay-{name}"
        avoid("record", "-c", tiny.cfg, "--keys", tmp_path / f"{name}.keys", "--worlds", tiny.worlds, "--out", out)
        assert json_of(out / "manifest.json")["pilot"] == "keys" and (out / "episode_00000.npz").is_file()
    r = avoid("view", tmp_path / "a.keys", "--worlds", tiny.worlds, "--save", tmp_path / "keys.rrd")  # replayed
    assert "(keys, replayed: " in r.said and "/camera" in rrd_entities(tmp_path / "keys.rrd")


def test_fly_record_and_view_under_quadrotor_dynamics(tiny, tmp_path):
    """The stand-in flies the quadrotor in gusts (sim.dynamics quadrotor), record replays its file under
    the same settings, and the episode's attitude reaches the viewer's series."""
    quad = sets("sim.dynamics=quadrotor", "sim.wind.gust_std_mps=1.0")
    fly = ["fly", "-c", tiny.cfg, *quad, "--world", tiny.arena, "--synthetic", "humanlike", "--front-end", "none"]
    r = avoid(*fly, "--seed", 1, "--out", tmp_path / "q.keys", "--rerun", "--save", tmp_path / "live.rrd")
    assert re.search(r": \d+ key events, \d+ ticks, outcome \w+", r.said), r.output
    assert "/series/attitude/roll_deg" in rrd_entities(tmp_path / "live.rrd")  # the live view shows the bank
    out = tmp_path / "replay"
    avoid("record", "-c", tiny.cfg, *quad, "--keys", tmp_path / "q.keys", "--worlds", tiny.worlds, "--out", out)
    with np.load(out / "episode_00000.npz") as ep:
        assert ep["attitude"].shape == (len(ep["actions"]), 3)
    avoid("view", out / "episode_00000.npz", "--worlds", tiny.worlds, "--save", tmp_path / "q.rrd")
    assert "/series/attitude/roll_deg" in rrd_entities(tmp_path / "q.rrd")


def test_keys_from_episode_gives_a_file_that_replays_the_episode(tiny, tmp_path):
    """An episode flown from the world's start pose (no start jitter, as make example-keys records
    it) becomes a fingerprinted keystroke file, and record replays it into the same flight."""
    still = sets("record.episodes=1", "record.start_jitter_y_m=0", "record.start_jitter_heading_deg=0")
    avoid("record", "-c", tiny.cfg, *still, "--out", tmp_path / "flown", "--no-progress")
    kf = tmp_path / "flown.keys"
    r = avoid("keys-from-episode", tmp_path / "flown" / "episode_00000.npz", "--out", kf, "--worlds", tiny.worlds)
    assert "fingerprinted" in r.said and kf.read_text().startswith("avoid-keys ")
    avoid("record", "-c", tiny.cfg, "--keys", kf, "--worlds", tiny.worlds, "--out", tmp_path / "replay")
    with (
        np.load(tmp_path / "flown" / "episode_00000.npz") as a,
        np.load(tmp_path / "replay" / "episode_00000.npz") as b,
    ):
        for name in ("actions", "poses", "frames"):
            assert np.array_equal(a[name], b[name]), name


# ---------------------------------------------------------------- preprocess and train
def test_preprocess_aggregates_demos_folders(tiny, tmp_path):
    shutil.copytree(tiny.demos, tmp_path / "again")
    r = avoid("preprocess", "-c", tiny.cfg, "--demos", tiny.demos, "--demos", tmp_path / "again", "--out", tmp_path)
    meta, one = json_of(tmp_path / "meta.json"), json_of(tiny.clips / "meta.json")
    assert meta["frames"] == 2 * one["frames"] and len(meta["sources"]) == 2
    assert f"preprocess: {2 * one['frames']} frames" in r.said


def test_train_resume_then_on_cpu_give_the_weights_of_one_run(tiny, tmp_path):
    """The tiny run's epoch, then --resume to two epochs, is two epochs at once, on --device cpu
    (auto is the CPU here)."""
    shutil.copytree(tiny.ck.parent, tmp_path / "resumed")
    c = ["-c", tiny.cfg, "--set", "train.epochs=2", "--no-progress"]
    r = avoid("train", *c, "--resume", "--out", tmp_path / "resumed")
    assert "resumed from step 4 of" in r.said and "4 steps run now" in r.said
    assert jsonl(tmp_path / "resumed" / "metrics.jsonl")[0]["step"] == 4  # the first run's line, kept
    r = avoid("train", *c, "--device", "cpu", "--out", tmp_path / "whole")
    assert "train: 8 steps on cpu" in r.said and yaml_of(tmp_path / "whole" / "config.yaml")["train"]["device"] == "cpu"
    assert same_weights(tmp_path / "resumed" / "checkpoint.pt", tmp_path / "whole" / "checkpoint.pt")


# ---------------------------------------------------------------- eval
def test_eval_shards_merged_are_the_unsharded_eval(tiny, tmp_path):
    for k in range(2):
        r = avoid("eval", "-c", tiny.cfg, "--shard", f"{k}/2", "--out", tmp_path / f"e{k}", "--no-progress")
        assert f"eval shard {k}/2: 3 flights" in r.said  # its one world, three policies
    r = avoid("merge", tmp_path / "e0", tmp_path / "e1", "--out", tmp_path / "merged")
    assert "merged 2 eval shards" in r.said and "eval: closed loop on 2 worlds" in r.said
    same_bytes(tiny.eval, tmp_path / "merged")


def test_eval_video_cpu_batch_and_rerun_fly_the_plain_flights(tiny, tmp_path):
    import cv2

    results = (tiny.eval / "results.jsonl").read_bytes()
    c = ["eval", "-c", tiny.cfg, "--no-progress"]
    avoid(*c, "--video", "--out", tmp_path / "video")
    assert [p.name for p in (tmp_path / "video").glob("video_*.mp4")] == ["video_test_s0_000.mp4"]  # the first
    film = cv2.VideoCapture(str(tmp_path / "video" / "video_test_s0_000.mp4"))
    assert film.isOpened() and film.read()[0]
    film.release()
    avoid(*c, "--device", "cpu", "--batch-size", 1, "--out", tmp_path / "cpu")
    avoid(*c, "--rerun", "--save", tmp_path / "eval.rrd", "--out", tmp_path / "rerun")
    for mode in ("video", "cpu", "rerun"):
        assert (tmp_path / mode / "results.jsonl").read_bytes() == results, mode
    same_bytes(tiny.eval, tmp_path / "rerun")  # --rerun only reads the flights: every file the same
    assert "/map/network/trajectory" in rrd_entities(tmp_path / "eval.rrd")


def test_eval_fresh_worlds_and_ray_with_shard_refused(tiny, tmp_path):
    avoid("eval", "-c", tiny.cfg, "--fresh", 1, "--fresh-seed", 7, "--out", tmp_path / "fresh", "--no-progress")
    assert len(list((tmp_path / "fresh" / "fresh_worlds").glob("*.yaml"))) == 1
    assert len(json_of(tmp_path / "fresh" / "summary.json")["worlds"]) == 3  # the two corridors and the fresh one
    r = avoid(*tiny.eval_args(tmp_path / "x", "--ray", "local", "--shard", "0/2"), code=1)  # refused before Ray
    one_line_error(r, "--ray and --shard")


@pytest.mark.e2e  # an ONNX export (~5 s): make test-e2e
# ---------------------------------------------------------------- policies as files: exported, shipped, ensembled
def test_export_policy_onnx_flies_the_checkpoints_flights(tiny, tmp_path):
    import onnx

    policy = tmp_path / "policy.onnx"
    r = avoid("export-policy", tiny.ck, "--out", policy, "--format", "onnx")
    assert "onnx policy ->" in r.said and "output logits over left, right, straight" in r.said
    onnx.checker.check_model(str(policy))
    avoid("eval", "-c", tiny.cfg, "--checkpoint", policy, "--out", tmp_path / "eval", "--no-progress")
    assert (tmp_path / "eval" / "results.jsonl").read_bytes() == (tiny.eval / "results.jsonl").read_bytes()


def test_ship_then_ensemble_fly_the_checkpoints_flights(tiny, tmp_path):
    """ship lists the checkpoint in its folder's manifest; an ensemble of it and the checkpoint (two
    copies of one network, whose average is that network) flies the checkpoint's flights."""
    shipped = tmp_path / "models" / "tiny.pt"
    assert "shipped" in avoid("ship", tiny.ck, "--to", shipped).said
    assert "tiny.pt" in json.dumps(json_of(shipped.parent / "manifest.json"))
    assert same_weights(tiny.ck, shipped)
    r = avoid("ensemble", shipped, tiny.ck, "--out", tmp_path / "vote.json")
    assert "ensemble of 2 checkpoints" in r.said
    avoid("eval", "-c", tiny.cfg, "--checkpoint", tmp_path / "vote.json", "--out", tmp_path / "e", "--no-progress")
    assert (tmp_path / "e" / "results.jsonl").read_bytes() == (tiny.eval / "results.jsonl").read_bytes()
    one_line_error(avoid("ensemble", shipped, tiny.ck, "--out", tmp_path / "vote.yaml", code=1), "ends in .json")


# ---------------------------------------------------------------- dagger
def test_dagger_a_scripted_round_with_its_eval(dagger_run):
    d = dagger_run / "dagger1"
    assert sorted(p.name for p in d.iterdir()) == ["clips", "demos", "eval", "train"]
    assert json_of(d / "demos" / "manifest.json")["pilot"] == "network" and len(list(d.glob("demos/*.npz"))) == 2
    assert len(json_of(d / "clips" / "meta.json")["sources"]) == 2  # the base demos and the round's, aggregated
    assert (d / "train" / "checkpoint.pt").is_file() and (d / "eval" / "results.jsonl").is_file()


def test_dagger_with_rerun_and_no_eval_streams_the_same_round(tiny, dagger_run, tmp_path):
    avoid(*dagger_args(tiny, tmp_path, "--no-eval", "--rerun", "--save", tmp_path / "d.rrd"))
    same_bytes(dagger_run / "dagger1" / "demos", tmp_path / "dagger1" / "demos")
    assert same_weights(
        dagger_run / "dagger1" / "train" / "checkpoint.pt", tmp_path / "dagger1" / "train" / "checkpoint.pt"
    )
    assert not (tmp_path / "dagger1" / "eval").exists()
    assert "/dagger1/episode_00000/camera" in rrd_entities(tmp_path / "d.rrd")


def test_dagger_human_labeller_is_the_stand_ins_takeovers(tiny, tmp_path):
    r = avoid(*dagger_args(tiny, tmp_path, "--labeller", "human", "--no-eval"))
    assert re.search(r"the person's round: 2 flights, .*, \d+ takeovers", r.said), r.output
    assert len(list((tmp_path / "dagger1" / "keys").glob("*.keys"))) == 2
    assert (tmp_path / "dagger1" / "train" / "checkpoint.pt").is_file()


# ---------------------------------------------------------------- pipeline, study, suite, ablation
def test_pipeline_writes_every_variant_its_report_and_manifest(pipe):
    report = json_of(pipe / "report.json")
    assert [r["variant"] for r in report["rows"]] == ["bc", "noise", "baseline: straight", "baseline: scripted"]
    for v in ("bc", "noise"):
        assert sorted(p.name for p in (pipe / v).iterdir()) == ["clips", "demos", "eval", "train"]
        assert (
            report["rows"][["bc", "noise"].index(v)]["test_acc"]
            == json_of(pipe / v / "eval" / "summary.json")["offline"]["test"]["accuracy"]
        )
    assert report["final"]["variant"] == "noise" and (pipe / "report.md").is_file()
    assert len(list((pipe / "baselines").glob("*.json"))) == 2 * 2  # both baselines on each corridor, flown once
    assert yaml_of(pipe / "noise" / "demos" / "config.yaml")["record"]["noise"]["burst_prob"] > 0  # DART's bursts


@pytest.mark.e2e  # a second pipeline (~3 s): make test-e2e
def test_pipeline_without_reused_baselines_flies_the_same_results(tiny, pipe, tmp_path):
    avoid("pipeline", "-c", tiny.cfg, "--set", f"run_dir={tmp_path}", "--no-reuse-baselines", "--no-progress")
    assert not (tmp_path / "baselines").exists()
    for v in ("bc", "noise"):
        assert (tmp_path / v / "eval" / "results.jsonl").read_bytes() == (
            pipe / v / "eval" / "results.jsonl"
        ).read_bytes()
        assert same_weights(tmp_path / v / "train" / "checkpoint.pt", pipe / v / "train" / "checkpoint.pt")


@pytest.mark.e2e  # studies on the pipeline (~3 s): make test-e2e
# Three of the six studies: the command is one path for all (studies.run, then its rows as a table,
# these three's rows holding every kind of column the table leaves out); appearance, models and data
# take seconds each more and run through the API in test_studies.py.
@pytest.mark.parametrize("name", ["density", "checkpoints", "split"])
def test_study(tiny, pipe, name):
    r = avoid("study", name, "-c", tiny.cfg, "--run", pipe, "--no-progress")
    study = json_of(pipe / "studies" / name / "study.json")
    assert study["name"] == name and study["rows"] and (pipe / "studies" / name / "study.png").is_file()
    assert f"study {name}" in r.said and f"{name}/study.json and study.png" in r.said


def test_suite_writes_the_leaderboard_and_each_checkpoints_flights(suite_run):
    report = json_of(suite_run / "suite.json")
    assert [f["name"] for f in report["families"]] == ["plain", "late", "all"]
    assert {"net", "scripted", "straight"} <= set(report["families"][0]["policies"])
    assert (suite_run / "suite.md").is_file() and (suite_run / "net" / "summary.json").is_file()
    assert (suite_run / "net" / "sim-late" / "summary.json").is_file()  # a family under its own simulator


@pytest.mark.e2e  # a suite from the pipeline (~2 s): make test-e2e
def test_suite_from_a_run_on_one_family_of_the_validation_seeds(tiny, pipe, suite_file, tmp_path):
    avoid(*suite_args(tiny, suite_file, tmp_path, "--from-run", pipe, "--families", "late", "--split", "validation"))
    report = json_of(tmp_path / "suite.json")
    assert [f["name"] for f in report["families"]] == ["late"]
    assert {"bc", "final"} <= set(report["families"][0]["policies"])  # the run's bc and final checkpoints


@pytest.mark.e2e  # a lever's pipeline and suite (~8 s): make test-e2e
def test_ablation_runs_a_lever_then_tables_it_from_disk(ablation_run, tiny, pipe, suite_file, tmp_path):
    assert ablation_rows(ablation_run) and ablation_rows(ablation_run)[0]["status"] == "live"
    lever = ablation_run / "base"
    assert (lever / "suite-validation" / "suite.json").is_file() and (lever / "lever-key.json").is_file()
    same = avoid("manifest", lever / "run-manifest.json", "--compare", pipe / "run-manifest.json").said
    assert re.search(r"same: \d+ artifacts", same)  # the lever's pipeline: avoid pipeline's, artifact by artifact
    record = Path(f"{ablation_run}.record.json")
    before, rows = record.read_bytes(), ablation_rows(ablation_run)
    assert [r["name"] for r in json.loads(before)["rows"]] == ["base"]  # --record: the rows scored now
    r = avoid("ablation", ablation_file(tiny, suite_file, ablation_run), "--no-run", "--out", tmp_path / "again.md")
    assert ablation_rows(ablation_run) == rows and record.read_bytes() == before  # nothing flown, nothing recorded
    assert table_row(r.output, "base", "noise") and "| **base**: " in (tmp_path / "again.md").read_text()
    # the table per family in the page beside it, linked from the table's page
    assert "[again-families.md](again-families.md)" in (tmp_path / "again.md").read_text()
    assert "| base |" in (tmp_path / "again-families.md").read_text()
    assert "| **base**: " in (tiny.root / "ABLATION.md").read_text()  # the first run's --out
    assert "| base |" in (tiny.root / "ablation-families.md").read_text()
    # --only repeated reads every value, as the comma-separated form does: the second one is checked too
    for only in (["--only", "base", "--only", "nosuch"], ["--only", "base,nosuch"]):
        bad = avoid("ablation", ablation_file(tiny, suite_file, ablation_run), *only, "--no-run", code=1)
        one_line_error(bad, "no lever 'nosuch'")


# ---------------------------------------------------------------- export: demonstrations as datasets
def test_export_minari_frames_and_clips_load_back(tiny, tmp_path, monkeypatch):
    minari = pytest.importorskip("minari", reason="the minari extra: pip install -e '.[minari]'")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    steps = 0
    for episode in sorted(tiny.demos.glob("episode_*.npz")):
        with np.load(episode) as ep:
            steps += len(ep["actions"])
    for obs, name in (("frames", "avoid/tiny-v0"), ("clips", "avoid/tiny-clips-v0")):
        r = avoid(
            "export", tiny.demos, "--worlds", tiny.worlds, "--out", name, "--root", tmp_path, "--observation", obs
        )
        assert f"minari dataset {name}: 2 episodes, {steps} steps" in r.said
        assert minari.load_dataset(name).total_steps == steps


def test_export_lerobot_writes_a_dataset_or_says_where_lerobot_lives(tiny, tmp_path):
    args = ("export", tiny.demos, "--worlds", tiny.worlds, "--format", "lerobot", "--out", "avoid/tiny", "--root")
    try:
        import lerobot  # noqa: F401  # only in make compat-lerobot's environment
    except ImportError:
        one_line_error(avoid(*args, tmp_path, code=1), "make compat-lerobot")
        return
    r = avoid(*args, tmp_path)
    assert "lerobot dataset avoid/tiny: 2 episodes" in r.said and (tmp_path / "avoid" / "tiny").is_dir()


# ---------------------------------------------------------------- manifest, config, view
def test_manifest_writes_checks_and_compares(tiny, tmp_path):
    shutil.copytree(tiny.eval, tmp_path / "eval")
    r = avoid("manifest", tmp_path / "eval", "--no-progress")
    assert "run digest" in r.said and json_of(tmp_path / "eval" / "run-manifest.json")["artifacts"]
    assert "same:" in avoid("manifest", tmp_path / "eval", "--check").said
    assert "same:" in avoid("manifest", tiny.eval, "--compare", tmp_path / "eval").said
    (tmp_path / "eval" / "results.jsonl").write_text("{}\n")
    for check in (("--check",), ("--compare", tiny.eval)):
        r = avoid("manifest", tmp_path / "eval", *check, code=1)  # a line per difference, then the error
        lines = r.stderr.strip().splitlines()
        assert lines[-1].startswith("error: 2 of 8 artifacts differ") and "Traceback" not in r.output, r.output
        assert sorted(ln.split(":")[0].strip() for ln in lines[:-1]) == ["results.jsonl", "summary.json"]  # its sha


def test_config_prints_explains_and_refuses(tiny):
    from avoidcli.config.explain import CONFIG_PAGES

    assert yaml.safe_load(avoid("config").output) == yaml.safe_load(
        avoid("config", "-c", REPO / "configs" / "quick.yaml").output
    )  # the built-in defaults are the quick config
    mine = yaml.safe_load(avoid("config", "-c", tiny.cfg, "--set", "sim.speed_mps=3").output)
    assert mine["sim"]["speed_mps"] == 3 and mine["run_dir"] == str(tiny.run) and mine["record"]["episodes"] == 2
    assert "train.epochs" in avoid("config", "--explain", "train").output
    md = "".join(avoid("config", "--explain", "--markdown", "--page", p).output for p in CONFIG_PAGES)
    assert all(f"`{s}." in md for s in ("gen_world", "sim", "record", "train", "eval", "dagger"))
    assert "`gen_world." in avoid("config", "--explain", "--markdown").output  # config.md, the first page
    one_line_error(avoid("config", "train", code=1), "--explain train")
    one_line_error(avoid("config", "--explain", "--markdown", "--page", "other.md", code=1), "--page other.md")


def test_dynamics_measures_the_quadrotor_and_refuses_bad_gains(tmp_path):
    r = avoid("dynamics", "--out", tmp_path / "d")
    result = json.loads((tmp_path / "d" / "response.json").read_text())
    assert result["format"] == "avoid.dynamics" and result["version"] == 1
    assert (tmp_path / "d" / "response.png").read_bytes()[:4] == b"\x89PNG"
    assert [s["speed_mps"] for s in result["heading_step"]] == [0.0, 2.0, 4.0]
    assert result["machine"]["cpu_id"] and result["machine"]["cores"] >= 1  # the block names the processor
    assert "heading step of 10 degrees" in r.said and "rise, 10 to 90 per cent" in r.said
    soft = json.loads(
        (avoid("dynamics", "--out", tmp_path / "s", *sets("sim.quadrotor.yaw_bandwidth_rad_s=4")) and tmp_path / "s")
        .joinpath("response.json")
        .read_text()
    )  # a softer yaw loop rises later: the gain reaches the body
    assert soft["heading_step"][0]["rise_ticks"] > result["heading_step"][0]["rise_ticks"]
    one_line_error(avoid("dynamics", "--out", tmp_path / "x", *sets("sim.quadrotor.damping=-1"), code=1), "damping")


def test_view_saves_episodes_demos_evals_and_suites_as_recordings(tiny, suite_run, tmp_path):
    """Each kind of file avoid view shows, as a recording with what it names (a keystroke file's
    is in the fly test)."""
    episode = tiny.demos / "episode_00000.npz"
    cases = [
        (episode, (), "episode", "/camera"),
        (episode, ("--checkpoint", tiny.ck), "episode", "/series/probability/left"),
        (tiny.demos, (), "demos", "/episode_00001/camera"),
        (tiny.eval, (), "eval", "/map/network/trajectory"),
        (suite_run / "suite.json", (), "suite", None),
    ]
    for i, (path, options, kind, entity) in enumerate(cases):
        rrd = tmp_path / f"{i}.rrd"
        r = avoid("view", path, *options, "--save", rrd)
        assert f"({kind}, " in r.said, r.output
        entities = rrd_entities(rrd)
        assert (entity in entities) if entity else len(entities) > 3, (kind, sorted(entities))


# ---------------------------------------------------------------- --ray local (pytest -m ray)
@pytest.fixture(scope="module")
def ray_local():
    """The local Ray the first ``--ray local`` starts in this process and the others join; shut
    down after them, so that a later test's ray.init (test_ray.py's cluster) starts afresh."""
    ray = pytest.importorskip("ray", reason="the Ray backend's extra: pip install -e '.[ray]'")
    yield
    ray.shutdown()


@pytest.mark.ray
def test_record_on_ray_local_writes_the_local_episodes(tiny, ray_local, tmp_path):
    r = avoid("record", "-c", tiny.cfg, "--out", tmp_path, "--ray", "local", "--no-progress")
    assert table_row(r.output, "scripted", 2)
    same_bytes(tiny.demos, tmp_path)


@pytest.mark.ray
def test_eval_on_ray_local_is_the_local_eval(tiny, ray_local, tmp_path):
    """The same eval with and without --ray: exit 0, its table, and results.jsonl and summary.json
    byte for byte (every other file too). A Ray task flies on one thread, so the local eval is asked
    for one too (eval.threads=1): summary.json's 'compute' names the threads the network flew on."""
    one_thread = ("--set", "eval.threads=1")
    avoid(*tiny.eval_args(tmp_path / "local", *one_thread))
    r = avoid(*tiny.eval_args(tmp_path / "ray", "--ray", "local", *one_thread))
    assert "eval: closed loop on 2 worlds" in r.said and table_row(r.output, "network")
    assert "shares on the cluster" in r.said  # how it flew, from the EvalRun's ClosedLoop
    assert table_row(r.output, "test")  # the offline accuracy, computed on the driver
    for name in ("results.jsonl", "summary.json"):
        assert (tmp_path / "ray" / name).read_bytes() == (tmp_path / "local" / name).read_bytes(), name
    same_bytes(tmp_path / "local", tmp_path / "ray")
    assert not (tmp_path / "ray" / ".ray-shares").exists()  # the shares' stash goes once the eval is written


@pytest.mark.ray
def test_dagger_on_ray_local_is_the_local_round(tiny, dagger_run, ray_local, tmp_path):
    r = avoid(*dagger_args(tiny, tmp_path, "--ray", "local"))
    assert "dagger round 1" in r.said and "eval: closed loop on 2 worlds" in r.said
    local, ray = dagger_run / "dagger1", tmp_path / "dagger1"
    same_bytes(local / "demos", ray / "demos")
    assert same_weights(local / "train" / "checkpoint.pt", ray / "train" / "checkpoint.pt")
    assert (ray / "eval" / "results.jsonl").read_bytes() == (local / "eval" / "results.jsonl").read_bytes()


@pytest.mark.ray
def test_pipeline_on_ray_local_is_the_local_pipeline(tiny, pipe, ray_local, tmp_path):
    avoid("pipeline", "-c", tiny.cfg, "--set", f"run_dir={tmp_path}", "--ray", "local", "--no-progress")
    same = avoid("manifest", tmp_path / "run-manifest.json", "--compare", pipe / "run-manifest.json").said
    assert re.search(r"same: \d+ artifacts", same)


@pytest.mark.ray
def test_suite_on_ray_local_writes_the_local_leaderboard(tiny, suite_file, suite_run, ray_local, tmp_path):
    more = ("--checkpoint", tiny.ck, "--label", "net", "--ray", "local")
    r = avoid(*suite_args(tiny, suite_file, tmp_path / "suite", *more, cache=tmp_path / "cache"))  # all flown again
    assert "suite tiny (test seeds)" in r.said
    same_bytes(suite_run, tmp_path / "suite", but=("suite.json",))
    a, b = json_of(suite_run / "suite.json"), json_of(tmp_path / "suite" / "suite.json")
    assert a.pop("elapsed_s") >= 0 and b.pop("elapsed_s") >= 0 and a == b  # its wall time, and nothing else


@pytest.mark.ray
def test_ablation_on_ray_local_scores_the_local_rows(tiny, suite_file, ablation_run, ray_local, tmp_path):
    runs = tmp_path / "ablation"
    path = ablation_file(tiny, suite_file, runs)
    cache = ["--worlds-cache", tmp_path / "cache"]  # flown again, not found in the local run's cache
    avoid("ablation", path, "--only", "base", *cache, "--ray", "local", "--no-record", "--no-progress")
    assert ablation_rows(runs) == ablation_rows(ablation_run) and not Path(f"{runs}.record.json").exists()
