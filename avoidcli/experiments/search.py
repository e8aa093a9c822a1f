"""The ablation's search: an ablation file's ``search:`` section, run by ``avoid ablation FILE --search``.

Config fields with ranges (or choices) are searched with Ray Tune and Optuna's TPE sampler
(``ray.tune.search.optuna.OptunaSearch``, seeded by ``search.seed``), ``search.trials`` trials in all,
``search.concurrent`` at a time. Every trial is a whole pipeline of the ablation's config with the
trial's fields set, under ``<runs_dir>/search/<name>-<digest of its settings>/``, and its final network
flown on the suite's **validation** seeds (the ablation's split, which its loader holds to
validation: the test split is never read). The trial's score is its success on every family pooled.

With ``search.concurrent: 1`` the sampler sees each result before it draws the next, so the same
file gives the same trials in the same order; more trials at once finish faster and draw from
fewer results (which trials run then depends on which finish first). A trial whose pipeline and
suite already lie on disk under the same key is not flown again.

Written: ``<runs_dir>/search/search.json``, format ``avoid.search`` v1: the ablation file and its
search section, each trial in the order drawn (its ``set`` overrides, run folder, validation
successes, worlds and success rate), and ``best`` (the index of the trial with the most validation
successes; ties to the earlier). The table's row ``search.name`` is the best trial's, with its
``set``. Tune's own files go to ``<runs_dir>/search/tune/``.

The trials read the checkout (the ablation file, its config and suite) and write their runs on the
node that runs them: on a cluster, every node needs the checkout at the same path.
"""

from __future__ import annotations

import copy
import dataclasses
import os
from pathlib import Path

from avoidcli.errors import AvoidError
from avoidcli.stages import suite
from avoidcli.util import cluster as ray_cluster
from avoidcli.util.fileio import loads_json, write_json
from avoidcli.util.reuse import json_digest

from . import lever_runs
from .ablation_file import Ablation, Lever, SearchParam, lever_config, load_ablation
from .studies import pipeline_final

SEARCH_DIR = "search"
SEARCH_JSON = "search.json"
SEARCH_FORMAT, SEARCH_VERSION = "avoid.search", 1
TUNE_MISSING = "--search needs Ray Tune and Optuna: pip install 'avoidcli[ray]' (in a checkout: make setup)"


def value_text(value) -> str:
    """A drawn value as --set takes it (floats to 6 significant digits: a trial's folder names its settings)."""
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def trial_overrides(params: list[SearchParam], drawn: dict) -> list[str]:
    return [f"{p.key}={value_text(drawn[p.key])}" for p in params]


def trial_lever(ab: Ablation, overrides: list[str]) -> Lever:
    """A trial as a lever of the ablation: its run folder is named by its settings."""
    return Lever(f"{SEARCH_DIR}/{ab.search.name}-{json_digest(overrides)[:10]}", ab.search.description, overrides, [])


def search_space(params: list[SearchParam]) -> dict:
    from ray import tune  # the optional extra: only --search loads it

    space = {}
    for p in params:
        if p.choices:
            space[p.key] = tune.choice(p.choices)
        elif p.integer:
            lo, hi = int(p.low), int(p.high) + 1  # Tune's upper bound is exclusive
            space[p.key] = tune.lograndint(lo, hi) if p.log else tune.randint(lo, hi)
        else:
            space[p.key] = tune.loguniform(p.low, p.high) if p.log else tune.uniform(p.low, p.high)
    return space


def fly_trial(ab: Ablation, overrides: list[str], worlds_cache: str) -> dict:
    """One trial: its pipeline (unless on disk under its key) and its validation suite; its score."""
    lever = trial_lever(ab, overrides)
    cfg = lever_config(ab, lever)
    run_dir = Path(cfg.run_dir)
    lever_runs.ensure_run(cfg, f"{ab.search.name} trial", log=lambda m: None, progress=False)
    _, ck = pipeline_final(run_dir)
    have = suite.run(
        copy.deepcopy(cfg),
        [(ab.search.name, ck)],
        ab.suite,
        run_dir / f"suite-{ab.split}",
        ab.split,
        worlds_cache=worlds_cache,
        progress=False,
        log=lambda m: None,
    )
    pooled = have["families"][-1]["policies"][ab.search.name]  # 'all' where there are several families
    return {
        "set": overrides,
        "run": str(run_dir),
        "successes": pooled["successes"],
        "worlds": pooled["worlds"],
        "validation": pooled["success_rate"],
    }


def _trainable(config: dict, ab_path: str, cwd: str, worlds_cache: str) -> None:
    from ray import tune  # on the node, inside Tune's trial

    os.chdir(cwd)  # Tune starts a trial in a folder of its own; the ablation file's paths are the checkout's
    ab = load_ablation(ab_path)
    tune.report(fly_trial(ab, trial_overrides(ab.search.params, config), worlds_cache))


def run(ab: Ablation, worlds_cache, cluster=None, log=print) -> dict:
    """The search (format in this module's docstring); writes and returns search.json's content."""
    try:
        import optuna  # the optional extras: only --search loads them
        from ray import tune  # (the same)
        from ray.tune.search import ConcurrencyLimiter  # (the same)
        from ray.tune.search.optuna import OptunaSearch  # (the same)
    except ImportError:
        raise AvoidError(TUNE_MISSING) from None
    s = ab.search
    ray_cluster.connect(cluster or ray_cluster.Cluster("local"))
    out = (ab.runs_dir / SEARCH_DIR).resolve()
    sampler = optuna.samplers.TPESampler(seed=s.seed)
    searcher = ConcurrencyLimiter(OptunaSearch(sampler=sampler, metric="validation", mode="max"), s.concurrent)
    trainable = tune.with_parameters(
        _trainable, ab_path=str(ab.path.resolve()), cwd=os.getcwd(), worlds_cache=str(Path(worlds_cache).resolve())
    )
    log(f"ablation: search {s.name}: {s.trials} trials ({s.concurrent} at a time) on the {ab.split} seeds")
    tuner = tune.Tuner(
        tune.with_resources(trainable, {"cpu": s.cpus_per_trial}),
        param_space=search_space(s.params),
        tune_config=tune.TuneConfig(search_alg=searcher, num_samples=s.trials),
        run_config=tune.RunConfig(storage_path=str(out / "tune"), name=s.name, verbose=0),
    )
    grid = tuner.fit()
    trials = []
    for r in grid:  # in the order Tune made the trials
        if r.error:
            raise AvoidError(f"ablation: search {s.name}: a trial failed ({str(r.error).splitlines()[0]})")
        trials.append({k: r.metrics[k] for k in ("set", "run", "successes", "worlds", "validation")})
    best = max(range(len(trials)), key=lambda i: (trials[i]["successes"], -i))
    result = {
        "format": SEARCH_FORMAT,
        "version": SEARCH_VERSION,
        "ablation": str(ab.path),
        "search": dataclasses.asdict(s),
        "split": ab.split,
        "trials": trials,
        "best": best,
    }
    write_json(out / SEARCH_JSON, result)
    log(f"ablation: search {s.name}: best {trials[best]['set']} ({trials[best]['successes']}/{trials[best]['worlds']})")
    return result


def finished(ab: Ablation) -> dict | None:
    """The search.json of this file's search section, if one lies on disk (a search of other fields: None)."""
    path = ab.runs_dir / SEARCH_DIR / SEARCH_JSON
    if ab.search is None or not path.is_file():
        return None
    got = loads_json(path.read_text(), path)
    return got if got.get("search") == dataclasses.asdict(ab.search) else None
