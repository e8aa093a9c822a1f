"""Eval's baselines: always-straight and the scripted pilot on eval's worlds, flown without a
camera, and their cache (``cached_baseline``): a baseline's flight depends on its world, the
simulator, the pilot and the code, never on the network, so a suite of checkpoints flies each
baseline once."""

from __future__ import annotations

import functools
import inspect
from pathlib import Path

from avoidcli.config import Config, to_dict
from avoidcli.formats.header import read_json
from avoidcli.formats.summaries import BASELINE_FORMAT, BASELINE_VERSION
from avoidcli.formats.world import World
from avoidcli.sim.lockstep import FlightRecord
from avoidcli.sim.pilots import ScriptedPilot, StraightPilot, fly_scripted
from avoidcli.util.fileio import write_json
from avoidcli.util.reuse import code_digest, json_digest, mismatch

BASELINE_CODE = ("avoidcli.sim.env", "avoidcli.sim.pilots")  # what flies a baseline, besides fly_baseline


def baseline_key(name: str, world: World, cfg: Config) -> dict:
    """What a baseline's flight depends on: the policy, the world's content, the simulator's
    config, (for the scripted pilot) its config, and the code that flies it (``fly_baseline``
    and the simulator and pilot modules, ``reuse.code_digest``); not the network, the variant
    or eval's options. Equal keys, equal flights: the flight is deterministic in these."""
    return {
        "policy": name,
        "world_sha256": world.sha256,
        "sim_sha256": json_digest(to_dict(cfg.sim)),
        "pilot_sha256": json_digest(to_dict(cfg.pilot)) if name == "scripted" else None,
        "code_sha256": _baseline_code(),
    }


@functools.lru_cache(maxsize=1)
def _baseline_code() -> str:
    return json_digest([code_digest(*BASELINE_CODE), inspect.getsource(_FLOWN_BY)])


def cached_baseline(name: str, world: World, canonical: bool, cfg: Config, cache: Path | None) -> FlightRecord:
    """``fly_baseline``, reusing a flight stored in ``cache`` under the same key (baseline_key).

    Each flight is one file ``<cache>/<policy>-<sha256 first 16 of the key without its code>.json``:
    format avoid.baseline-flight v1, key (policy, world_sha256, sim_sha256, pilot_sha256,
    code_sha256), world (name, for people), outcome, steps, min_clearance_m, actions,
    xy [[x_m, y_m] per tick]. A file whose key differs (other code, say) is flown again and
    overwritten. JSON keeps Python floats exactly, so a reused flight gives the bytes a new one gives."""

    if cache is None:
        return fly_baseline(name, world, canonical, cfg)
    key = baseline_key(name, world, cfg)
    path = Path(cache) / f"{name}-{json_digest({k: v for k, v in key.items() if k != 'code_sha256'})[:16]}.json"
    if path.is_file():
        stored = read_json(path, BASELINE_FORMAT, BASELINE_VERSION, f"delete {path}; eval flies it again")
        if mismatch(stored.get("key"), key) is None:
            rec = FlightRecord(
                world,
                name,
                canonical,
                xy=[tuple(p) for p in stored["xy"]],
                actions=stored["actions"],
                outcome=stored["outcome"],
                steps=stored["steps"],
            )
            rec.min_clearance_m = stored["min_clearance_m"]
            return rec
    rec = fly_baseline(name, world, canonical, cfg)
    write_json(
        path,
        {
            "format": BASELINE_FORMAT,
            "version": BASELINE_VERSION,
            "key": key,
            "world": world.name,
            "outcome": rec.outcome,
            "steps": rec.steps,
            "min_clearance_m": rec.min_clearance_m,
            "actions": [int(a) for a in rec.actions],
            "xy": [list(p) for p in rec.xy],
        },
    )
    return rec


def fly_baseline(name: str, world: World, canonical: bool, cfg: Config) -> FlightRecord:
    """Always-straight or the scripted pilot, without a camera (they do not look)."""
    pilot = ScriptedPilot(world, cfg.sim, cfg.pilot) if name == "scripted" else StraightPilot()
    flown = fly_scripted(world, cfg.sim, pilot)
    rec = FlightRecord(world, name, canonical, xy=flown.xy, actions=flown.actions, outcome=flown.outcome)
    rec.steps, rec.min_clearance_m = flown.flight.steps, flown.flight.min_clearance_m
    return rec


_FLOWN_BY = fly_baseline  # the function whose source is in the baselines' key (whatever the name is bound to later)
