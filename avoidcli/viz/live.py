"""`avoid eval --rerun`: the flights logged as eval finishes them, into the same entities as
``avoid view`` on the eval folder afterwards (``evals``), on the ``world`` timeline in the order the
worlds first come (eval's order). It only reads what eval hands it: the eval's files are the same bytes."""

from __future__ import annotations

import numpy as np
import rerun as rr

from . import evals, rrd


class LiveEval:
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

    def close(self) -> None:
        """The recording finished (a file: its footer written)."""
        self.rec.flush()
        self.rec.disconnect()
