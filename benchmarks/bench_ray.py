"""The Ray backend (avoid eval/suite --ray): 32 of the quick config's test corridors (16 with --quick)
flown by the shipped default network on a local Ray cluster of two nodes of one CPU each against
one node of one CPU (the scaling a second machine gives), and one node against the local backend
on one process and one thread. The last comparison is split in two: the local backend flying its
worlds in lockstep batches of a share's size (what a task flies) against all at once (the batching a
share gives up), and one node against that (the cost of the tasks themselves: start-up, shipping
the inputs, sending the share folders back and joining them). Each run's files are checked to be
the same bytes."""

from __future__ import annotations

import copy
import tempfile
import time
from pathlib import Path

from common import make_row

from avoidcli.config import load_config
from avoidcli.experiments import manifest
from avoidcli.stages import eval as evaluate
from avoidcli.stages import eval_cluster, gen_world
from avoidcli.util import cluster as ray_cluster

REPO = Path(__file__).resolve().parent.parent
CHECKPOINT = REPO / "models" / "quick_dagger4.pt"
WORLDS_PER_TASK = eval_cluster.WORLDS_PER_TASK  # eval --ray's own share size, so the rows say what a user gets


def run(quick: bool = False) -> list:
    try:
        import ray  # the optional extra: without it there is no row to make
        from ray.cluster_utils import Cluster
    except ImportError:
        print("bench_ray: Ray is not installed (pip install -e '.[ray]'); no rows")
        return []
    n = 16 if quick else 32
    cfg = load_config(REPO / "configs" / "quick.yaml")
    cfg.eval.canonical, cfg.eval.offline, cfg.eval.baselines = False, False, False
    cfg.eval.workers, cfg.eval.threads = 1, 1
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        gen_world.run(cfg, tmp / "worlds", kinds=("test",), count=n, seed=4242, progress=False)
        sources = [str(tmp / "worlds")]
        t = time.perf_counter()
        evaluate.run(cfg, CHECKPOINT, tmp / "local", world_sources=sources, progress=False)
        local_s = time.perf_counter() - t
        share_cfg = copy.deepcopy(cfg)
        share_cfg.eval.batch_size = WORLDS_PER_TASK  # lockstep batches of a share's size, as a task flies them
        t = time.perf_counter()
        evaluate.run(share_cfg, CHECKPOINT, tmp / "local_share", world_sources=sources, progress=False)
        share_s = time.perf_counter() - t
        c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
        ray.init(address=c.address, include_dashboard=False, log_to_driver=False, configure_logging=False)
        try:
            where, took = ray_cluster.Cluster(c.address), {}
            for nodes in (1, 2):
                if nodes == 2:
                    c.add_node(num_cpus=1)
                    c.wait_for_nodes()
                t = time.perf_counter()
                out = tmp / f"ray{nodes}"
                eval_cluster.run(
                    cfg,
                    CHECKPOINT,
                    out,
                    world_sources=sources,
                    progress=False,
                    cluster=where,
                    worlds_per_task=WORLDS_PER_TASK,
                )
                took[nodes] = time.perf_counter() - t
                same = manifest.compare(tmp / "local", out)  # the bytes, but where the network ran
                assert same["same"], f"{out}: not the local run's files: {same['differences'][:3]}"
        finally:
            ray.shutdown()
            c.shutdown()
    tasks = -(-n // WORLDS_PER_TASK)
    return [
        make_row(
            f"eval --ray: {n} worlds on 1 node of 1 CPU (speed-up of 2 nodes)",
            took[1],
            "2 nodes of 1 CPU",
            took[2],
            "s",
            ">= 1.7",
            "a linear speed-up: 2 nodes",
            2.0,
        ),
        make_row(
            f"eval --ray on 1 node: {tasks} tasks of {WORLDS_PER_TASK} worlds (the tasks' own cost)",
            took[1],
            f"the local backend, 1 process, lockstep batches of {WORLDS_PER_TASK}",
            share_s,
            "s",
            "<= 1.25",
            "the same worlds in the same batches flown locally: a task adds only its shipping",
            1.0,
        ),
        make_row(
            f"eval, 1 process: {n} worlds in lockstep batches of {WORLDS_PER_TASK} (what a share gives up)",
            share_s,
            f"all {n} in one batch",
            local_s,
            "s",
            "<= 1.5",
            "one batch of all the worlds: smaller batches cost more forward passes",
            1.0,
        ),
    ]
