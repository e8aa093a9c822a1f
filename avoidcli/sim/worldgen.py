"""World generation: gen-world's recipe, one world from a seed and index, checked crossable.

``avoid gen-world`` (avoidcli/stages/gen_world.py) writes these worlds into a folder;
``AvoidEnv`` with no world file draws them on each reset. Both call ``generate_world``, so
the env's world of index ``s`` is byte for byte gen-world's.

Obstacle placement: the count is ``obstacle_density`` per 100 m^2 of the obstacle zone
(from ``start_clear_m`` ahead of the start to the goal line); positions and sizes are
drawn uniformly from the ranges in the config, rejecting any candidate that would leave
less than ``min_gap_m`` between obstacles or ``wall_gap_m`` to a wall. The finished world
is flown by the scripted pilot without a camera; if it does not reach the goal line, the
world is drawn again with the next attempt number, up to ``max_attempts``.

Randomised appearance and density (``ArenaConfig.randomises_appearance``: grey ranges for
walls and ground, textures, light direction, a density range) are drawn from a second
stream, rng seed [seed, kind, index, attempt, 1], so a config without them gives exactly
the worlds it always gave. Moving obstacles (``moving_share``, ``moving_speed_mps``: which move,
how fast, which way at time 0; ``draw_motion``) come from a third, [seed, kind, index, attempt, 2],
for the same reason; the crossability check then flies the scripted pilot against them as they move.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from avoidcli.config import ArenaConfig, Config, SimConfig, apply_overrides, from_dict, grey_range, load_config, to_dict
from avoidcli.formats.motion import Motion
from avoidcli.formats.world import KINDS, TEXTURES, Obstacle, World, WorldError, world_from_dict
from avoidcli.sim.env import AvoidEnv
from avoidcli.sim.pilots import ScriptedPilot, fly_scripted

KIND_IDS = {"train": 1, "test": 2}
MIN_PATH_M = 1.0  # a moving obstacle's shortest path: one hemmed in more closely stands still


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
        ob = _candidate(arena, rng)
        y_room = half_w - arena.wall_gap_m - _half_y(ob)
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
        name=name,
        kind=kind,
        length_m=_mm(arena.length_m),
        width_m=_mm(arena.width_m),
        wall_height_m=_mm(arena.wall_height_m),
        ground_rgb=g(grey_range(arena.ground_grey)[0]),
        wall_rgb=g(grey_range(arena.wall_grey)[0]),
        start_x_m=_mm(arena.start_x_m),
        start_y_m=0.0,
        start_heading_deg=0.0,
        goal_x_m=_mm(goal_x),
        obstacles=placed,
        seed=seed,
        index=index,
        attempt=attempt,
        generator=generator_record(arena),
        light_direction=tuple(_mm(c) for c in arena.light_direction) if arena.light_direction else None,
    )
    if look is not None:
        draw_appearance(world, arena, look)
    if arena.moving_share > 0:  # a third stream of its own, so that worlds without motion keep their bytes
        draw_motion(world, arena, np.random.default_rng([seed, KIND_IDS[kind], index, attempt, 2]))
    return world


def _candidate(arena: ArenaConfig, rng: np.random.Generator) -> Obstacle:
    """One obstacle's shape, size and grey drawn from ``rng`` (placed at the origin)."""
    is_box = rng.random() < arena.box_fraction
    height = _mm(rng.uniform(*arena.obstacle_height_m))
    g = _mm(rng.uniform(*arena.obstacle_grey))
    if is_box:
        sx, sy = _mm(rng.uniform(*arena.box_side_m)), _mm(rng.uniform(*arena.box_side_m))
        return Obstacle("box", 0.0, 0.0, height, (g, g, g), size_x_m=sx, size_y_m=sy)
    return Obstacle("cylinder", 0.0, 0.0, height, (g, g, g), radius_m=_mm(rng.uniform(*arena.cylinder_radius_m)))


def _half_y(o: Obstacle) -> float:
    return o.radius_m if o.shape == "cylinder" else o.size_y_m / 2


def _half_x(o: Obstacle) -> float:
    return o.radius_m if o.shape == "cylinder" else o.size_x_m / 2


def draw_motion(world: World, arena: ArenaConfig, rng: np.random.Generator) -> None:
    """Set ``moving_share`` of the world's obstacles moving (in place), drawn from ``rng``: which, their
    speeds and their directions at time 0, always in that order and for every obstacle, so that changing
    the share does not reshuffle the speeds. Each path runs along y through the obstacle's placed
    position, as far as the walls (``wall_gap_m``) and the obstacles beside it allow: any obstacle whose
    x extent comes within ``min_gap_m`` of its own bounds it, by its whole path where that one moves too,
    so no two obstacles ever come closer than the placement allowed. Obstacles stay at their x, so
    the zone ahead of the start stays clear."""
    obs = world.obstacles
    order = rng.permutation(len(obs))
    speeds = rng.uniform(*arena.moving_speed_mps, size=len(obs))
    directions = np.where(rng.random(len(obs)) < 0.5, 1, -1)
    count = int(round(arena.moving_share * len(obs)))
    for i in sorted(order[:count].tolist()):
        o = obs[i]
        lo, hi = _free_path(world, i, arena)
        if hi - lo >= MIN_PATH_M:
            o.motion = Motion(_mm(lo), _mm(hi), _mm(speeds[i]), int(directions[i]))


def _free_path(world: World, i: int, arena: ArenaConfig) -> tuple[float, float]:
    """The y interval obstacle ``i``'s centre may sweep (see ``draw_motion``)."""
    o = world.obstacles[i]
    reach = world.width_m / 2 - arena.wall_gap_m - _half_y(o)
    lo, hi = -reach, reach
    for j, p in enumerate(world.obstacles):
        if j == i or abs(p.x_m - o.x_m) >= _half_x(o) + _half_x(p) + arena.min_gap_m:
            continue  # apart along x by more than the gap: they never come close, whatever y they have
        p_lo, p_hi = (p.motion.y_lo_m, p.motion.y_hi_m) if p.motion is not None else (p.y_m, p.y_m)
        keep = _half_y(o) + _half_y(p) + arena.min_gap_m
        if p_hi + keep <= o.y_m:
            lo = max(lo, p_hi + keep)
        elif p_lo - keep >= o.y_m:
            hi = min(hi, p_lo - keep)
        else:  # o starts within another's sweep: it stands still
            return o.y_m, o.y_m
    return lo, hi


# ArenaConfig fields added with the appearance and density draws: a world records them only when
# they are set, so the worlds of a config without them keep their bytes (and hashes)
_LATER_FIELDS = {
    "obstacle_density_max": 0.0,
    "texture_prob": 0.0,
    "wall_texture_prob": 0.0,
    "light_direction": None,
    "light_random": False,
}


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
        world.light_direction = (
            _mm(np.cos(azimuth) * np.cos(elevation)),
            _mm(np.sin(azimuth) * np.cos(elevation)),
            _mm(np.sin(elevation)),
        )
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
    # Crossable with the drone turning the tick it is told: a world is its geometry, the same file
    # whatever latency is flown in it (eval's scripted baseline, which plans through the delay,
    # measures what latency costs it)
    sim = replace(cfg.sim, latency_ticks=0)
    for attempt in range(cfg.gen_world.max_attempts):
        world = place_world(arena, kind, name, seed, index, attempt)
        world_from_dict(world.to_dict(), f"gen-world: world '{name}'")  # never write a world the loader refuses
        flight = fly_scripted(world, sim, ScriptedPilot(world, sim, cfg.pilot)).flight
        if flight.outcome == "success":
            return GeneratedWorld(world, flight.steps, flight.min_clearance_m)
    raise WorldError(
        f"gen-world: world '{name}' (seed {seed}, index {index}) was not crossable in "
        f"{cfg.gen_world.max_attempts} attempts; lower gen_world.{kind}.obstacle_density or "
        f"raise gen_world.{kind}.min_gap_m or gen_world.max_attempts"
    )


def make_env(
    world: World | str | None = None,
    sim: SimConfig | None = None,
    render_mode: str | None = None,
    *,
    config: Config | str | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    kind: str = "test",
    start_jitter: tuple[float, float] | None = None,
    channels_first: bool = False,
) -> AvoidEnv:
    """``avoid/Avoid-v0``'s entry point: the env of ``world``, or with none, one that draws gen-world's
    world of index ``s`` of ``kind`` on ``reset(seed=s)``, from ``config`` (a Config or a config file;
    the defaults without one) with ``overrides`` over it. The simulator is ``sim`` or the config's, and
    ``expert_command()`` asks the config's scripted pilot."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    source = "avoid/Avoid-v0 overrides"
    if isinstance(config, Config):
        recipe = from_dict(Config, apply_overrides(to_dict(config), list(overrides), source), source)
    else:
        recipe = load_config(config, list(overrides) or None)

    def expert(w: World, s: SimConfig) -> ScriptedPilot:  # the config's scripted pilot, on the world flown
        return ScriptedPilot(w, s, recipe.pilot)

    if world is not None:
        return AvoidEnv(
            world,
            sim or recipe.sim,
            render_mode,
            start_jitter=start_jitter,
            channels_first=channels_first,
            expert=expert,
        )

    def world_of(index: int) -> World:
        seed = recipe.gen_world.seed
        return generate_world(recipe, kind, f"{kind}_s{seed}_{index:03d}", seed, index).world

    return AvoidEnv(
        None,
        sim or recipe.sim,
        render_mode,
        world_source=world_of,
        start_jitter=start_jitter,
        channels_first=channels_first,
        expert=expert,
    )
