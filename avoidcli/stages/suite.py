"""`avoid suite`: a closed-loop robustness benchmark, families of worlds unlike and like training.

The suite file (``suites/standard.yaml``, ``suites/realism.yaml``) is read by ``suite_file.load_suite``;
its format is in that module's docstring: per family an arena over the suite's base, optionally
simulator settings over the run's (``sim:``), and test and validation seeds.

A family's worlds are ``gen-world`` test corridors from its recipe (the arena, seed, count,
max_attempts, and the simulator (the family's ``sim:`` over the run's) and pilot configs the
filter flies with). They are generated
once and cached under ``<worlds_cache>/<family>-<split>-<recipe sha256 first 16>/`` (a folder
is complete when its ``recipe.json`` is there, written last); the baselines' flights are
cached beside them in ``<worlds_cache>/baselines/``, so every checkpoint reads the same.

Every checkpoint flies the chosen families that set no simulator field in one ``avoid eval``
(results do not depend on the batch size or the number of workers), into ``<out>/<label>/``,
and each family that sets some in an eval of its own under its settings, into
``<out>/<label>/sim-<family>/``; the baselines fly beside them under the same settings. The report::

    <out>/suite.json   format avoid.suite-report v1 (avoidcli/formats/suite_report.py): suite
                       (name, file sha256), split, the commit and machine that ran it,
                       elapsed_s (the run's wall time: volatile for avoid manifest), per
                       checkpoint (label, path, sha256, step) and per family: its sim
                       overrides (where it has some), worlds, and per
                       policy (each checkpoint's label, 'scripted', 'straight'): successes,
                       success_rate, ci95 (Wilson), crashes, mean_crash_progress_m, timeouts,
                       mean_progress_frac, mean_min_clearance_m,
                       min_clearance_m; the scripted pilot's raw-draw ceiling (gen-world's
                       draws before the filter, ``gen_world.draw_stats``); the crash forensics
                       shares of each checkpoint (``forensics.share_summary``)
    <out>/suite.md     the leaderboard as markdown tables (avoidcli/render/markdown.py)
    <out>/<label>/     each checkpoint's eval folder (summary.json, crashes/, ...)
    <out>/<label>/sim-<family>/   the same for a family with its own simulator settings

The scripted pilot crosses every suite world by construction (the filter keeps only worlds it
crosses); its true ceiling on a family is its success on raw draws, the ``ceiling`` column.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import time
from pathlib import Path

from avoidcli.config import Config, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.forensics import load_crashes, share_summary
from avoidcli.formats.suite_file import SPLITS, Family, Suite, load_suite
from avoidcli.formats.suite_report import (
    SUITE_REPORT_FORMAT,
    SUITE_REPORT_VERSION,
    FamilyRow,
    SuiteReport,
    write_report,
)
from avoidcli.formats.world import load_worlds
from avoidcli.learn.hardware import kernel_key, machine_info, resolve_device
from avoidcli.render.markdown import leaderboard
from avoidcli.stages import eval as evaluate
from avoidcli.stages import eval_cluster, gen_world
from avoidcli.util import cluster as ray_cluster
from avoidcli.util import reuse
from avoidcli.util.fileio import loads_json, sha256_file, write_json, write_text
from avoidcli.util.paths import SUITE_WORLDS_CACHE
from avoidcli.util.provenance import code_provenance
from avoidcli.util.stats import group_stats, wilson_interval

__all__ = ["SPLITS", "Family", "Suite", "load_suite", "run"]  # the suite file's reader, re-exported


# ---------------------------------------------------------------------- worlds
def recipe(family: Family, split: str, suite: Suite, cfg: Config) -> dict:
    """Everything a family's worlds depend on: equal recipes, equal worlds."""
    seed, count = family.seeds[split]
    return {
        "family": family.name,
        "split": split,
        "kind": "test",
        "arena": to_dict(family.arena),
        "seed": seed,
        "count": count,
        "max_attempts": suite.max_attempts,
        "sim": to_dict(cfg.sim),
        "pilot": to_dict(cfg.pilot),
    }


def family_worlds(family: Family, split: str, suite: Suite, cfg: Config, cache: Path) -> tuple[Path, dict]:
    """The family's world folder (generated unless cached) and its recipe.json content."""
    rec = recipe(family, split, suite, cfg)
    digest = reuse.json_digest(rec)
    folder = cache / f"{family.name}-{split}-{digest[:16]}"
    done = folder / "recipe.json"
    if done.is_file():
        stored = loads_json(done.read_text(), done)
        if stored.get("recipe") == rec:
            return folder, stored
    tmp = folder.with_name(folder.name + f".tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    gcfg = copy.deepcopy(cfg)
    gcfg.gen_world.test = family.arena
    gcfg.gen_world.max_attempts = suite.max_attempts
    seed, count = family.seeds[split]
    rows = gen_world.run(
        gcfg, tmp, kinds=("test",), count=count, seed=seed, prefix=f"{family.name}_{split}", progress=False
    )
    stored = {
        "format": "avoid.suite-worlds",
        "version": 1,
        "recipe": rec,
        "recipe_sha256": digest,
        "draws": gen_world.draw_stats(rows),
    }
    write_json(tmp / "recipe.json", stored)
    shutil.rmtree(folder, ignore_errors=True)
    tmp.replace(folder)  # a family folder appears whole or not at all
    return folder, stored


# ------------------------------------------------------------------------- run
def _policy_stats(rows: list[dict]) -> dict:
    """eval's group statistics, and what a leaderboard adds: timeouts and the closest pass."""
    return {
        **group_stats(rows),
        "timeouts": sum(r["outcome"] == "timeout" for r in rows),
        "min_clearance_m": min(r["min_clearance_m"] for r in rows),
    }


FLIGHTS_KEY = "flights-key.json"  # in each checkpoint's eval folder: the key its flights were made under
# eval's options that change no flight (make repro and the tests show it): not in the key
NOT_IN_KEY = ("workers", "threads", "batch_size", "device")


def flights_key(ecfg: Config, checkpoint: Path, sources: list[str]) -> dict:
    """Everything a checkpoint's suite flights depend on (``reuse.make_key``): the checkpoint and the
    worlds by content, the simulator, pilot and eval settings eval reads, eval's code, and the
    processor the network runs on."""
    worlds = [{"name": w.name, "sha256": w.sha256} for src in sources for w in load_worlds(src, kind="test")]
    evalcfg = {k: v for k, v in to_dict(ecfg.eval).items() if k not in NOT_IN_KEY}
    return reuse.make_key(
        "suite flights",
        {"checkpoint": sha256_file(checkpoint), "worlds": reuse.json_digest(worlds)},
        {"sim": to_dict(ecfg.sim), "pilot": to_dict(ecfg.pilot), "eval": evalcfg},
        reuse.code_key("avoidcli.stages.eval"),
        kernel_key(str(resolve_device(ecfg.eval.device))),
    )


def _finished_eval(folder: Path, key: dict) -> tuple[dict | None, str]:
    """A finished eval in ``folder`` made under exactly ``key`` (flights_key), and why not
    otherwise: a suite run interrupted, or extended by a checkpoint, flies only what it has not
    flown; one whose settings, code or inputs changed flies again."""
    path = folder / "summary.json"
    if not path.is_file():
        return None, "not flown yet"
    try:
        summary = loads_json(path.read_text(), path)
    except (ValueError, OSError):
        return None, "its summary.json is unreadable"
    why = reuse.mismatch(reuse.read_key(folder / FLIGHTS_KEY), key)
    return (summary, "") if why is None else (None, why)


def run(
    cfg: Config,
    checkpoints: list[tuple[str, Path]],
    suite_path: str | Path,
    out: str | Path,
    split: str = "test",
    families: list[str] | None = None,
    worlds_cache: str | Path = SUITE_WORLDS_CACHE,
    progress: bool = True,
    log=print,
    cluster: ray_cluster.Cluster | None = None,
) -> SuiteReport:
    """Fly each (label, checkpoint) on the suite's families; write suite.json and suite.md (with
    ``cluster``: each eval's shares as tasks on that Ray cluster, the same files)."""
    started = time.monotonic()
    if split not in SPLITS:
        raise AvoidError(f"suite: unknown split '{split}'; use one of {', '.join(SPLITS)}")
    suite = load_suite(suite_path)
    chosen = _chosen_families(suite, families)
    labels = [label for label, _ in checkpoints]
    if len(set(labels)) != len(labels) or any(lb in ("scripted", "straight") for lb in labels):
        raise AvoidError("suite: checkpoint labels must be unique and not 'scripted' or 'straight'; pass --label")
    for _, ck in checkpoints:
        if not Path(ck).is_file():
            raise AvoidError(f"{ck}: checkpoint not found; pass --checkpoint models/<name>.pt")
    out, cache = Path(out), Path(worlds_cache)
    cache.mkdir(parents=True, exist_ok=True)
    folders, draws = {}, {}
    for f in chosen:
        log(f"suite: worlds of family {f.name} ({split}, {f.seeds[split][1]} worlds)")
        folders[f.name], stored = family_worlds(f, split, suite, family_config(cfg, f), cache)
        draws[f.name] = stored["draws"]
    family_of = {p.stem: f.name for f in chosen for p in sorted(folders[f.name].glob("*.yaml"))}
    groups = flight_groups(cfg, chosen, folders)
    jobs = [(ecfg, label, ck, sources, out / label / sub) for label, ck in checkpoints for sub, ecfg, sources in groups]
    done = _fly(jobs, cache, progress, log, cluster)
    entries = [_entry(label, done[i * len(groups) : (i + 1) * len(groups)]) for i, (label, _) in enumerate(checkpoints)]
    report: SuiteReport = {
        "format": SUITE_REPORT_FORMAT,
        "version": SUITE_REPORT_VERSION,
        "code": code_provenance(),
        "machine": machine_info(),  # the machine that ran avoid suite (with --ray, its flights ran on the cluster's)
        "suite": {"name": suite.name, "file": str(suite.path), "sha256": suite.sha256},
        "split": split,
        "checkpoints": [{"label": e["label"], **e["checkpoint"]} for e in entries],
        "families": [],
    }
    rows = [(f.name, f.description, {f.name}) for f in chosen]
    if len(chosen) > 1:
        rows.append(("all", "every family above, pooled", {f.name for f in chosen}))
    for name, description, members in rows:
        report["families"].append(_family_row(name, description, members, entries, family_of, draws))
    for row, f in zip(report["families"], chosen):
        if f.sim:  # only where set: a suite without sim overrides keeps the report it wrote before
            row["sim"] = f.sim
    report["elapsed_s"] = round(time.monotonic() - started, 1)
    out.mkdir(parents=True, exist_ok=True)
    write_report(out, report)
    write_text(out / "suite.md", leaderboard(report))
    return report


def _chosen_families(suite: Suite, families: list[str] | None) -> list[Family]:
    if not families:
        return suite.families
    known = {f.name for f in suite.families}
    unknown = [f for f in families if f not in known]
    if unknown:
        raise AvoidError(
            f"suite --families: no family '{unknown[0]}' in {suite.path}; pick from {', '.join(sorted(known))}"
        )
    return [f for f in suite.families if f.name in families]


def family_config(cfg: Config, family: Family) -> Config:
    """The run's config with the family's simulator settings (``cfg`` itself where it sets none)."""
    if not family.sim:
        return cfg
    fcfg = copy.deepcopy(cfg)
    fcfg.sim = family.sim_over(cfg.sim)
    return fcfg


def flight_groups(cfg: Config, chosen: list[Family], folders: dict) -> list[tuple[str, Config, list[str]]]:
    """The evals each checkpoint flies, as (folder under its label folder, config, world folders):
    the families that set no simulator field together under the run's settings, in the label folder
    itself (as before families could set any); each family that sets some alone, under its settings,
    in ``sim-<family>`` (a folder of its own, so that its flights are reused whatever other families
    a later run chooses)."""
    plain = [str(folders[f.name]) for f in chosen if not f.sim]
    groups = [("", evaluate.only_these_worlds(cfg, baselines=True), plain)] if plain else []
    for f in chosen:
        if f.sim:
            groups.append(
                (f"sim-{f.name}", evaluate.only_these_worlds(family_config(cfg, f), True), [str(folders[f.name])])
            )
    return groups


def _entry(label: str, done: list[dict]) -> dict:
    """One checkpoint's flights in every group (``flight_groups``): its rows and crashes, and its
    checkpoint entry (``flights`` is 'reused' only where every group's were; ``key_sha256`` is the
    digest of the one key, or of the list of the groups' keys)."""
    keys = [d["key"] for d in done]
    checkpoint = {
        **done[0]["summary"]["checkpoint"],
        "flights": "reused" if all(d["reused"] for d in done) else "flown",
        "key_sha256": reuse.json_digest(keys[0] if len(keys) == 1 else keys),
    }
    rows = [r for d in done for r in d["rows"]]
    crashes = [c for d in done for c in d["crashes"]]
    return {"label": label, "checkpoint": checkpoint, "rows": rows, "crashes": crashes}


def _fly(jobs: list[tuple], cache: Path, progress: bool, log, cluster=None) -> list[dict]:
    """Each job's flights (a checkpoint on one group's worlds: config, label, checkpoint, world folders,
    folder): reused from its folder where its key is the same (checkpoint, worlds, settings, code,
    processor), else flown now (on ``cluster``: every job's shares in one wave of tasks); each job's
    key, summary, rows and crashes."""
    keys, summaries, flying = [], [], []
    for j, (ecfg, label, ck, sources, folder) in enumerate(jobs):
        keys.append(flights_key(ecfg, Path(ck), sources))
        summary, why = _finished_eval(folder, keys[-1])
        summaries.append(summary)
        if summary is not None:
            log(
                f"suite: {label} ({ck}) has flown these worlds under the same key already ({folder / FLIGHTS_KEY}: "
                "checkpoint, worlds, settings, code, processor); reusing its flights"
            )
            continue
        mismatch = "" if why == "not flown yet" else f": its stored flights do not match ({why})"
        where = "" if folder.name == label else f" into {folder}"
        log(f"suite: flying {label} ({ck}){where}{mismatch}")
        (folder / FLIGHTS_KEY).unlink(missing_ok=True)  # a half-made folder never carries a key
        flying.append(j)
    kwargs = lambda j: {"world_sources": jobs[j][3], "baseline_cache": cache / "baselines"}  # noqa: E731
    if cluster is not None and flying:
        planned = [eval_cluster.plan(jobs[j][0], jobs[j][2], jobs[j][4], **kwargs(j)) for j in flying]
        eval_cluster.run_plans(cluster, planned, progress)
    for n, j in enumerate(flying):
        ecfg, _, ck, _, folder = jobs[j]
        if cluster is not None:
            summaries[j] = planned[n][0].join().summary
        else:
            summaries[j] = eval_cluster.run_eval(ecfg, ck, folder, None, progress=progress, **kwargs(j)).summary
        write_json(folder / FLIGHTS_KEY, keys[j])
    done = []
    for j, (_, _, _, _, folder) in enumerate(jobs):
        rows = [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines()]
        crashes = load_crashes(folder)
        done.append(
            {"key": keys[j], "summary": summaries[j], "reused": j not in flying, "rows": rows, "crashes": crashes}
        )
    return done


def _family_row(name: str, description: str, members: set, entries: list, family_of: dict, draws: dict) -> FamilyRow:
    """A family's (or the pooled families') row: each checkpoint's and baseline's success, each
    checkpoint's crash forensics, and the scripted pilot's ceiling on raw draws."""
    fam: FamilyRow = {"name": name, "description": description, "policies": {}, "forensics": {}}
    for e in entries:
        rows = [r for r in e["rows"] if family_of[r["world"]] in members]
        fam["policies"][e["label"]] = _policy_stats([r for r in rows if r["policy"] == "network"])
        crashes = [c for c in e["crashes"] if family_of[c["world"]] in members]
        fam["forensics"][e["label"]] = share_summary(crashes)
    base_rows = [r for r in entries[0]["rows"] if family_of[r["world"]] in members]
    for p in ("scripted", "straight"):
        fam["policies"][p] = _policy_stats([r for r in base_rows if r["policy"] == p])
    d = [draws[m] for m in members]
    crossed, n = sum(x["raw_crossed"] for x in d), sum(x["raw_draws"] for x in d)
    fam["ceiling"] = {
        "raw_draws": n,
        "raw_crossed": crossed,
        "raw_success_rate": crossed / n if n else 0.0,
        "ci95": list(wilson_interval(crossed, n)),
        "refused_share": sum(x["refused"] for x in d) / max(sum(x["draws"] for x in d), 1),
    }
    fam["worlds"] = fam["policies"]["scripted"]["worlds"]
    return fam
