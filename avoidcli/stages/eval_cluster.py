"""`avoid eval --ray`: eval's worlds flown as shares on a Ray cluster, written as one local eval writes them.

The driver gathers the worlds as ``eval.run`` does (so bad input fails here, before any task), cuts
them into ``n`` shares (world i in share i mod n, ``eval --shard``'s rule: a world's flight depends on
that world alone), and sends each share as a task with the checkpoint and the world files by content
(``cluster.Bundle``). A task runs ``eval.run(..., shard=(k, n))`` into a folder of its own, on one
process and one thread (results do not depend on either), and sends the folder back; the driver
writes the shares into the output folder, computes the offline accuracy itself (from the clips it
has), and joins the shares with ``eval.merge``: the files of one unsharded local run.

A share that came back is kept in ``<out>/.ray-shares/`` under the key of everything it was flown
from (checkpoint and worlds by content, the config, the code), so a driver killed mid-run and
started again flies only the shares it had not received; the folder goes once the eval is written.
"""

from __future__ import annotations

import copy
import shutil
from dataclasses import dataclass
from pathlib import Path

from avoidcli.config import Config, dump_config, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.eval_summary import ClosedLoop, EvalRun
from avoidcli.learn.models import EXPORTED_SUFFIXES
from avoidcli.learn.offline import offline_accuracy
from avoidcli.learn.policies import policy_files
from avoidcli.stages import eval as evaluate
from avoidcli.util import cluster as ray_cluster
from avoidcli.util import reuse
from avoidcli.util.fileio import loads_json, write_json, write_text
from avoidcli.util.paths import RESOLVED_CONFIG

WORLDS_PER_TASK = 8  # a share's size: big enough that a task's start-up is small beside its flights
SHARES_DIR = ".ray-shares"
NOT_NETWORKS = (".json", *EXPORTED_SUFFIXES)  # eval.run's offline accuracy is a NetworkPolicy's only


def run_eval(cfg: Config, checkpoint, out, cluster: ray_cluster.Cluster | None = None, **kwargs) -> EvalRun:
    """``eval.run``, or with ``cluster`` its shares on that cluster (the same files). ``shard`` and
    ``on_flights`` are the local run's alone: on a cluster the worlds are shared out by this module,
    and flown where nothing here could stream them."""
    if cluster is None:
        return evaluate.run(cfg, checkpoint, out, **kwargs)
    for local_only in ("shard", "on_flights"):
        if kwargs.pop(local_only, None) is not None:
            raise AvoidError(f"eval: {local_only} is for a local eval; on a Ray cluster the worlds are shared out here")
    return run(cfg, checkpoint, out, cluster=cluster, **kwargs)


def fly_share(cfg: Config, checkpoint: str, sources: list[str], shard: tuple[int, int], video: bool, bundle):
    """One share on a cluster node: its inputs written from ``bundle``, eval's share into a folder of
    the task's own, on one process and one thread; that folder's files, and the baselines' flights
    as eval's baseline cache stores them (the driver keeps them where a local run would)."""
    here = bundle.materialize()
    task_cfg = copy.deepcopy(cfg)
    task_cfg.eval.workers, task_cfg.eval.threads = 1, 1
    with ray_cluster.task_tmpdir("eval") as tmp:  # the canonical maps: avoid's own worlds/ on every node
        local_sources, ck, tmp = [here(s) for s in sources], here(checkpoint), Path(tmp)
        cache = tmp / "baselines"
        evaluate.run(
            task_cfg,
            ck,
            tmp / "eval",
            world_sources=local_sources,
            video=video,
            progress=False,
            shard=shard,
            baseline_cache=cache,
        )
        return ray_cluster.read_folder(tmp / "eval"), ray_cluster.read_folder(cache) if cache.is_dir() else {}


def share_key(cfg: Config, bundle: ray_cluster.Bundle, n: int, video: bool) -> dict:
    """Everything a share's files depend on (``reuse.make_key``): the inputs shipped (the checkpoint
    and the worlds, by content), the config, the share count, the code."""
    evalcfg = {k: v for k, v in to_dict(cfg.eval).items() if k not in ("workers", "threads", "batch_size")}
    return reuse.make_key(
        "eval share",
        {"inputs": bundle.digest},
        {"config": {**to_dict(cfg), "eval": evalcfg}, "shares": n, "video": video},
        reuse.code_key("avoidcli.stages.eval"),
    )


@dataclass
class EvalPlan:
    """One eval's shares: those still to fly (``calls``, for ``run_plans``), where each comes back
    (``keep``) and how they are joined into the eval's files (``join``)."""

    cfg: Config
    checkpoint: object
    out: Path
    n: int
    key: dict
    bundle: ray_cluster.Bundle
    todo: list[int]
    calls: list[tuple]
    clips_dir: object = None
    baseline_cache: object = None

    @property
    def stash(self) -> Path:
        return self.out / SHARES_DIR

    def keep(self, i: int, files: tuple[dict, dict]) -> None:
        """The ``i``-th call's share came back: its files into the stash, the baselines' into their cache."""
        k = self.todo[i]
        if self.baseline_cache is not None:  # content-addressed flights: the files a local eval stores
            ray_cluster.write_folder(files[1], Path(self.baseline_cache))
        ray_cluster.write_folder(files[0], self.stash / str(k))
        write_json(self.stash / f"{k}.key.json", self.key)  # last: a share with its key is a whole one

    def describe(self, i: int, worlds: list) -> str:
        k = self.todo[i]
        return f"share {k} of {self.n} (worlds {', '.join(w.name for w in worlds[k :: self.n][:3])}, ...)"

    def join(self) -> EvalRun:
        return _join(self.cfg, self.checkpoint, self.out, self.stash, self.n, self.clips_dir)


def plan(
    cfg: Config,
    checkpoint,
    out,
    clips_dir=None,
    world_sources=None,
    video=False,
    worlds_per_task: int = WORLDS_PER_TASK,
    baseline_cache=None,
) -> tuple[EvalPlan, list]:
    """The shares of ``eval.run(cfg, checkpoint, out, ...)`` as tasks (any share size gives the same
    files), the ones kept in the stash under their key left out; and the eval's worlds."""
    out = Path(out)
    sources = [ray_cluster.absolute(s) for s in evaluate.world_sources(cfg, world_sources)]
    worlds, _ = evaluate.gather_worlds(cfg, out, sources)  # every input checked before a task starts
    n = max(1, -(-len(worlds) // worlds_per_task))
    ck = ray_cluster.absolute(str(checkpoint))
    bundle = ray_cluster.Bundle.of([*policy_files(ck), *sources])
    key = share_key(cfg, bundle, n, video)
    stash = out / SHARES_DIR
    todo = [k for k in range(n) if reuse.mismatch(reuse.read_key(stash / f"{k}.key.json"), key) is not None]
    calls = [(cfg, ck, sources, (k, n), video) for k in todo]
    return EvalPlan(cfg, checkpoint, out, n, key, bundle, todo, calls, clips_dir, baseline_cache), worlds


def run_plans(cluster, planned: list[tuple[EvalPlan, list]], progress=True) -> None:
    """Every share of every planned eval as one wave of tasks on ``cluster`` (a suite's checkpoints
    and families at once, not one eval after another), each kept as it comes back."""
    index = [(j, i) for j, (p, _) in enumerate(planned) for i in range(len(p.calls))]
    if not index:
        return
    ray_cluster.run_tasks(
        cluster,
        fly_share,
        [(*planned[j][0].calls[i], ("shared", f"bundle{j}")) for j, i in index],
        "eval",
        lambda t, files: planned[index[t][0]][0].keep(index[t][1], files),
        lambda t: planned[index[t][0]][0].describe(index[t][1], planned[index[t][0]][1]),
        progress,
        shared={f"bundle{j}": p.bundle for j, (p, _) in enumerate(planned) if p.calls},
    )


def run(cfg: Config, checkpoint, out, progress=True, cluster=None, **kwargs) -> EvalRun:
    """Eval on ``cluster``: what ``eval.run(cfg, checkpoint, out, ...)`` writes, flown as shares
    (``plan``'s keyword arguments)."""
    planned = plan(cfg, checkpoint, out, **kwargs)
    run_plans(cluster, [planned], progress)
    return planned[0].join()


def _join(cfg: Config, checkpoint, out: Path, stash: Path, n: int, clips_dir) -> EvalRun:
    """The shares into ``out`` as one local eval writes it: the checkpoint named as the caller named
    it, the offline accuracy computed here, the run's own config."""
    offline = None
    if cfg.eval.offline and clips_dir is not None and not str(checkpoint).endswith(NOT_NETWORKS):
        offline = offline_accuracy(checkpoint, clips_dir, cfg.eval.device, train_sample=cfg.eval.offline_train_clips)
    for k in range(n):
        shard_json = stash / str(k) / evaluate.shard_file(k, n)
        m = loads_json(shard_json.read_text(), shard_json)
        m["checkpoint"]["path"] = str(checkpoint)
        m["offline"] = offline if k == 0 else None
        write_json(shard_json, m)
    write_text(stash / "0" / RESOLVED_CONFIG, dump_config(cfg))
    summary = evaluate.merge([stash / str(k) for k in range(n)], out)
    shutil.rmtree(stash)
    return EvalRun(summary, Path(out), ClosedLoop(shares=n))
