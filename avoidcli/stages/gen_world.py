"""`avoid gen-world`: random worlds from a seed, each checked crossable before it is written.

Writes into the output folder::

    <out>/
      <name>.yaml      one world file per world (format: avoidcli/formats/world.py)
      <name>.png       its top-down picture (x to the right, goal line red, start arrow orange)
      manifest.json    format avoid.worlds v1: an index of the worlds in the folder, merged
                       across runs: name, kind, file, sha256, seed, index, attempt, number of
                       obstacles, and the scripted pilot's check flight (steps, min clearance)

Obstacle placement: the count is ``obstacle_density`` per 100 m^2 of the obstacle zone
(from ``start_clear_m`` ahead of the start to the goal line); positions and sizes are
drawn uniformly from the ranges in the config, rejecting any candidate that would leave
less than ``min_gap_m`` between obstacles or ``wall_gap_m`` to a wall. The finished world
is flown by the scripted pilot without a camera; if it does not reach the goal line, the
world is drawn again with the next attempt number, up to ``max_attempts``.

Randomised appearance and density (``ArenaConfig.randomises_appearance``: grey ranges for
walls and ground, textures, light direction, a density range) are drawn from a second
stream, rng seed [seed, kind, index, attempt, 1], so a config without them gives exactly
the worlds it always gave.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avoidcli.config import ArenaConfig, Config, grey_range, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.header import check_header
from avoidcli.formats.world import KINDS, TEXTURES, Obstacle, World, WorldError, world_from_dict
from avoidcli.sim.pilots import fly_without_camera
from avoidcli.util.fileio import failure_kind, loads_json, write_json, write_text
from avoidcli.util.paths import MANIFEST
from avoidcli.util.plots import topdown, write_png
from avoidcli.util.stats import wilson_interval

WORLDS_MANIFEST_FORMAT = "avoid.worlds"
WORLDS_MANIFEST_VERSION = 1
KIND_IDS = {"train": 1, "test": 2}


def _mm(v: float) -> float:
    return round(float(v), 3)


def place_world(arena: ArenaConfig, kind: str, name: str, seed: int, index: int, attempt: int) -> World:
    """Draw one world (not yet checked crossable) from rng seed [seed, kind, index, attempt]."""
    rng = np.random.default_rng([seed, KIND_IDS[kind], index, attempt])
    # Everything a plain config does not draw comes from its own stream (see the module docstring)
    look = np.random.default_rng([seed, KIND_IDS[kind], index, attempt, 1]) if arena.randomises_appearance else None
    goal_x = arena.length_m - arena.goal_margin_m
    x_lo = arena.start_x_m + arena.start_clear_m
    x_hi = goal_x - 0.5
    half_w = arena.width_m / 2
    density = arena.obstacle_density
    if look is not None and arena.obstacle_density_max > arena.obstacle_density:
        density = float(look.uniform(arena.obstacle_density, arena.obstacle_density_max))
    n_target = int(round(density * (x_hi - x_lo) * arena.width_m / 100.0))
    placed: list[Obstacle] = []
    for _ in range(200 * max(n_target, 1)):
        if len(placed) >= n_target:
            break
        is_box = rng.random() < arena.box_fraction
        height = _mm(rng.uniform(*arena.obstacle_height_m))
        g = _mm(rng.uniform(*arena.obstacle_grey))
        if is_box:
            sx, sy = _mm(rng.uniform(*arena.box_side_m)), _mm(rng.uniform(*arena.box_side_m))
            ob = Obstacle("box", 0.0, 0.0, height, (g, g, g), size_x_m=sx, size_y_m=sy)
            y_room = half_w - arena.wall_gap_m - sy / 2
        else:
            r = _mm(rng.uniform(*arena.cylinder_radius_m))
            ob = Obstacle("cylinder", 0.0, 0.0, height, (g, g, g), radius_m=r)
            y_room = half_w - arena.wall_gap_m - r
        if y_room <= 0:
            continue
        ob.x_m = _mm(rng.uniform(x_lo, x_hi))
        ob.y_m = _mm(rng.uniform(-y_room, y_room))
        R = ob.bounding_radius_m
        if all(np.hypot(ob.x_m - o.x_m, ob.y_m - o.y_m) - R - o.bounding_radius_m >= arena.min_gap_m for o in placed):
            placed.append(ob)
    placed.sort(key=lambda o: (o.x_m, o.y_m))
    g = lambda v: (_mm(v), _mm(v), _mm(v))  # noqa: E731
    world = World(
        name=name, kind=kind, length_m=_mm(arena.length_m), width_m=_mm(arena.width_m),
        wall_height_m=_mm(arena.wall_height_m), ground_rgb=g(grey_range(arena.ground_grey)[0]),
        wall_rgb=g(grey_range(arena.wall_grey)[0]),
        start_x_m=_mm(arena.start_x_m), start_y_m=0.0, start_heading_deg=0.0, goal_x_m=_mm(goal_x),
        obstacles=placed, seed=seed, index=index, attempt=attempt, generator=generator_record(arena),
        light_direction=tuple(_mm(c) for c in arena.light_direction) if arena.light_direction else None,
    )
    if look is not None:
        draw_appearance(world, arena, look)
    return world


# ArenaConfig fields added with the appearance and density draws: a world records them only when
# they are set, so the worlds of a config without them keep their bytes (and hashes)
_LATER_FIELDS = {"obstacle_density_max": 0.0, "texture_prob": 0.0, "wall_texture_prob": 0.0,
                 "light_direction": None, "light_random": False}


def generator_record(arena: ArenaConfig) -> dict:
    """The ArenaConfig a world was drawn from, as its file's ``generator`` field."""
    return {k: v for k, v in to_dict(arena).items() if k not in _LATER_FIELDS or v != _LATER_FIELDS[k]}


def draw_appearance(world: World, arena: ArenaConfig, look: np.random.Generator) -> None:
    """Greys of walls and ground, textures and light direction drawn from ``look`` (in place).
    The draws are made in a fixed order whatever the config, so that changing one range does
    not reshuffle the others."""
    g = lambda v: (_mm(v), _mm(v), _mm(v))  # noqa: E731
    world.ground_rgb = g(look.uniform(*grey_range(arena.ground_grey)))
    world.wall_rgb = g(look.uniform(*grey_range(arena.wall_grey)))
    surface_textured = look.random(2) < arena.wall_texture_prob  # walls, ground
    surface_kinds = look.integers(len(TEXTURES), size=2)
    world.wall_texture = TEXTURES[surface_kinds[0]] if surface_textured[0] else None
    world.ground_texture = TEXTURES[surface_kinds[1]] if surface_textured[1] else None
    azimuth, elevation = look.uniform(0, 2 * np.pi), np.radians(look.uniform(20, 80))
    if arena.light_random:
        world.light_direction = (_mm(np.cos(azimuth) * np.cos(elevation)), _mm(np.sin(azimuth) * np.cos(elevation)),
                                 _mm(np.sin(elevation)))
    textured = look.random(len(world.obstacles)) < arena.texture_prob
    kinds = look.integers(len(TEXTURES), size=len(world.obstacles))
    for o, t, k in zip(world.obstacles, textured, kinds):
        o.texture = TEXTURES[k] if t else None


@dataclass
class GeneratedWorld:
    world: World
    check_steps: int
    check_min_clearance_m: float


def generate_world(cfg: Config, kind: str, name: str, seed: int, index: int) -> GeneratedWorld:
    """A crossable world, or a WorldError after ``max_attempts`` uncrossable draws."""
    arena = cfg.gen_world.train if kind == "train" else cfg.gen_world.test
    for attempt in range(cfg.gen_world.max_attempts):
        world = place_world(arena, kind, name, seed, index, attempt)
        world_from_dict(world.to_dict(), f"gen-world: world '{name}'")  # never write a world the loader refuses
        flight = fly_without_camera(world, cfg.sim, cfg.pilot)
        if flight.outcome == "success":
            return GeneratedWorld(world, flight.steps, flight.min_clearance_m)
    raise WorldError(
        f"gen-world: world '{name}' (seed {seed}, index {index}) was not crossable in "
        f"{cfg.gen_world.max_attempts} attempts; lower gen_world.{kind}.obstacle_density or "
        f"raise gen_world.{kind}.min_gap_m or gen_world.max_attempts")


def draw_stats(rows: list[dict]) -> dict:
    """How gen-world's crossability filter acted on ``rows`` (run's rows).

    A world's accepted ``attempt`` counts the draws refused before it (the scripted pilot did
    not cross them). Two numbers follow: the share of all draws refused, and the scripted
    pilot's success on raw draws, the first draw of every index (the filter has not acted on
    those: they are what the generator makes), with its 95% Wilson interval."""

    refused = sum(r["attempt"] for r in rows)
    draws = refused + len(rows)
    first_crossed = sum(r["attempt"] == 0 for r in rows)
    return {"worlds": len(rows), "draws": draws, "refused": refused,
            "refused_share": refused / draws if draws else 0.0,
            "raw_draws": len(rows), "raw_crossed": first_crossed,
            "raw_success_rate": first_crossed / len(rows) if rows else 0.0,
            "raw_ci95": list(wilson_interval(first_crossed, len(rows)))}


def run(cfg: Config, out: str | Path, kinds: tuple[str, ...] = KINDS, count: int | None = None,
        seed: int | None = None, prefix: str | None = None, progress: bool = True) -> list[dict]:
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
    entries: dict[str, dict] = {}
    if manifest_path.is_file():
        try:
            text = manifest_path.read_text()
            old = loads_json(text, manifest_path)
            if isinstance(old, dict) and old.get("format") == WORLDS_MANIFEST_FORMAT:
                check_header(old, WORLDS_MANIFEST_FORMAT, WORLDS_MANIFEST_VERSION, manifest_path,
                             "delete it or write the worlds into another folder")
                entries = {e["name"]: e for e in old.get("worlds", [])}
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise AvoidError(f"{manifest_path}: not a readable worlds manifest ({failure_kind(e)}); delete it and run "
                             "gen-world again") from e
    rows = []
    for kind, name, i in tqdm(jobs, desc="gen-world", unit="world", disable=not progress):
        gen = generate_world(cfg, kind, name, seed, i)
        world = gen.world
        write_text(out / f"{name}.yaml", world.to_yaml())
        png = write_png(out / f"{name}.png", topdown(world)[0])
        row = {"name": name, "kind": kind, "file": f"{name}.yaml", "sha256": world.sha256, "seed": seed,
               "png_sha256": png,
               "index": i, "attempt": world.attempt, "obstacles": len(world.obstacles),
               "length_m": world.length_m, "width_m": world.width_m,
               "check_steps": gen.check_steps, "check_min_clearance_m": round(gen.check_min_clearance_m, 3)}
        entries[name] = row
        rows.append(row)
    write_json(manifest_path, {"format": WORLDS_MANIFEST_FORMAT, "version": WORLDS_MANIFEST_VERSION,
                               "worlds": [entries[k] for k in sorted(entries)]})
    return rows
