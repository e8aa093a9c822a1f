"""`avoid gen-world`: random worlds from a seed, each checked crossable before it is written.

Writes into the output folder::

    <out>/
      <name>.yaml      one world file per world (format: avoidcli/formats/world.py)
      <name>.png       its top-down picture (x to the right, goal line red, start arrow orange)
      manifest.json    format avoid.worlds v1: an index of the worlds in the folder, merged
                       across runs: name, kind, file, sha256, seed, index, attempt, number of
                       obstacles, and the scripted pilot's check flight (steps, min clearance)

How a world is drawn (placement, the crossability check, the appearance stream) is in
avoidcli/sim/worldgen.py, which the environment also draws from.
"""

from __future__ import annotations

import json
from pathlib import Path

from avoidcli.config import Config
from avoidcli.errors import AvoidError
from avoidcli.formats.header import check_header
from avoidcli.formats.world import KINDS
from avoidcli.sim.worldgen import generate_world
from avoidcli.util.fileio import failure_kind, loads_json, write_json, write_text
from avoidcli.util.paths import MANIFEST
from avoidcli.util.plots import topdown, write_png
from avoidcli.util.stats import wilson_interval

WORLDS_MANIFEST_FORMAT = "avoid.worlds"
WORLDS_MANIFEST_VERSION = 1


def draw_stats(rows: list[dict]) -> dict:
    """How gen-world's crossability filter acted on ``rows`` (run's rows).

    A world's accepted ``attempt`` counts the draws refused before it (the scripted pilot did
    not cross them). Two numbers follow: the share of all draws refused, and the scripted
    pilot's success on raw draws, the first draw of every index (the filter has not acted on
    those: they are what the generator makes), with its 95% Wilson interval."""

    refused = sum(r["attempt"] for r in rows)
    draws = refused + len(rows)
    first_crossed = sum(r["attempt"] == 0 for r in rows)
    return {
        "worlds": len(rows),
        "draws": draws,
        "refused": refused,
        "refused_share": refused / draws if draws else 0.0,
        "raw_draws": len(rows),
        "raw_crossed": first_crossed,
        "raw_success_rate": first_crossed / len(rows) if rows else 0.0,
        "raw_ci95": list(wilson_interval(first_crossed, len(rows))),
    }


def _manifest_entries(manifest_path: Path) -> dict[str, dict]:
    """The worlds an earlier run wrote into this folder (its manifest), by name: a folder holds them all."""
    if not manifest_path.is_file():
        return {}
    try:
        old = loads_json(manifest_path.read_text(), manifest_path)
        if isinstance(old, dict) and old.get("format") == WORLDS_MANIFEST_FORMAT:
            fix = "delete it or write the worlds into another folder"
            check_header(old, WORLDS_MANIFEST_FORMAT, WORLDS_MANIFEST_VERSION, manifest_path, fix)
            return {e["name"]: e for e in old.get("worlds", [])}
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise AvoidError(
            f"{manifest_path}: not a readable worlds manifest ({failure_kind(e)}); delete it and run gen-world again"
        ) from e
    return {}


def _manifest_row(gen, kind: str, name: str, seed: int, i: int, png_sha256: str) -> dict:
    world = gen.world
    return {
        "name": name,
        "kind": kind,
        "file": f"{name}.yaml",
        "sha256": world.sha256,
        "seed": seed,
        "png_sha256": png_sha256,
        "index": i,
        "attempt": world.attempt,
        "obstacles": len(world.obstacles),
        "length_m": world.length_m,
        "width_m": world.width_m,
        "check_steps": gen.check_steps,
        "check_min_clearance_m": round(gen.check_min_clearance_m, 3),
    }


def run(
    cfg: Config,
    out: str | Path,
    kinds: tuple[str, ...] = KINDS,
    count: int | None = None,
    seed: int | None = None,
    prefix: str | None = None,
    progress: bool = True,
) -> list[dict]:
    """Generate worlds into ``out``; return one summary row per world."""
    from tqdm import tqdm  # only long loops show progress

    out = Path(out)
    seed = cfg.gen_world.seed if seed is None else seed
    for k in kinds:
        if k not in KINDS:
            raise AvoidError(f"gen-world: unknown kind '{k}'; use one of {', '.join(KINDS)}")
    jobs = []
    for kind in kinds:
        n = count if count is not None else (cfg.gen_world.train_count if kind == "train" else cfg.gen_world.test_count)
        pre = prefix or f"{kind}_s{seed}"
        jobs += [(kind, f"{pre}_{i:03d}", i) for i in range(n)]
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / MANIFEST
    entries = _manifest_entries(manifest_path)
    rows = []
    for kind, name, i in tqdm(jobs, desc="gen-world", unit="world", disable=not progress):
        gen = generate_world(cfg, kind, name, seed, i)
        world = gen.world
        write_text(out / f"{name}.yaml", world.to_yaml())
        png = write_png(out / f"{name}.png", topdown(world)[0])
        row = _manifest_row(gen, kind, name, seed, i, png)
        entries[name] = row
        rows.append(row)
    write_json(
        manifest_path,
        {
            "format": WORLDS_MANIFEST_FORMAT,
            "version": WORLDS_MANIFEST_VERSION,
            "worlds": [entries[k] for k in sorted(entries)],
        },
    )
    return rows
