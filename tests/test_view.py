"""avoid view: the recordings it writes, read back with Rerun's own reader (rerun.chunk.RrdReader),
against the files they were made from; and its one-line errors."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from avoidcli.cli import app
from avoidcli.formats.episode import load_episode

rerun_chunk = pytest.importorskip("rerun.chunk", reason="the viz extra: pip install -e '.[viz]'")


def read_rrd(path) -> dict[str, dict[str, list]]:
    """Every entity of the recording: its columns (timelines and components) as Python lists."""
    out: dict[str, dict[str, list]] = {}
    for chunk in rerun_chunk.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        cols = out.setdefault(chunk.entity_path, {})
        for name in batch.schema.names:
            cols.setdefault(name, []).extend(batch.column(name).to_pylist())
    return out


def view_recording(path, out, *options) -> dict[str, dict[str, list]]:
    """``avoid view PATH OPTIONS --save OUT``, which must succeed, and the recording it wrote, read back."""
    got = CliRunner().invoke(app, ["view", str(path), *map(str, options), "--save", str(out)])
    assert got.exit_code == 0, got.output
    return read_rrd(out)


def by_time(cols: dict, timeline: str, component: str) -> list:
    """A component's values in the order of the timeline (chunks may come in any order)."""
    return [v for _, v in sorted(zip(cols[timeline], cols[component]))]


def test_an_episode_recording_has_every_tick_its_commands_labels_and_map(tiny_pipeline, tmp_path):
    _, run, _ = tiny_pipeline
    episode = run / "noise" / "demos" / "episode_00000.npz"  # noise bursts: commands that are not the labels
    out = tmp_path / "episode.rrd"
    rec = view_recording(episode, out)
    arrays = load_episode(episode)
    n = len(arrays["actions"])
    assert {"/camera", "/network_input", "/map/walls", "/map/obstacles", "/map/trajectory", "/events"} <= set(rec)
    assert sorted(rec["/camera"]["tick"]) == list(range(n))
    commands = by_time(rec["/series/command"], "tick", "Scalars:scalars")
    labels = by_time(rec["/series/label"], "tick", "Scalars:scalars")
    assert [c[0] for c in commands] == arrays["actions"].astype(float).tolist()
    assert [c[0] for c in labels] == arrays["labels"].astype(float).tolist()
    assert len(rec["/map/trajectory"]["LineStrips2D:strips"][0]) == n - 1  # one segment per tick flown
    texts = [t[0] for t in rec["/events"]["TextLog:text"]]
    assert f"tick {n - 1}: outcome {arrays['meta']['outcome']}" in "\n".join(texts)
    bursts = np.flatnonzero(np.diff(np.r_[0, (arrays["actions"] != arrays["labels"]).astype(int)]) == 1)
    assert [t.split(":")[0] for t in texts if "labelled" in t] == [f"tick {i}" for i in bursts]


def test_an_eval_recording_has_every_world_its_paths_and_the_crash_points(tiny_pipeline, tmp_path):
    _, run, _ = tiny_pipeline
    folder = run / "bc" / "eval"
    out = tmp_path / "eval.rrd"
    rec = view_recording(folder, out)
    rows = [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines()]
    worlds = list(dict.fromkeys(r["world"] for r in rows))
    assert sorted(set(rec["/map/walls"]["world"])) == list(range(len(worlds)))  # every world's map was found
    strips = by_time(rec["/map/network/trajectory"], "world", "LineStrips2D:strips")
    with np.load(folder / "trajectories.npz") as z:
        for i, name in enumerate(worlds):
            xy = z[f"network/{name}"]
            ends = np.array([s[-1] for s in strips[i]])  # each segment's end: the path from its second point
            assert np.allclose(ends[:, 0], xy[1:, 0], atol=1e-4) and np.allclose(ends[:, 1], -xy[1:, 1], atol=1e-4)
    crashes = json.loads((folder / "crashes" / "crashes.json").read_text())["crashes"]
    points = [p for p in rec.get("/map/crash", {}).get("Points2D:positions", []) if p]
    assert [[round(c, 3) for c in p[0]] for p in points] == [[c["crash_xy"][0], -c["crash_xy"][1]] for c in crashes]


def test_view_refuses_a_file_it_does_not_show_in_one_line(tmp_path):
    other = tmp_path / "notes.txt"
    other.write_text("hello")
    got = CliRunner().invoke(app, ["view", str(other), "--save", str(tmp_path / "x.rrd")])
    assert got.exit_code == 1 and "not a file avoid view shows" in got.output
    assert len(got.output.strip().splitlines()) == 1 and "Traceback" not in got.output


def test_view_without_the_extra_says_what_to_install_in_one_line(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun now raises ImportError
    got = CliRunner().invoke(app, ["view", str(tmp_path), "--save", str(tmp_path / "x.rrd")])
    assert got.exit_code == 1 and "avoidcli[viz]" in got.output.replace("'.[viz]'", "avoidcli[viz]")
    assert len(got.output.strip().splitlines()) == 1


def test_nothing_outside_the_viewer_imports_rerun():
    """The stages run without the extra: only avoidcli/viz/ (and avoid view's command, inside it) import Rerun."""
    from conftest import REPO

    found = [
        str(p.relative_to(REPO))
        for p in sorted((REPO / "avoidcli").rglob("*.py"))
        if "viz" not in p.relative_to(REPO / "avoidcli").with_suffix("").parts and "import rerun" in p.read_text()
    ]
    assert found == []


def test_a_suite_recording_has_every_family_and_checkpoint_with_its_flights(data, tmp_path):
    from conftest import tiny_config
    from test_suite_sim import _run

    _, trained = data
    cfg = tiny_config(tmp_path, "eval.threads=1")
    report = _run(cfg, trained / "train" / "checkpoint.pt", tmp_path)
    out = tmp_path / "suite.rrd"
    rec = view_recording(tmp_path / "out" / "suite.json", out, "--worlds", tmp_path / "cache")
    families = [f for f in report["families"] if f["name"] != "all"]
    for label in ("net", "scripted", "straight"):
        rates = [r[0] for r in by_time(rec[f"/leaderboard/{label}"], "family", "Scalars:scalars")]
        assert rates == [f["policies"][label]["success_rate"] for f in families]
    # the checkpoint's flights, each folder of the suite's output under its own entity, every world on its map
    worlds = sum(f["worlds"] for f in families)
    flown = {e.split("/")[3] for e in rec if e.startswith("/flights/net/") and e.endswith("/map/walls")}
    assert flown == {"plain", "sim-late", "sim-noisy"}
    assert sum(len(set(rec[f"/flights/net/{f}/map/walls"]["world"])) for f in flown) == worlds


def test_eval_with_rerun_streams_a_recording_and_writes_the_same_bytes(data, tmp_path):
    """avoid eval --rerun --save live.rrd: a recording of every flight as it finished, while results.jsonl
    and summary.json are the bytes of the same eval without it."""
    cfg, trained = data
    args = ["eval", "--checkpoint", str(trained / "train" / "checkpoint.pt"), "--worlds", str(trained / "worlds")]
    args += ["--set", f"run_dir={trained}", "--no-canonical", "--no-progress"]
    plain = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "plain")])
    live = CliRunner().invoke(
        app, [*args, "--out", str(tmp_path / "live"), "--rerun", "--save", str(tmp_path / "l.rrd")]
    )
    assert plain.exit_code == 0 and live.exit_code == 0, live.output
    for name in ("results.jsonl", "summary.json"):
        assert (tmp_path / "plain" / name).read_bytes() == (tmp_path / "live" / name).read_bytes()
    rows = [json.loads(line) for line in (tmp_path / "live" / "results.jsonl").read_text().splitlines()]
    rec = read_rrd(tmp_path / "l.rrd")
    for policy in ("network", "straight", "scripted"):
        got = by_time(rec[f"/series/success/{policy}"], "world", "Scalars:scalars")
        assert [g[0] for g in got] == [float(r["success"]) for r in rows if r["policy"] == policy]
    texts = [t[0] for t in rec["/events"]["TextLog:text"]]
    assert len(texts) == len(rows)


def test_a_keystroke_file_is_replayed_into_the_episode_record_makes_of_it(tmp_path):
    """avoid view FILE.keys: the flight `avoid record --keys` replays from it, tick for tick."""
    from conftest import REPO

    from avoidcli.config import Config
    from avoidcli.stages import record

    keys = REPO / "examples" / "keys" / "train_arena_000.keys"
    out = tmp_path / "keys.rrd"
    rec = view_recording(keys, out)
    record.run(Config(), REPO / "worlds", tmp_path / "demos", keys_files=[str(keys)], progress=False)
    arrays = load_episode(tmp_path / "demos" / "episode_00000.npz")
    assert sorted(rec["/camera"]["tick"]) == list(range(len(arrays["actions"])))
    commands = by_time(rec["/series/command"], "tick", "Scalars:scalars")
    assert [c[0] for c in commands] == arrays["actions"].astype(float).tolist()
    assert {"/map/walls", "/map/obstacles"} <= set(rec)  # its world found among avoid's worlds/


def test_a_demos_folder_recording_has_every_episode_under_its_name(tiny_pipeline, tmp_path):
    _, run, _ = tiny_pipeline
    demos = run / "bc" / "demos"
    out = tmp_path / "demos.rrd"
    rec = view_recording(demos, out)
    files = sorted(demos.glob("episode_*.npz"))
    assert len(files) == 3
    for f in files:
        arrays = load_episode(f)
        assert sorted(rec[f"/{f.stem}/camera"]["tick"]) == list(range(len(arrays["actions"])))
        labels = by_time(rec[f"/{f.stem}/series/label"], "tick", "Scalars:scalars")
        assert [v[0] for v in labels] == arrays["labels"].astype(float).tolist()


def test_a_crashes_folder_recording_has_every_crash_its_point_and_finding(tiny_pipeline, tmp_path):
    _, run, _ = tiny_pipeline
    folders = [f for f in sorted(run.glob("*/eval/crashes")) if json.loads((f / "crashes.json").read_text())["crashes"]]
    assert folders, "the tiny pipeline's evals crashed nowhere: nothing to show"
    crashes = json.loads((folders[0] / "crashes.json").read_text())["crashes"]
    out = tmp_path / "crashes.rrd"
    rec = view_recording(folders[0], out)
    points = by_time(rec["/map/crash"], "crash", "Points2D:positions")
    assert [[round(c, 3) for c in p[0]] for p in points] == [[c["crash_xy"][0], -c["crash_xy"][1]] for c in crashes]
    texts = [t[0] for t in rec["/events"]["TextLog:text"]]
    assert [t.split(":")[0] for t in texts] == [c["world"] for c in crashes]
    assert len(rec["/series/command"]["frame"]) == sum(len(c["commands"]) for c in crashes)
    assert sorted(set(rec["/picture"]["crash"])) == list(range(len(crashes)))  # each crash's forensics picture


def test_record_and_fly_with_rerun_stream_a_recording_and_write_the_same_bytes(data, tmp_path):
    """avoid record --rerun and avoid fly --rerun: every episode (every tick of the flight) in the
    recording, while the demos folder and the keystroke file are the bytes of the same run without it."""
    _, trained = data
    sets = ["--set", f"run_dir={trained}", "--set", "sim.camera.width=32", "--set", "sim.camera.height=32"]
    args = ["record", "--worlds", str(trained / "worlds"), "--no-progress", "--set", "record.episodes=2", *sets]
    plain = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "plain")])
    live = CliRunner().invoke(
        app, [*args, "--out", str(tmp_path / "live"), "--rerun", "--save", str(tmp_path / "r.rrd")]
    )
    assert plain.exit_code == 0 and live.exit_code == 0, live.output
    files = sorted(p.name for p in (tmp_path / "plain").iterdir())
    assert files == sorted(p.name for p in (tmp_path / "live").iterdir())
    for name in files:
        assert (tmp_path / "plain" / name).read_bytes() == (tmp_path / "live" / name).read_bytes(), name
    rec = read_rrd(tmp_path / "r.rrd")
    for f in sorted((tmp_path / "live").glob("episode_*.npz")):
        assert sorted(rec[f"/{f.stem}/camera"]["tick"]) == list(range(len(load_episode(f)["actions"])))
    world = sorted((trained / "worlds").glob("train*.yaml"))[0]
    fly = ["fly", "--world", str(world), "--synthetic", "humanlike", "--front-end", "none", *sets]
    plain = CliRunner().invoke(app, [*fly, "--out", str(tmp_path / "plain.keys")])
    live = CliRunner().invoke(
        app, [*fly, "--out", str(tmp_path / "live.keys"), "--rerun", "--save", str(tmp_path / "f.rrd")]
    )
    assert plain.exit_code == 0 and live.exit_code == 0, live.output
    assert (tmp_path / "plain.keys").read_bytes() == (tmp_path / "live.keys").read_bytes()
    rec = read_rrd(tmp_path / "f.rrd")
    ticks = int(live.output.split(" ticks")[0].split()[-1])
    assert sorted(rec["/camera"]["tick"]) == list(range(ticks))
    texts = [t[0] for t in rec["/events"]["TextLog:text"]]
    assert any(t.startswith(f"tick {ticks - 1}: outcome ") for t in texts), texts


def test_an_episode_with_a_checkpoint_has_the_network_probabilities_it_flew_by(tiny_pipeline, tmp_path):
    """avoid view EPISODE --checkpoint: the class probabilities at every tick; where the network flew
    the episode (a DAgger round's recording), its most probable class is the command it flew, but for
    the few ticks of record's noise bursts (a network other than the one that flew agrees far less)."""
    from avoidcli.config import load_config

    _, run, _ = tiny_pipeline
    demos = run / "dagger1" / "demos"
    flew = load_config(demos / "config.yaml").record.checkpoint  # the network round 1 was flown by
    agree, n = 0, 0
    for episode in sorted(demos.glob("episode_*.npz")):
        out = tmp_path / f"{episode.stem}.rrd"
        rec = view_recording(episode, out, "--checkpoint", flew)
        arrays = load_episode(episode)
        probs = np.array(
            [
                [v[0] for v in by_time(rec[f"/series/probability/{c}"], "tick", "Scalars:scalars")]
                for c in ("left", "right", "straight")
            ]
        ).T
        assert probs.shape == (len(arrays["actions"]), 3) and np.allclose(probs.sum(axis=1), 1, atol=1e-5)
        network_ticks = np.flatnonzero(arrays["controller"] == 1)
        agree += int(np.sum(probs.argmax(axis=1)[network_ticks] == arrays["actions"][network_ticks]))
        n += len(network_ticks)
    assert n > 20 and agree / n >= 0.95, f"{agree} of the network's {n} ticks"


@pytest.mark.e2e  # a served viewer (~6 s): make test-e2e
def test_serve_keeps_the_page_and_the_recording_data_listening_until_stopped(tiny_pipeline, tmp_path):
    """avoid view --serve: the web viewer's page on PORT and the recording's relay on PORT + 1 both
    answer while it serves (the address it prints names both), and Ctrl-C ends it, even where the
    process inherited SIGINT ignored (started in the background by a non-interactive shell, as CI
    may: it never ended before)."""
    import signal
    import socket
    import subprocess
    import time

    from conftest import REPO

    _, run, _ = tiny_pipeline
    with socket.socket() as s:  # a free pair of ports, most likely
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    avoid = REPO / ".venv" / "bin" / "avoid"
    episode = run / "bc" / "demos" / "episode_00000.npz"
    proc = subprocess.Popen(
        [str(avoid if avoid.exists() else "avoid"), "view", str(episode), "--serve", "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),  # as a background job inherits it
    )
    try:
        deadline, out = time.time() + 60, ""
        while "press Ctrl-C" not in out and time.time() < deadline and proc.poll() is None:
            out += proc.stdout.readline()
        assert "press Ctrl-C" in out, out
        assert f"http://127.0.0.1:{port}/?url=rerun%2Bhttp://127.0.0.1:{port + 1}/relay" in out.replace("\n", "")
        time.sleep(1.0)
        for p in (port, port + 1):
            with socket.socket() as s:
                assert s.connect_ex(("127.0.0.1", p)) == 0, f"nothing listens on {p} while serving"
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            assert proc.wait(timeout=30) == 0, "Ctrl-C did not end avoid view --serve cleanly"
        finally:
            proc.kill()  # never left serving, whatever failed above


def test_dagger_with_rerun_streams_each_rounds_episodes_and_writes_the_same_bytes(data, tmp_path):
    """dagger.run(on_episode=LiveEpisodes) (what avoid dagger --rerun hands it): each round's episodes
    in the recording under dagger<r>/, while the round's demos are the bytes of the run without it."""
    import rerun as rr
    from conftest import TINY_TRAIN, tiny_config

    from avoidcli.stages import dagger
    from avoidcli.viz import live

    _, tmp = data
    c = tiny_config(tmp_path, *TINY_TRAIN, "dagger.rounds=1", "dagger.episodes=2", "dagger.epochs=1")
    start, out = tmp / "train" / "checkpoint.pt", {}
    for name in ("plain", "live"):
        stream = None
        if name == "live":
            rec = rr.RecordingStream("avoid", recording_id="dagger")
            rec.save(str(tmp_path / "d.rrd"))
            stream = live.LiveEpisodes(rec, tmp_path / name, c, [tmp / "worlds"])
        kwargs = {"on_episode": stream} if stream else {}
        dagger.run(c, tmp / "worlds", [tmp / "demos"], start, tmp_path / name, False, False, **kwargs)
        if stream:
            stream.close()
        out[name] = tmp_path / name / "dagger1" / "demos"
    files = sorted(p.name for p in out["plain"].iterdir())
    assert files == sorted(p.name for p in out["live"].iterdir())
    for f in files:
        assert (out["plain"] / f).read_bytes() == (out["live"] / f).read_bytes(), f
    recorded = read_rrd(tmp_path / "d.rrd")
    for f in sorted(out["live"].glob("episode_*.npz")):
        assert sorted(recorded[f"/dagger1/{f.stem}/camera"]["tick"]) == list(range(len(load_episode(f)["actions"])))


def test_a_keystroke_files_map_is_the_world_its_replay_flew(data, tmp_path):
    """A keystroke file beside its run's worlds/ (not avoid's): the replay finds the world there, and
    the recording's map is that world, though the replayed episode lies in a temporary folder."""
    import shutil

    _, trained = data
    world = sorted((trained / "worlds").glob("train*.yaml"))[0]
    (tmp_path / "run" / "worlds").mkdir(parents=True)
    (tmp_path / "run" / "keys").mkdir()
    shutil.copy(world, tmp_path / "run" / "worlds" / world.name)
    keys = tmp_path / "run" / "keys" / "flight.keys"
    fly = ["fly", "--world", str(world), "--synthetic", "humanlike", "--front-end", "none", "--out", str(keys)]
    assert CliRunner().invoke(app, fly).exit_code == 0
    rec = view_recording(keys, tmp_path / "k.rrd")
    assert {"/map/walls", "/map/obstacles"} <= set(rec)


def test_the_viewer_shows_the_strided_frames_and_the_differences_the_network_reads(tiny_pipeline, tmp_path):
    import shutil

    from avoidcli.config import dump_config, load_config
    from avoidcli.learn.models import build_model
    from avoidcli.viz.episodes import NetworkInput

    # a clip of 9 frames, each a flat grey 10 t: every difference at lag L is 10 L grey levels
    clip = np.stack([np.full((4, 6), 10 * t, np.uint8) for t in range(9)])
    cfg = load_config(None, ["preprocess.clip_length=9", "model.frame_stride=2", "model.motion_lags=[1,3]"])
    net = NetworkInput.of_model(build_model(cfg.model, 9, (4, 6)), (4, 6), 9)
    assert net.frames_read == (0, 2, 4, 6, 8) and net.motion_lags == (1, 3)
    frames, motion = net.views(clip)
    assert frames.shape == (4, 30) and frames[0, ::6].tolist() == [0, 20, 40, 60, 80]  # oldest left, the newest
    assert motion.shape == (8, 30)  # a row of frames per lag
    # the clip's first frames are taken against its first frame, as the network takes them
    assert motion[0, ::6].tolist() == [128, 133, 133, 133, 133]  # lag 1: 10 levels, half a level each
    assert motion[4, ::6].tolist() == [128, 138, 143, 143, 143]  # lag 3: 20 at frame 2, then 30
    plain = NetworkInput.of_model(build_model(load_config(None).model, 8, (4, 6)), (4, 6), 8)
    assert plain.frames_read == () and plain.views(clip[:8])[1] is None

    # an episode viewed under that config (the run's config.yaml beside it): the differences are logged
    _, run, _ = tiny_pipeline
    folder = tmp_path / "demos"
    folder.mkdir()
    shutil.copy(run / "noise" / "demos" / "episode_00000.npz", folder)
    (folder / "config.yaml").write_text(dump_config(cfg))
    rec = view_recording(folder / "episode_00000.npz", tmp_path / "motion.rrd")
    n = len(load_episode(folder / "episode_00000.npz")["actions"])
    assert sorted(rec["/network_motion"]["tick"]) == sorted(rec["/network_input"]["tick"]) == list(range(n))
