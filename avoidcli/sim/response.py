"""The quadrotor's response to its commands, measured (``avoid dynamics``): what a person choosing
``sim.dynamics: quadrotor`` or tuning ``sim.quadrotor`` wants to see before flying a network.

Four manoeuvres, each flown by the body and its controller alone (``avoidcli.sim.quadrotor``, no world):

- ``hover``: 10 s at no speed in still air: how far the altitude strays;
- ``heading_step``: the heading reference stepped by ``STEP_DEG`` and held, at no speed, at
  ``sim.speed_mps`` and at twice it: the 10-90% rise in ticks, the ticks to 90%, the overshoot;
- ``paper_commands``: 15 ticks of left, then straight until the heading is back at 0, at
  ``sim.speed_mps``: the heading's largest lag behind its reference, and where the reference has moved
  at one rate for 5 ticks; the largest bank;
- ``gusts``: 20 s straight in a crosswind of ``GUST_MEAN_MPS`` gusting ``GUST_STD_MPS`` (``sim.wind``'s
  model, seed 0): how far the altitude and the line stray.

Written as ``response.json`` (format ``avoid.dynamics`` version 1: the sim section flown, the code's
commit, the machine (absent from files written before it was kept), and per manoeuvre its figures and
its series) and ``response.png`` (the series)."""

from __future__ import annotations

import copy
import math
from pathlib import Path

from avoidcli import LEFT, STRAIGHT
from avoidcli.config import SimConfig, to_dict
from avoidcli.sim.pose import Pose
from avoidcli.sim.quadrotor import Gusts, Quadrotor
from avoidcli.util.fileio import atomic_path
from avoidcli.util.provenance import code_provenance

FORMAT, VERSION = "avoid.dynamics", 1
STEP_DEG = 10.0
GUST_MEAN_MPS, GUST_STD_MPS = (0.0, 2.0), 1.0


def _quadrotor_sim(sim: SimConfig) -> SimConfig:
    """``sim`` with the quadrotor's dynamics, whatever its own say (a copy: the caller's is left as it is)."""
    flown = copy.deepcopy(sim)
    flown.dynamics = "quadrotor"
    return flown


def _body(sim: SimConfig) -> Quadrotor:
    return Quadrotor(_quadrotor_sim(sim))


def hover(sim: SimConfig) -> dict:
    body = _body(sim)
    body.reset(Pose(0.0, 0.0, 0.0), speed_mps=0.0)
    z = []
    for _ in range(int(10 * sim.control_hz)):
        body.tick(STRAIGHT, (0.0, 0.0))
        z.append(body.p[2] - sim.altitude_m)
    return {"altitude_error_max_m": max(abs(v) for v in z), "series": {"altitude_error_m": z}}


def heading_step(sim: SimConfig, speed_mps: float) -> dict:
    body = _body(sim)
    body.reset(Pose(0.0, 0.0, 0.0), speed_mps=speed_mps)
    body.heading_ref = math.radians(STEP_DEG)
    h = []
    for _ in range(int(2 * sim.control_hz)):
        body.tick(None, (0.0, 0.0))
        h.append(math.degrees(body.pose.heading_rad))
    t10 = next(i for i, v in enumerate(h) if v >= 0.1 * STEP_DEG)
    t90 = next(i for i, v in enumerate(h) if v >= 0.9 * STEP_DEG)
    return {
        "speed_mps": speed_mps,
        "rise_ticks": t90 - t10,
        "ticks_to_90": t90 + 1,
        "overshoot_pct": max(0.0, 100.0 * (max(h) - STEP_DEG) / STEP_DEG),
        "series": {"heading_deg": h},
    }


def paper_commands(sim: SimConfig) -> dict:
    body = _body(sim)
    body.reset(Pose(0.0, 0.0, 0.0))
    rates, lag, steady, bank, ref, heading = [], [], [], [], [], []
    commands = [LEFT] * 15
    while len(commands) < 15 + 60:
        commands.append(STRAIGHT)
    for command in commands:
        body.tick(command, (0.0, 0.0))
        rates.append(round(body.ref_rate, 9))
        lag.append(math.degrees(body.heading_ref - body.pose.heading_rad))
        if len(rates) >= 5 and len(set(rates[-5:])) == 1:
            steady.append(abs(lag[-1]))
        bank.append(math.degrees(body.pose.roll_rad))
        ref.append(math.degrees(body.heading_ref))
        heading.append(math.degrees(body.pose.heading_rad))
    return {
        "lag_max_deg": max(abs(v) for v in lag),
        "lag_steady_max_deg": max(steady),
        "bank_max_deg": max(abs(v) for v in bank),
        "series": {"heading_ref_deg": ref, "heading_deg": heading, "roll_deg": bank},
    }


def gusts(sim: SimConfig) -> dict:
    flown = _quadrotor_sim(sim)
    flown.wind.mean_mps, flown.wind.gust_std_mps = GUST_MEAN_MPS, GUST_STD_MPS
    body, wind = Quadrotor(flown), Gusts(flown, 0, 0)
    body.reset(Pose(0.0, 0.0, 0.0), wind=wind.at(0))
    z, y = [], []
    for t in range(int(20 * sim.control_hz)):
        body.tick(STRAIGHT, wind.at(t))
        z.append(body.p[2] - sim.altitude_m)
        y.append(body.p[1])
    return {
        "altitude_error_max_m": max(abs(v) for v in z),
        "line_error_max_m": max(abs(v) for v in y),
        "series": {"altitude_error_m": z, "line_error_m": y},
    }


def measure(sim: SimConfig, machine: dict | None = None) -> dict:
    """Every manoeuvre of the module docstring, flown under ``sim`` (its ``quadrotor`` section);
    ``machine`` (learn.hardware.machine_info, which sim does not import) says what ran it."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "code": code_provenance(),
        "machine": machine,
        "sim": to_dict(sim),
        "control_hz": sim.control_hz,
        "hover": hover(sim),
        "heading_step": [heading_step(sim, v) for v in (0.0, sim.speed_mps, 2 * sim.speed_mps)],
        "paper_commands": paper_commands(sim),
        "gusts": gusts(sim),
    }


def rows(result: dict) -> list[list[str]]:
    """The figures as table rows (manoeuvre, figure, value), for the console and the docs' block."""
    out = [["hover, 10 s", "altitude, largest error", f"{100 * result['hover']['altitude_error_max_m']:.2f} cm"]]
    for s in result["heading_step"]:
        where = f"heading step of {STEP_DEG:g} degrees at {s['speed_mps']:g} m/s"
        out += [
            [where, "rise, 10 to 90 per cent", f"{s['rise_ticks']} ticks"],
            [where, "to 90 per cent", f"{s['ticks_to_90']} ticks"],
            [where, "overshoot", f"{s['overshoot_pct']:.2f} per cent"],
        ]
    p = result["paper_commands"]
    where = "15 ticks of left, then straight"
    out += [
        [where, "heading behind its reference, largest", f"{p['lag_max_deg']:.2f} degrees"],
        [where, "the same, the reference at one rate for 5 ticks", f"{p['lag_steady_max_deg']:.2f} degrees"],
        [where, "bank, largest", f"{p['bank_max_deg']:.1f} degrees"],
    ]
    g = result["gusts"]
    where = f"20 s in a {GUST_MEAN_MPS[1]:g} m/s crosswind gusting {GUST_STD_MPS:g} m/s"
    out += [
        [where, "altitude, largest error", f"{100 * g['altitude_error_max_m']:.2f} cm"],
        [where, "off its line, largest", f"{g['line_error_max_m']:.2f} m"],
    ]
    return out


def plot(result: dict, path: Path) -> None:
    """The manoeuvres' series, one panel each (``response.png``)."""
    import matplotlib  # slow to import: only plotting needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # slow to import: only plotting needs it

    hz = result["control_hz"]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    a, b, c = axes
    for s in result["heading_step"]:
        h = s["series"]["heading_deg"]
        a.plot([(i + 1) / hz for i in range(len(h))], h, label=f"{s['speed_mps']:g} m/s")
    a.axhline(STEP_DEG, color="grey", ls=":", lw=1)
    a.set(title=f"heading step of {STEP_DEG:g} degrees", xlabel="s", ylabel="heading, degrees")
    a.legend(fontsize=7)
    p = result["paper_commands"]["series"]
    t = [(i + 1) / hz for i in range(len(p["heading_deg"]))]
    b.plot(t, p["heading_ref_deg"], color="grey", ls="--", label="reference")
    b.plot(t, p["heading_deg"], label="heading")
    b.plot(t, p["roll_deg"], label="bank")
    b.set(title="15 ticks of left, then straight", xlabel="s", ylabel="degrees")
    b.legend(fontsize=7)
    g = result["gusts"]["series"]
    t = [(i + 1) / hz for i in range(len(g["line_error_m"]))]
    c.plot(t, g["line_error_m"], label="off the line")
    c.plot(t, g["altitude_error_m"], label="altitude error")
    c.set(title="crosswind with gusts", xlabel="s", ylabel="m")
    c.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(Path(path)) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
