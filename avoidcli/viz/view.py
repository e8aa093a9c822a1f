"""`avoid view PATH`: which kind of file PATH is, the worlds it was flown in, and its recording."""

from __future__ import annotations

import tempfile
from pathlib import Path

from avoidcli.config import Config, load_config
from avoidcli.errors import AvoidError
from avoidcli.formats.episode import load_episode, read_episode_meta
from avoidcli.formats.keys import load_keys
from avoidcli.formats.world import World, WorldError, load_world
from avoidcli.learn.models import build_model
from avoidcli.learn.policies import load_policy
from avoidcli.stages import record
from avoidcli.util.paths import REPO_WORLDS, RESOLVED_CONFIG, SUITE_WORLDS_CACHE, episode_file

from . import crashes, episodes, evals, rrd, suites

KINDS = (
    "an episode file (.npz), a demos folder (episode_*.npz), a keystroke file (.keys, replayed), an eval folder "
    "(results.jsonl, trajectories.npz), a crashes folder (crashes.json) or a suite report (suite.json)"
)

# a folder's kind by the files in it, the first that matches (an eval folder holds a crashes folder)
FOLDER_MARKS = [
    ("eval", ("results.jsonl", "trajectories.npz")),
    ("suite", ("suite.json",)),
    ("crashes", ("crashes.json",)),
]


def kind_of(path: Path) -> str:
    if path.is_file():
        kind = {".npz": "episode", ".keys": "keys"}.get(path.suffix)
        kind = kind or {"suite.json": "suite", "crashes.json": "crashes"}.get(path.name)
    else:
        kind = next((k for k, marks in FOLDER_MARKS if all((path / m).is_file() for m in marks)), None)
        kind = kind or ("demos" if path.is_dir() and any(path.glob("episode_*.npz")) else None)
    if kind is None:
        raise AvoidError(f"{path}: not a file avoid view shows; pass {KINDS}")
    return kind


def world_folders(path: Path, extra: list[Path]) -> list[Path]:
    """Where the worlds of ``path`` may be: the given folders, a run's worlds/ above it (an episode
    in <run>/<variant>/demos/, an eval in <run>/<variant>/eval/), the eval's own sources, avoid's worlds/."""
    here = path.parent if path.is_file() else path
    found = [*extra, *(p / "worlds" for p in here.parents[:3])]
    config = here / RESOLVED_CONFIG
    if config.is_file() and path.is_dir():
        cfg = load_config(config)
        found += [Path(s.replace("{run_dir}", cfg.run_dir)) for s in cfg.eval.worlds]
    caches = [Path(SUITE_WORLDS_CACHE), *(p / Path(SUITE_WORLDS_CACHE).name for p in here.parents[:4])]
    return [*found, *caches, REPO_WORLDS]


def world_files(folders: list[Path]):
    """Each world file in ``folders`` (a file itself, the ``*.yaml`` of a folder, or of the folders in
    it: a suite's world cache holds a folder per family) with its world, in order; files that are not
    worlds are passed over."""
    for folder in folders:
        if not folder.exists():
            continue
        inner = [folder] if folder.is_file() or any(folder.glob("*.yaml")) else sorted(folder.iterdir())
        for source in inner:
            files = [source] if source.is_file() else sorted(source.glob("*.yaml")) if source.is_dir() else []
            for f in files:
                if f.name == RESOLVED_CONFIG:
                    continue
                try:
                    yield f, load_world(f)
                except (AvoidError, WorldError):
                    continue  # something else: the next file may be the world


def worlds_by_name(folders: list[Path], wanted: set[str]) -> dict[str, World]:
    """The first world file of each wanted name found in ``folders`` (``world_files``); missing ones are left out."""
    out: dict[str, World] = {}
    for _, w in world_files(folders):
        if w.name in wanted and w.name not in out:
            out[w.name] = w
    return out


def run(
    path: Path, save: Path | None, spawn: bool, serve: bool, port: int, worlds: list[Path], checkpoint=None
) -> dict:
    """The recording of ``path`` (``kind_of``), to ``save``, a spawned viewer or a served web viewer;
    with ``checkpoint`` (episodes, demos folders and keystroke files) that network's class
    probabilities at every tick, from the clips it would have seen."""
    path = Path(path)
    if not path.exists():
        raise AvoidError(f"{path}: not found; pass {KINDS}")
    kind = kind_of(path)
    if checkpoint is not None and kind not in ("episode", "demos", "keys"):
        raise AvoidError(f"--checkpoint {checkpoint}: {kind} files keep paths, not frames; pass it with an episode")
    policy = load_policy(checkpoint, threads=1) if checkpoint is not None else None
    folder = path if path.is_dir() else path.parent
    name = path.stem if path.is_file() and kind in ("episode", "keys") else folder.resolve().name
    if kind == "keys":  # replayed first, so that a file that does not replay fails before a recording opens
        with tempfile.TemporaryDirectory(prefix="avoid-view-") as tmp:
            episode, world_file = replay_keys(path, worlds, Path(tmp))
            rec = rrd.open_recording(name, save, spawn, serve, port)
            # the episode lies in a temporary folder: its map is the world the replay flew
            summary = VIEWS["episode"](rec, episode, [world_file, *worlds], policy)
    else:
        rec = rrd.open_recording(name, save, spawn, serve, port)
        summary = VIEWS[kind](rec, path, worlds, policy)
    rec.flush()
    if save is not None:
        rec.disconnect()
    # the stream itself too: a served recording's relay lives as long as it does (the caller keeps it)
    return {"kind": kind, **summary, "recording": rec}


def config_near(path: Path) -> Config:
    """The config a file was made under: the run's config.yaml beside it or a level up (record writes
    one into its demos folder), else the defaults (the network's input size and clip length come from it)."""
    here = path if path.is_dir() else path.parent
    for folder in (here, here.parent):
        if (folder / RESOLVED_CONFIG).is_file():
            return load_config(folder / RESOLVED_CONFIG)
    return Config()


def replay_keys(path: Path, extra: list[Path], tmp: Path) -> tuple[Path, Path]:
    """The keystroke file flown again by ``avoid record --keys`` (the same replay, its checks included)
    in the world it names, found by name and content in the usual folders: the episode file and the
    world file."""
    keys = load_keys(path)
    for f, w in world_files(world_folders(path, extra)):
        if w.name == keys.world_name and w.sha256 == keys.world_sha256:
            record.run(config_near(path), f, tmp, keys_files=[str(path)], progress=False)
            return tmp / episode_file(0), f
    raise AvoidError(
        f"{path}: line 2: world '{keys.world_name}' (that content) not found; pass --worlds DIR that holds it"
    )


def network_input(path: Path | None, policy, cfg: Config | None = None) -> episodes.NetworkInput:
    """What the network reads (``episodes.NetworkInput``): the checkpoint's network where one is given,
    else the network that the config the file was made under (``config_near``), or ``cfg``, builds."""
    if policy is not None:
        model = getattr(policy, "model", None)  # an ensemble or an exported file: clips as they come
        return episodes.NetworkInput.of_model(model, policy.image_size, policy.clip_length)
    cfg = cfg or config_near(path)
    size, length = tuple(cfg.preprocess.image_size), cfg.preprocess.clip_length
    return episodes.NetworkInput.of_model(build_model(cfg.model, length, size), size, length)


def episode_tab(rec, arrays: dict, world, net, policy, prefix: str = "", name: str | None = None):
    """One episode logged under ``prefix`` as ``net`` reads it (with ``policy``: its class probabilities
    too) and the layout of its views: a demos folder's tab, or the whole recording's of a lone episode."""
    ticks = episodes.log_episode(rec, arrays, world, net, prefix=prefix)
    differs = episodes.log_probabilities(rec, policy, arrays, prefix) if policy is not None else None
    series = episodes.series_names(arrays, policy is not None)
    layout = rrd.layout(series, prefix=prefix, name=name, motion=bool(net.motion_lags))
    return {"ticks": ticks, "network_differs": differs}, layout


def _episode(rec, path: Path, worlds: list[Path], policy) -> dict:
    arrays = load_episode(path)
    name = arrays["meta"].get("world", "")
    world = worlds_by_name(world_folders(path, worlds), {name}).get(name)
    net = network_input(path, policy)
    rec.send_blueprint(rrd.blueprint(episodes.series_names(arrays, policy is not None), motion=bool(net.motion_lags)))
    summary, _ = episode_tab(rec, arrays, world, net, policy)
    return {**summary, "world_found": world is not None}


def _demos(rec, folder: Path, worlds: list[Path], policy) -> dict:
    """Every episode of a demos folder, each under its own name (``episode_00000/camera``, ...), a tab each."""
    files = sorted(folder.glob("episode_*.npz"))
    shape, layouts, ticks = network_input(folder, policy), [], 0
    names = {read_episode_meta(f).get("world", "") for f in files}  # the meta alone: the frames are read below
    found = worlds_by_name(world_folders(folder, worlds), names)
    for f in files:
        arrays = load_episode(f)
        world = found.get(arrays["meta"].get("world", ""))
        summary, layout = episode_tab(rec, arrays, world, shape, policy, prefix=f"{f.stem}/", name=f.stem)
        ticks += summary["ticks"]
        layouts.append(layout)
    rec.send_blueprint(rrd.tabs(layouts))
    return {"episodes": len(files), "ticks": ticks, "worlds_found": len(found)}


def _eval(rec, folder: Path, worlds: list[Path], _policy) -> dict:
    found = worlds_by_name(world_folders(folder, worlds), {r["world"] for r in evals.result_rows(folder)})
    rec.send_blueprint(rrd.blueprint(evals.SERIES, eval_folder=True))
    return {**evals.log_eval(rec, folder, found), "worlds_found": len(found)}


def _crashes(rec, path: Path, worlds: list[Path], _policy) -> dict:
    folder = path if path.is_dir() else path.parent
    found = worlds_by_name(world_folders(folder.parent, worlds), {c["world"] for c in crashes.read_crashes(folder)})
    rec.send_blueprint(crashes.blueprint())
    return {**crashes.log_crashes(rec, folder, found), "worlds_found": len(found)}


def _suite(rec, path: Path, worlds: list[Path], _policy) -> dict:
    report_path = path if path.is_file() else path / "suite.json"
    labels = [c["label"] for c in suites.read_report(report_path)["checkpoints"]]
    names = {r["world"] for lb in labels for f in suites.flight_folders(report_path, lb) for r in evals.result_rows(f)}
    found = worlds_by_name(world_folders(report_path, worlds), names)
    rec.send_blueprint(suites.blueprint(labels))
    return {**suites.log_suite(rec, report_path, found), "worlds_found": len(found)}


VIEWS = {"episode": _episode, "demos": _demos, "eval": _eval, "crashes": _crashes, "suite": _suite}
