"""`avoid view PATH`: which kind of file PATH is, the worlds it was flown in, and its recording."""

from __future__ import annotations

from pathlib import Path

from avoidcli.config import Config, load_config
from avoidcli.errors import AvoidError
from avoidcli.formats.world import World, WorldError, load_worlds
from avoidcli.util.paths import REPO_WORLDS, RESOLVED_CONFIG

from . import episodes, evals, rrd

KINDS = "an episode file (.npz), or an eval folder (results.jsonl, trajectories.npz)"


def kind_of(path: Path) -> str:
    if path.is_file() and path.suffix == ".npz":
        return "episode"
    if path.is_dir() and (path / "results.jsonl").is_file() and (path / "trajectories.npz").is_file():
        return "eval"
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
    return [*found, REPO_WORLDS]


def worlds_by_name(folders: list[Path], wanted: set[str]) -> dict[str, World]:
    """The first world file of each wanted name found in ``folders`` (missing ones are left out)."""
    out: dict[str, World] = {}
    for folder in folders:
        if not folder.exists():
            continue
        try:
            for w in load_worlds(folder):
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
    rec = rrd.open_recording(path.stem if kind == "episode" else path.name, save, spawn, serve, port)
    if kind == "episode":
        arrays = episodes.episode_arrays(path)
        name = arrays["meta"].get("world", "")
        world = worlds_by_name(world_folders(path, worlds), {name}).get(name)
        rec.send_blueprint(rrd.blueprint(episodes.series_names(arrays)))
        ticks = episodes.log_episode(rec, arrays, world, cfg.preprocess.image_size, cfg.preprocess.clip_length)
        summary = {"kind": kind, "ticks": ticks, "world_found": world is not None}
    else:
        rows, _, _ = evals.read_eval(path)
        found = worlds_by_name(world_folders(path, worlds), {r["world"] for r in rows})
        rec.send_blueprint(rrd.blueprint(evals.SERIES, eval_folder=True))
        summary = {"kind": kind, **evals.log_eval(rec, path, found), "worlds_found": len(found)}
    rec.flush()
    if save is not None:
        rec.disconnect()
    return summary
