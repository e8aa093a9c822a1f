"""`avoid view PATH`: which kind of file PATH is, the worlds it was flown in, and its recording."""

from __future__ import annotations

from pathlib import Path

from avoidcli.config import Config, load_config
from avoidcli.errors import AvoidError
from avoidcli.formats.episode import load_episode
from avoidcli.formats.world import World, WorldError, load_worlds
from avoidcli.util.paths import REPO_WORLDS, RESOLVED_CONFIG, SUITE_WORLDS_CACHE

from . import episodes, evals, rrd, suites

KINDS = "an episode file (.npz), an eval folder (results.jsonl, trajectories.npz) or a suite report (suite.json)"


def kind_of(path: Path) -> str:
    if path.is_file() and path.suffix == ".npz":
        return "episode"
    if path.is_dir() and (path / "results.jsonl").is_file() and (path / "trajectories.npz").is_file():
        return "eval"
    if (path.is_file() and path.name == "suite.json") or (path.is_dir() and (path / "suite.json").is_file()):
        return "suite"
    raise AvoidError(f"{path}: not a file avoid view shows; pass {KINDS}")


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


def worlds_by_name(folders: list[Path], wanted: set[str]) -> dict[str, World]:
    """The first world file of each wanted name found in ``folders``, or in the folders in them (a
    suite's world cache holds a folder per family); missing ones are left out."""
    out: dict[str, World] = {}
    for folder in folders:
        if not folder.exists():
            continue
        inner = [folder] if folder.is_file() or any(folder.glob("*.yaml")) else sorted(folder.iterdir())
        for source in inner:
            try:
                for w in load_worlds(source):
                    if w.name in wanted and w.name not in out:
                        out[w.name] = w
            except WorldError:
                continue  # a folder of something else: the next one may hold the worlds
    return out


def run(path: Path, save: Path | None, spawn: bool, serve: bool, port: int, worlds: list[Path]) -> dict:
    """The recording of ``path`` (``kind_of``), to ``save``, a spawned viewer or a served web viewer."""
    path = Path(path)
    if not path.exists():
        raise AvoidError(f"{path}: not found; pass {KINDS}")
    kind = kind_of(path)
    cfg = Config()
    rec = rrd.open_recording(
        path.stem if kind == "episode" else path.resolve().parent.name if path.is_file() else path.name,
        save,
        spawn,
        serve,
        port,
    )
    if kind == "episode":
        arrays = load_episode(path)
        name = arrays["meta"].get("world", "")
        world = worlds_by_name(world_folders(path, worlds), {name}).get(name)
        rec.send_blueprint(rrd.blueprint(episodes.series_names(arrays)))
        ticks = episodes.log_episode(rec, arrays, world, cfg.preprocess.image_size, cfg.preprocess.clip_length)
        summary = {"kind": kind, "ticks": ticks, "world_found": world is not None}
    elif kind == "eval":
        found = worlds_by_name(world_folders(path, worlds), {r["world"] for r in evals.result_rows(path)})
        rec.send_blueprint(rrd.blueprint(evals.SERIES, eval_folder=True))
        summary = {"kind": kind, **evals.log_eval(rec, path, found), "worlds_found": len(found)}
    else:
        report_path = path if path.is_file() else path / "suite.json"
        labels = [c["label"] for c in suites.read_report(report_path)["checkpoints"]]
        names = {
            r["world"] for lb in labels for f in suites.flight_folders(report_path, lb) for r in evals.result_rows(f)
        }
        found = worlds_by_name(world_folders(report_path, worlds), names)
        rec.send_blueprint(suites.blueprint(labels))
        summary = {"kind": kind, **suites.log_suite(rec, report_path, found), "worlds_found": len(found)}
    rec.flush()
    if save is not None:
        rec.disconnect()
    return summary
