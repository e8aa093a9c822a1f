"""The world format (load, validate, save) and the geometry the simulator and pilots share.

World file, format ``avoid.world`` version 3 (YAML, written by ``World.to_yaml``)::

    format: avoid.world
    version: 3                 # 3 with a moving obstacle, else 2 with an appearance field, else 1
    name: test_s0_000          # unique name; keystroke files refer to it
    kind: test                 # 'train' (arena for demonstrations) or 'test' (corridor to cross)
    seed: 0                    # generator seed, index and attempt it came from
    index: 0
    attempt: 0
    arena:
      length_m: 100.0          # x from the back wall (x=0) to the end wall (x=length_m)
      width_m: 10.0            # side walls at y = -width_m/2 and +width_m/2
      wall_height_m: 3.0
      ground_rgb: [0.55, 0.55, 0.55]   # colours are RGB in [0, 1]
      wall_rgb: [0.8, 0.8, 0.8]
      wall_texture: stripes    # v2, optional: 'checker', 'stripes' or 'noise' over the colour
      ground_texture: checker  # v2, optional
      light_direction: [1.0, -0.5, 0.8]   # v2, optional: towards the light; absent = PyBullet's default
    start: {x_m: 2.0, y_m: 0.0, heading_deg: 0.0}   # heading 0 looks down +x; positive turns left
    goal_x_m: 97.0             # crossing x = goal_x_m ends the episode as a success
    obstacles:                 # vertical prisms standing on the ground
    - {shape: cylinder, x_m: 9.1, y_m: -2.3, radius_m: 0.41, height_m: 2.6, rgb: [0.2, 0.2, 0.2]}
    - {shape: box, x_m: 14.0, y_m: 1.2, size_x_m: 0.8, size_y_m: 1.1, height_m: 2.4, rgb: [0.1, 0.1, 0.1]}
    - {shape: cylinder, ..., texture: checker}   # v2, optional: the pattern darkens the colour
    - {shape: cylinder, x_m: 30.0, y_m: -1.2, ..., motion: {y_lo_m: -3.5, y_hi_m: 3.5, speed_mps: 0.8, direction: 1}}
                               # v3, optional: back and forth along y (avoidcli/formats/motion.py);
                               # y_m is where it stands at time 0, direction (+1 up, -1 down) its way then
    generator: {...}           # the ArenaConfig it was generated with (informational)

Lengths are metres, angles degrees. Numbers are rounded to millimetres before the
world is checked and written, so the file is exactly the world that was checked, and
the same seed and config give the same bytes. A world's content hash (``World.sha256``)
is the SHA-256 of that canonical YAML.

Version 2 adds the optional appearance fields (textures, light direction) for the
robustness suite and appearance randomisation. A world that uses none of them is written
as version 1, byte for byte what earlier versions wrote, so old worlds keep their hashes;
this avoid reads both. Version 3 adds moving obstacles in the same way: a world with none is
written as before. A moving obstacle is where its path has it ``tick / control_hz`` seconds into
a flight; its file's ``x_m``, ``y_m`` (and so the start's clearance) are its place at time 0.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from avoidcli.errors import AvoidError
from avoidcli.formats.geometry import Geometry
from avoidcli.formats.header import check_header
from avoidcli.formats.motion import Motion, motion_from_dict
from avoidcli.util.fileio import read_yaml, sha256_bytes

_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml when present: 10x faster
WORLD_FORMAT = "avoid.world"
WORLD_VERSION = 3
READABLE_WORLD_VERSIONS = (1, 2, 3)
KINDS = ("train", "test")
# Sanity bounds a file must keep (a world outside them is a typo, not an experiment)
START_CLEARANCE_M = 0.5  # free space around the start pose: a drone placed closer crashes on its first tick
MAX_LENGTH_M, MAX_WIDTH_M, MAX_HEIGHT_M = 10_000.0, 1_000.0, 100.0
TEXTURES = ("checker", "stripes", "noise")  # patterns the renderer draws over a colour (sim/env.py)
NAME_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-")  # names become file names


class WorldError(AvoidError):
    pass


@dataclass
class Obstacle:
    shape: str  # 'cylinder' or 'box'
    x_m: float
    y_m: float
    height_m: float
    rgb: tuple[float, float, float]
    radius_m: float = 0.0  # cylinders
    size_x_m: float = 0.0  # boxes (axis-aligned)
    size_y_m: float = 0.0
    texture: str | None = None  # one of TEXTURES, or plain colour
    motion: Motion | None = None  # its path when it moves (version 3); y_m is then its y at time 0

    def y_at(self, t_s: float) -> float:
        """Its centre's y ``t_s`` seconds into a flight."""
        return self.y_m if self.motion is None else self.motion.y_at(self.y_m, t_s)

    @property
    def bounding_radius_m(self) -> float:
        if self.shape == "cylinder":
            return self.radius_m
        return 0.5 * math.hypot(self.size_x_m, self.size_y_m)

    def to_dict(self) -> dict:
        d: dict[str, Any] = {"shape": self.shape, "x_m": self.x_m, "y_m": self.y_m}
        if self.shape == "cylinder":
            d["radius_m"] = self.radius_m
        else:
            d["size_x_m"] = self.size_x_m
            d["size_y_m"] = self.size_y_m
        d["height_m"] = self.height_m
        d["rgb"] = list(self.rgb)
        if self.texture is not None:
            d["texture"] = self.texture
        if self.motion is not None:
            d["motion"] = self.motion.to_dict()
        return d


def _world_yaml(data: dict) -> str:
    """A world file's text from its ``to_dict`` (the bytes its sha256 is taken of)."""
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=200)


@dataclass
class World:
    name: str
    kind: str
    length_m: float
    width_m: float
    start_x_m: float
    start_y_m: float
    start_heading_deg: float
    goal_x_m: float
    obstacles: list[Obstacle] = field(default_factory=list)
    wall_height_m: float = 3.0
    ground_rgb: tuple[float, float, float] = (0.55, 0.55, 0.55)
    wall_rgb: tuple[float, float, float] = (0.8, 0.8, 0.8)
    wall_texture: str | None = None
    ground_texture: str | None = None
    light_direction: tuple[float, float, float] | None = None
    seed: int = 0
    index: int = 0
    attempt: int = 0
    generator: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ format
    @property
    def uses_appearance_fields(self) -> bool:
        """Whether the world needs format version 2 (textures or a light direction)."""
        return (
            self.wall_texture is not None
            or self.ground_texture is not None
            or self.light_direction is not None
            or any(o.texture is not None for o in self.obstacles)
        )

    @property
    def moving(self) -> bool:
        """Whether an obstacle moves (format version 3)."""
        return any(o.motion is not None for o in self.obstacles)

    def to_dict(self) -> dict:
        arena: dict[str, Any] = {
            "length_m": self.length_m,
            "width_m": self.width_m,
            "wall_height_m": self.wall_height_m,
            "ground_rgb": list(self.ground_rgb),
            "wall_rgb": list(self.wall_rgb),
        }
        for key in ("wall_texture", "ground_texture"):
            if getattr(self, key) is not None:
                arena[key] = getattr(self, key)
        if self.light_direction is not None:
            arena["light_direction"] = list(self.light_direction)
        return {
            "format": WORLD_FORMAT,
            "version": 3 if self.moving else 2 if self.uses_appearance_fields else 1,
            "name": self.name,
            "kind": self.kind,
            "seed": self.seed,
            "index": self.index,
            "attempt": self.attempt,
            "arena": arena,
            "start": {"x_m": self.start_x_m, "y_m": self.start_y_m, "heading_deg": self.start_heading_deg},
            "goal_x_m": self.goal_x_m,
            "obstacles": [o.to_dict() for o in self.obstacles],
            "generator": self.generator,
        }

    def to_yaml(self) -> str:
        return _world_yaml(self.to_dict())

    @property
    def sha256(self) -> str:
        """sha256 of the world file's bytes (``to_yaml``). PyYAML's emitter is slow (14 ms for a
        corridor, and eval asks for every world's digest many times), so the digest is kept with
        the JSON of ``to_dict`` it was made from, which is cheap to compare and changes whenever
        the world does (a world edited in place gets a new digest)."""
        d = self.to_dict()
        key = json.dumps(d, sort_keys=True)
        cached = self.__dict__.get("_sha256_cache")
        if cached is not None and cached[0] == key:
            return cached[1]
        digest = sha256_bytes(_world_yaml(d).encode())
        self.__dict__["_sha256_cache"] = (key, digest)
        return digest

    def geometry(self) -> "Geometry":
        return geometry_of(self)


# ---------------------------------------------------------------------- reading
def _num(d: dict, key: str, where: str, src: str, positive: bool = False) -> float:
    if key not in d:
        raise WorldError(f"{src}: missing field '{where}{key}'; add it (see the format in avoidcli/formats/world.py)")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise WorldError(f"{src}: field '{where}{key}' must be a number, got {v!r}")
    if positive and v <= 0:
        raise WorldError(f"{src}: field '{where}{key}' must be > 0, got {v!r}")
    return float(v)


def _rgb(d: dict, key: str, where: str, src: str) -> tuple[float, float, float]:
    v = d.get(key)
    if "grey" in d and key == "rgb" and v is None:  # a grey level is accepted as shorthand
        g = _num(d, "grey", where, src)
        v = [g, g, g]
    if not (
        isinstance(v, list)
        and len(v) == 3
        and all(isinstance(c, (int, float)) and not isinstance(c, bool) and 0 <= c <= 1 for c in v)
    ):
        raise WorldError(f"{src}: field '{where}{key}' must be [r, g, b] with each in [0, 1] (or 'grey: g'), got {v!r}")
    return (float(v[0]), float(v[1]), float(v[2]))


def _texture(d: dict, key: str, where: str, src: str) -> str | None:
    v = d.get(key)
    if v is not None and v not in TEXTURES:
        raise WorldError(f"{src}: field '{where}{key}' must be one of {', '.join(TEXTURES)} (or left out), got {v!r}")
    return v


def _light(arena: dict, src: str) -> tuple[float, float, float] | None:
    v = arena.get("light_direction")
    if v is None:
        return None
    if not (
        isinstance(v, list)
        and len(v) == 3
        and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in v)
        and any(v)
    ):
        raise WorldError(f"{src}: field 'arena.light_direction' must be [x, y, z], not all 0 (or left out), got {v!r}")
    return (float(v[0]), float(v[1]), float(v[2]))


def _count(d: dict, key: str, src: str) -> int:
    v = d.get(key, 0)
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 2**63:
        raise WorldError(f"{src}: field '{key}' must be an integer >= 0, got {v!r}")
    return v


def _at_most(v: float, limit: float, where: str, src: str) -> float:
    if v > limit:
        raise WorldError(f"{src}: field '{where}' is {v:g} m, more than the {limit:g} m a world may span; fix it")
    return v


def _mapping(d: Any, where: str, src: str) -> dict:
    if not isinstance(d, dict):
        raise WorldError(f"{src}: field '{where}' must be a mapping, got {type(d).__name__}")
    return d


def world_from_dict(data: Any, src: str) -> World:
    """A world file's data as a ``World``, every field checked (each error names the file and field)."""
    data = _mapping(data, "<top>", src)
    check_header(data, WORLD_FORMAT, READABLE_WORLD_VERSIONS, src, "regenerate it with 'avoid gen-world'", WorldError)
    for key in ("name", "kind"):
        if not isinstance(data.get(key), str) or not data.get(key):
            raise WorldError(f"{src}: field '{key}' must be a non-empty string")
    if len(data["name"]) > 100 or not set(data["name"]) <= NAME_CHARS:
        raise WorldError(
            f"{src}: field 'name' {data['name'][:40]!r} may hold only letters, digits, '_', '.' and '-' "
            "(at most 100): it names files"
        )
    if data["kind"] not in KINDS:
        raise WorldError(f"{src}: field 'kind' must be one of {KINDS}, got {data['kind']!r}")
    arena = _mapping(data.get("arena"), "arena", src)
    start = _mapping(data.get("start"), "start", src)
    length = _at_most(_num(arena, "length_m", "arena.", src, positive=True), MAX_LENGTH_M, "arena.length_m", src)
    width = _at_most(_num(arena, "width_m", "arena.", src, positive=True), MAX_WIDTH_M, "arena.width_m", src)
    raw_obs = data.get("obstacles", [])
    if not isinstance(raw_obs, list):
        raise WorldError(f"{src}: field 'obstacles' must be a list")
    obstacles = [_obstacle(o, i, length, width, src) for i, o in enumerate(raw_obs)]
    if "generator" in data and not isinstance(data["generator"], (dict, type(None))):
        raise WorldError(f"{src}: field 'generator' must be a mapping (or left out)")
    wall_height = _num(arena, "wall_height_m", "arena.", src, positive=True)
    world = World(
        name=data["name"],
        kind=data["kind"],
        length_m=length,
        width_m=width,
        wall_height_m=_at_most(wall_height, MAX_HEIGHT_M, "arena.wall_height_m", src),
        ground_rgb=_rgb(arena, "ground_rgb", "arena.", src),
        wall_rgb=_rgb(arena, "wall_rgb", "arena.", src),
        wall_texture=_texture(arena, "wall_texture", "arena.", src),
        ground_texture=_texture(arena, "ground_texture", "arena.", src),
        light_direction=_light(arena, src),
        start_x_m=_num(start, "x_m", "start.", src),
        start_y_m=_num(start, "y_m", "start.", src),
        start_heading_deg=_num(start, "heading_deg", "start.", src),
        goal_x_m=_num(data, "goal_x_m", "", src),
        obstacles=obstacles,
        seed=_count(data, "seed", src),
        index=_count(data, "index", src),
        attempt=_count(data, "attempt", src),
        generator=data.get("generator") or {},
    )
    _check_start_and_goal(world, src)
    return world


def _obstacle(o: Any, i: int, length: float, width: float, src: str) -> Obstacle:
    """``obstacles[i]`` of a world file, checked: its shape, its sizes (within the arena), inside the arena."""
    w = f"obstacles[{i}]."
    o = _mapping(o, w[:-1], src)
    shape = o.get("shape")
    if shape not in ("cylinder", "box"):
        raise WorldError(f"{src}: field '{w}shape' must be 'cylinder' or 'box', got {shape!r}")
    ob = Obstacle(
        shape=shape,
        x_m=_num(o, "x_m", w, src),
        y_m=_num(o, "y_m", w, src),
        height_m=_at_most(_num(o, "height_m", w, src, positive=True), MAX_HEIGHT_M, w + "height_m", src),
        rgb=_rgb(o, "rgb", w, src),
        texture=_texture(o, "texture", w, src),
    )
    if o.get("motion") is not None:
        ob.motion = motion_from_dict(o["motion"], ob.y_m, width / 2, w + "motion", src, WorldError)
    if shape == "cylinder":
        ob.radius_m = _at_most(_num(o, "radius_m", w, src, positive=True), width, w + "radius_m", src)
    else:
        ob.size_x_m = _at_most(_num(o, "size_x_m", w, src, positive=True), length, w + "size_x_m", src)
        ob.size_y_m = _at_most(_num(o, "size_y_m", w, src, positive=True), width, w + "size_y_m", src)
    if not (0 <= ob.x_m <= length and abs(ob.y_m) <= width / 2):
        raise WorldError(
            f"{src}: obstacles[{i}] stands at ({ob.x_m:g}, {ob.y_m:g}), outside the arena "
            f"(0 <= x_m <= {length:g}, |y_m| <= {width / 2:g}); move it inside or delete it"
        )
    return ob


def _check_start_and_goal(world: World, src: str) -> None:
    """The start inside the arena, facing the goal side, clear of every surface; the goal ahead of it."""
    length = world.length_m
    if not 0 < world.start_x_m < length:
        raise WorldError(
            f"{src}: field 'start.x_m' ({world.start_x_m:g}) must lie inside the arena "
            f"(0 < x < arena.length_m = {length:g})"
        )
    if not world.start_x_m < world.goal_x_m < length:
        raise WorldError(
            f"{src}: field 'goal_x_m' ({world.goal_x_m:g}) must lie ahead of the start (start.x_m = "
            f"{world.start_x_m:g}) and before the end wall (arena.length_m = {length:g}); move the goal"
        )
    if not abs(world.start_heading_deg) < 90:
        raise WorldError(
            f"{src}: field 'start.heading_deg' ({world.start_heading_deg:g}) must lie in (-90, 90): "
            "the drone starts facing the goal side"
        )
    start = (world.start_x_m, world.start_y_m)
    clear = geometry_of(world).point_distance(*start)
    if clear < START_CLEARANCE_M:
        alone = [geometry_of(replace(world, obstacles=[o])) for o in world.obstacles]
        near = [i for i, g in enumerate(alone) if g.point_distance(*start, walls=False) < START_CLEARANCE_M]
        what = f"obstacles[{near[0]}]" if near else "a wall"
        where = f"lies inside {what}" if clear < 0 else f"is {clear:.2f} m from {what}"
        raise WorldError(
            f"{src}: the start pose ({start[0]:g}, {start[1]:g}) {where}; keep at "
            f"least {START_CLEARANCE_M} m clear around it (move the start or the obstacle)"
        )


def geometry_of(world: World) -> Geometry:
    """The world's exact geometry: its obstacles sorted by x (cylinders and boxes) inside its walls,
    with their paths where any moves."""
    rows = [
        (o.x_m, o.y_m, o.radius_m, o.radius_m, o.radius_m)
        if o.shape == "cylinder"
        else (o.x_m, o.y_m, o.size_x_m / 2, o.size_y_m / 2, 0.0)
        for o in world.obstacles
    ]
    paths = [o.motion.row(o.y_m) if o.motion is not None else (0.0, o.y_m, 1.0, 0.0) for o in world.obstacles]
    order = sorted(range(len(rows)), key=lambda i: (rows[i], paths[i]))  # a static world: sorted(rows)
    shapes = np.array([rows[i] for i in order], dtype=np.float64).reshape(-1, 5)
    motion = np.array([paths[i] for i in order], dtype=np.float64).reshape(-1, 4) if world.moving else None
    return Geometry(shapes, -world.width_m / 2, world.width_m / 2, 0.0, world.length_m, motion)


def load_world(path: str | Path) -> World:
    path = Path(path)
    if not path.is_file():
        raise WorldError(f"{path}: world file not found; generate worlds with 'avoid gen-world --out {path.parent}'")
    data = read_yaml(
        path, "world file", "fix the syntax or regenerate it with 'avoid gen-world'", WorldError, _YAML_LOADER
    )
    return world_from_dict(data, str(path))


def load_worlds(source: str | Path, kind: str | None = None) -> list[World]:
    """Worlds from one file or a folder of ``*.yaml`` world files (sorted by name)."""
    source = Path(source)
    if source.is_file():
        worlds = [load_world(source)]
    elif source.is_dir():
        files = sorted(p for p in source.glob("*.yaml") if p.name != "config.yaml")
        worlds = [load_world(p) for p in files]
    else:
        raise WorldError(f"{source}: no such world file or folder; run 'avoid gen-world' first or pass --worlds DIR")
    if kind is not None:
        worlds = [w for w in worlds if w.kind == kind]
    if not worlds:
        raise WorldError(
            f"{source}: holds no {kind + ' ' if kind else ''}world files; run 'avoid gen-world --out {source}'"
        )
    names = [w.name for w in worlds]
    if len(set(names)) != len(names):
        raise WorldError(f"{source}: two world files share a name; world names must be unique")
    return worlds
