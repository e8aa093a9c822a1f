"""`--rerun` on the stages: what they fly logged as they finish it, into the entities ``avoid view``
gives their files afterwards. `avoid eval --rerun`: each flight (``LiveEval``, the ``world`` timeline
in the order the worlds first come, eval's order); `avoid record --rerun` and `avoid dagger --rerun`:
each episode once its file is written (``LiveEpisodes``). Both only read what the stage hands them:
the stage's files are the same bytes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from avoidcli.formats.episode import load_episode
from avoidcli.util.paths import DEMOS_DIR

from . import episodes, evals, rrd
from .view import episode_tab, network_input, world_folders, worlds_by_name


class LiveStream:
    """What the live streams share: their recording, finished by ``close`` once the stage is done."""

    rec: rr.RecordingStream

    def close(self) -> None:
        """The recording finished (a file: its footer written)."""
        self.rec.flush()
        self.rec.disconnect()


class LiveEval(LiveStream):
    """A callable for ``eval.run(on_flights=...)``: each finished flight (a ``FlightRecord``) logged."""

    def __init__(self, rec: rr.RecordingStream, sim_dt: float):
        self.rec, self.sim_dt = rec, sim_dt
        self.index: dict[str, int] = {}
        self.flights = 0
        rec.send_blueprint(rrd.blueprint(evals.SERIES, eval_folder=True))

    def __call__(self, records: list) -> None:
        for r in records:
            name = r.world.name
            first = name not in self.index
            i = self.index.setdefault(name, len(self.index))
            self.rec.set_time("world", sequence=i)
            if first:
                rrd.log_world(self.rec, r.world, "map", static=False)
            xy = np.array(r.xy, np.float32).reshape(-1, 2)
            evals.policy_flight(self.rec, r.row(self.sim_dt), xy, "")
            if r.policy == "network":  # where it crashed (forensics names the obstacle hit only at the end)
                crash = {"crash_xy": xy[-1].tolist()} if r.outcome == "crash" else None
                evals.crash_point(self.rec, crash, r.world, "")
            self.flights += 1
        self.rec.flush()


class LiveEpisodes(LiveStream):
    """A callable for ``record.run(on_episode=...)`` (and DAgger's rounds): each episode file, once
    written, logged as ``avoid view`` logs a demos folder's (its entities under its name relative
    to ``root``, a tab each; the blueprint sent again with every new tab)."""

    def __init__(self, rec: rr.RecordingStream, root: Path, cfg, worlds: list[Path]):
        self.rec, self.root, self.cfg, self.worlds = rec, Path(root), cfg, worlds
        self.layouts: list = []
        self.episodes = 0

    def __call__(self, path: Path) -> None:
        arrays = load_episode(path)
        name = arrays["meta"].get("world", "")
        world = worlds_by_name(world_folders(path, self.worlds), {name}).get(name)
        parts = [p for p in path.relative_to(self.root).with_suffix("").parts if p != DEMOS_DIR]
        prefix = "/".join(parts) + "/"
        shape = network_input(None, None, self.cfg)
        _, layout = episode_tab(self.rec, arrays, world, shape, None, prefix=prefix, name=prefix.rstrip("/"))
        self.layouts.append(layout)
        self.rec.send_blueprint(rrd.tabs(self.layouts))
        self.episodes += 1
        self.rec.flush()


class LiveFlight(LiveStream):
    """``avoid fly --rerun``: each tick of the flight as it is flown (``FlyOptions.live``), into the
    entities ``avoid view`` gives an episode (camera, map, series, events), the ``tick`` timeline
    running on across restarted attempts. The network's command where one flies beside the person."""

    def __init__(self, rec: rr.RecordingStream):
        self.rec, self.t, self.attempt, self.xy, self.person = rec, 0, 0, [], True
        rec.send_blueprint(rrd.blueprint([*episodes.SERIES[:4], "network", "controller"]))

    def start(self, world) -> None:
        self.attempt, self.xy = self.attempt + 1, []
        self.rec.set_time("tick", sequence=self.t)
        rrd.log_world(self.rec, world, "map", static=False)
        self.rec.log("events", rr.TextLog(f"tick {self.t}: attempt {self.attempt} on {world.name}", level="INFO"))

    def tick(self, frame, info: dict, flown: int, key: int, network: int | None, person: bool) -> None:
        rec = self.rec
        rec.set_time("tick", sequence=self.t)
        rec.log("camera", rr.Image(np.asarray(frame)))
        self.xy.append((info["x_m"], info["y_m"]))
        rec.log("map/drone", rr.Points2D(rrd.to_map(self.xy[-1]), radii=0.25, colors=[(0, 0, 0)]))
        if len(self.xy) > 1:  # the path grows by the segment just flown, coloured by its command
            seg = rrd.to_map(self.xy[-2:])
            rec.log(f"map/trajectory/{self.attempt}/{self.t}", rr.LineStrips2D([seg], colors=[rrd.COMMAND_RGB[flown]]))
        rec.log("series/heading_deg", rr.Scalars(float(info["heading_deg"])))
        rec.log("series/clearance_m", rr.Scalars(float(info["clearance_m"])))
        rec.log("series/command", rr.Scalars(float(flown)))
        rec.log("series/label", rr.Scalars(float(key)))
        if network is not None:
            rec.log("series/network", rr.Scalars(float(network)))
        rec.log("series/controller", rr.Scalars(0.0 if person else 1.0))
        if "roll_deg" in info:  # under quadrotor dynamics: the body's bank, pitch and height, as avoid view plots them
            rec.log("series/attitude/roll_deg", rr.Scalars(float(info["roll_deg"])))
            rec.log("series/attitude/pitch_deg", rr.Scalars(float(info["pitch_deg"])))
            rec.log("series/altitude_m", rr.Scalars(float(info["z_m"])))
        if person != self.person:
            who = "the person takes over" if person else "hand-back: the network flies"
            rec.log("events", rr.TextLog(f"tick {self.t}: {who}", level="INFO"))
        self.person, self.t = person, self.t + 1

    def end(self, outcome: str) -> None:
        self.rec.set_time("tick", sequence=max(self.t - 1, 0))
        if outcome == "crash" and self.xy:
            self.rec.log("map/crash", rr.Points2D(rrd.to_map(self.xy[-1]), radii=0.3, colors=[rrd.CRASH_RGB]))
        level = "ERROR" if outcome in ("crash", "timeout") else "INFO"
        self.rec.log("events", rr.TextLog(f"tick {self.t - 1}: outcome {outcome}", level=level))
        self.rec.flush()
