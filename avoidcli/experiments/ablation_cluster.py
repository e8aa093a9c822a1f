"""`avoid ablation --ray`: the levers side by side, each lever's pipeline and validation suite one task
asking ``--ray-cpus`` of a node, so N nodes run N levers at once.

Each task runs ``ablation.run_lever`` on its node, in the checkout at the driver's path (the lever's
config, the suite and the ablation file are read there), and writes the lever's run under the
ablation's ``runs_dir`` there. Then ``ablation.run`` makes the table as without Ray: each lever's
run is found under its key and not made again, and its suite flights are reused under theirs. So
the runs folder must be one folder for all nodes (a shared filesystem, or one machine); without
one, ``--ray`` spreads each lever's flights instead (``avoid ablation --ray`` with one lever).
"""

from __future__ import annotations

import os
from pathlib import Path

from avoidcli.util import cluster as ray_cluster

from . import ablation
from .ablation_file import load_ablation


def levers_side_by_side(path, only, worlds_cache, cluster: ray_cluster.Cluster, progress=True, log=print) -> dict:
    """Every pipeline lever ``only`` names (all without it) as one task each; how many each node ran."""
    ab = load_ablation(path)
    levers = [lv.name for lv in ab.levers if not lv.ensemble and (not only or lv.name in only)]
    if len(levers) < 2:
        return {}  # one lever: its flights spread over the cluster instead (ablation.run's cluster)
    log(f"ablation: levers {', '.join(levers)} side by side on the cluster ({cluster.cpus_per_task} CPUs each)")
    cwd, absolute = os.getcwd(), str(Path(path).resolve())
    return ray_cluster.run_tasks(
        cluster,
        ablation.run_lever,
        [(absolute, name, str(Path(worlds_cache).resolve()), cwd) for name in levers],
        "ablation",
        lambda i, row: log(f"ablation: lever {row['name']} finished on the cluster"),
        lambda i: f"lever {levers[i]}",
        progress,
    )


def run(path, out, only, run_missing, worlds_cache, progress, log=print, cluster=None, **kwargs) -> dict:
    """``ablation.run``, with ``cluster``: the levers side by side first (then their table as without Ray)."""
    if cluster is not None and run_missing:
        levers_side_by_side(path, only, worlds_cache, cluster, progress, log)
    return ablation.run(path, out, only, run_missing, worlds_cache, progress, log=log, cluster=cluster, **kwargs)
