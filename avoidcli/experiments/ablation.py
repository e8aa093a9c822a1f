"""`avoid ablation`: every training lever as a whole pipeline run, scored on the validation suite.

Ablation file, format ``avoid.ablation`` version 1 (YAML; ``ablations/quick.yaml``)::

    format: avoid.ablation
    version: 1
    config: configs/quick.yaml        # every lever's pipeline starts from this config ...
    suite: suites/standard.yaml       # ... and its final network flies this suite's
    split: validation                 # validation seeds (choosing never looks at test seeds)
    runs_dir: runs/ablation           # lever NAME runs in <runs_dir>/NAME
    record: ablations/quick.record.json   # optional: the committed copy of the report (below)
    baseline: today                   # the lever every other is compared with
    levers:
    - name: today
      description: the recipe before the levers
      set: []                         # --set overrides over the config
    - name: photometric
      description: brightness, contrast, gamma, noise and blur per clip
      set: [train.photometric.prob=0.5]
    - name: vote
      description: the final networks of two levers flying as one (softmax averaged each tick)
      ensemble: [today, photometric]    # no pipeline of its own: <runs_dir>/vote/ensemble.json
    search:                           # optional, run by --search (avoidcli/experiments/search.py)
      name: lr_search                 # the best trial's row in the table (no lever's name)
      description: Adam's step size and the DAgger rounds
      trials: 8                       # Ray Tune trials in all, drawn by Optuna's TPE sampler ...
      seed: 0                         # ... seeded
      concurrent: 1                   # trials at once (1: the same trials in the same order each run)
      cpus_per_trial: 2               # what a trial asks of a Ray node
      params:                         # low/high (log, integer) or choices (values as --set takes them)
      - {key: train.lr, low: 0.0003, high: 0.003, log: true}
      - {key: dagger.rounds, choices: ["2", "3", "4"]}
    focus: [moving_fast, fog]         # optional: families the levers are about (pooled in a column of
                                      # their own; each lever's crash forensics on each, per family)

For each lever, in order: ``avoid pipeline`` into ``<runs_dir>/NAME`` unless a finished run is
there whose key (``lever-key.json``, ``reuse.make_key``: the lever's resolved config, the
pipeline's code) is the key of the lever now (a run made under another ``set:`` or other code is
moved aside to ``NAME.replaced`` and run again), then ``avoid suite`` on the run's final
checkpoint into ``<run>/suite-<split>/`` (the suite reuses flights only under its own key:
checkpoint, worlds, settings, code). Then the table, from those files only::

    <runs_dir>/ablation.json   format avoid.ablation-report v1: the file's sha256, the code that
                               wrote it (commit, dirty), and per lever a row (below)
    <out> (--out)              the markdown table (docs/ABLATION.md): the block ablation-page for
                               ablations/quick.yaml, ablation-<stem>-page for another, put in
                               place of its block in the file, or after the file's other blocks

    <record>                   the committed copy of the rows (runs/ is never committed; a machine
                               that is lost takes its runs with it). Rows are merged into it by
                               lever name: a lever scored now replaces its row; every other row
                               stays as it is, whatever the ablation file says now. It is written
                               only by a run that scored something (never by --no-run) of the
                               ablation file it names (its ``file`` field).

A row: name, description, set, split, run, final, unseen, canonical, checkpoint_sha256, suite
(file, sha256, dir), families, forensics (its crash forensics' shares on each focus family),
pipeline_s, cpu_id and kernels (its pipeline's wall time, the processor that ran it, and the
instruction set oneDNN's kernels used there, which decides training's bits; rows scored before they
were kept lack them), and its provenance: ``config`` (the lever's resolved config, without
run_dir and worker counts) and ``config_sha256``, ``code`` (commit, dirty), ``code_sha256``
(``reuse.code_digest`` of the pipeline and the suite), ``date``. A row comes from this disk's run
(status *live*), or from the record when the lever's run is not here and the row's key (config,
suite sha256, code) is the lever's key now (*recorded*); a row whose key differs, or that predates
rows carrying one (``source`` says where it was imported from), is kept and shown *stale* with the
reason, never dropped. Rows of the record whose lever the file no longer names are shown stale too.
"""

from __future__ import annotations

import copy
import datetime
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from avoidcli.config import Config
from avoidcli.errors import AvoidError
from avoidcli.formats.header import check_header
from avoidcli.learn.hardware import numerics
from avoidcli.learn.policies import write_ensemble
from avoidcli.stages import suite
from avoidcli.util import cluster as ray_cluster
from avoidcli.util import reuse
from avoidcli.util.fileio import loads_json, sha256_file, write_json
from avoidcli.util.paths import REPORT_JSON, SUITE_JSON, SUITE_WORLDS_CACHE
from avoidcli.util.provenance import code_provenance, refuse_dirty_docs

from . import lever_runs, search
from .ablation_file import (
    PIPELINE_CODE,
    Ablation,
    Lever,
    kernels_mismatch,
    lever_config,
    load_ablation,
    result_config,
)
from .ablation_table import write_pages
from .studies import pipeline_final

REPORT_FORMAT = "avoid.ablation-report"
REPORT_VERSION = 1


def load_record(ab: Ablation) -> dict[str, dict]:
    """The committed record's rows by lever name ({} when the ablation file names none or it is absent)."""
    if ab.record is None or not ab.record.is_file():
        return {}
    data = loads_json(ab.record.read_text(), ab.record)
    check_header(data, REPORT_FORMAT, REPORT_VERSION, ab.record, f"write it again with 'avoid ablation {ab.path}'")
    rows = data.get("rows")
    if not isinstance(rows, list) or not all(isinstance(r, dict) and isinstance(r.get("name"), str) for r in rows):
        raise AvoidError(
            f"{ab.record}: field 'rows' must be a list of lever rows; write it again with 'avoid ablation {ab.path}'"
        )
    return {r["name"]: r for r in rows}


def row_key(row: dict) -> dict | None:
    """The key a row was scored under (None for rows from before rows carried one)."""
    if "config" not in row or "code_sha256" not in row:
        return None
    return reuse.make_key(
        "ablation row",
        {"suite": row.get("suite", {}).get("sha256")},
        {"lever": row["config"]},
        {"modules": sorted(PIPELINE_CODE), "sha256": row["code_sha256"]},
    )


def wanted_row_key(config: dict, suite_sha: str) -> dict:
    return reuse.make_key("ablation row", {"suite": suite_sha}, {"lever": config}, reuse.code_key(*PIPELINE_CODE))


def _stale_reason(row: dict, config: dict, suite_sha: str) -> str | None:
    """Why a recorded row no longer stands for its lever as the file and the code say now, or None."""
    stored = row_key(row)
    if stored is None:  # where it came from is the row's 'source', shown beside it
        return "scored before rows kept their config and code"
    return reuse.mismatch(stored, wanted_row_key(config, suite_sha))


def provenance(config: dict) -> dict:
    return {
        "config": config,
        "config_sha256": reuse.json_digest(config),
        "code": code_provenance(),
        "code_sha256": reuse.code_digest(*PIPELINE_CODE),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d"),
    }


def run(
    path: str | Path,
    out: str | Path | None = None,
    only: list[str] | None = None,
    run_missing: bool = True,
    worlds_cache: str | Path = SUITE_WORLDS_CACHE,
    progress: bool = True,
    log=print,
    allow_dirty: bool = False,
    update_record: bool = True,
    cluster=None,
    run_search: bool = False,
) -> dict:
    """``update_record`` False leaves the committed record as it is (``make ablation`` writes only
    under runs/; ``make ablation-docs`` updates the record and the docs). With ``cluster`` (a Ray
    cluster), each lever's recordings, evals and suite flights run as its tasks (the same rows).
    ``run_search``: the file's ``search:`` section as Ray Tune trials (``search.py``), its best a row."""
    ab = load_ablation(path)
    if only:
        unknown = set(only) - {lv.name for lv in ab.levers}
        if unknown:
            raise AvoidError(f"ablation --only: no lever '{sorted(unknown)[0]}' in {ab.path}")
    if out:
        refuse_dirty_docs(Path(out), allow_dirty)
    if cluster is not None and run_missing:  # the levers side by side first, then their table as without Ray
        levers_side_by_side(path, only, worlds_cache, cluster, progress, log)
    if ab.kernels and run_missing:
        _check_kernels_here(ab)
    the_suite = _checked_focus(ab)
    table = _Table(ab, load_record(ab), the_suite.sha256, worlds_cache, progress, log, cluster)
    for lever in ab.levers:
        go = (not only or lever.name in only) and run_missing
        if lever.ensemble:
            table.ensemble_lever(lever, go)
        else:
            table.pipeline_lever(lever, go)
    if ab.search is not None:
        table.search_lever(run_search and run_missing)
    names = {lv.name for lv in ab.levers} | ({ab.search.name} if ab.search else set())
    for name, row in table.recorded.items():  # rows of levers this file no longer names: kept, shown as such
        if name not in names:
            table.rows.append({**row, "status": "stale", "stale_reason": f"no lever '{name}' in {ab.path}"})
    result = _report(ab, table)
    ab.runs_dir.mkdir(parents=True, exist_ok=True)
    write_json(ab.runs_dir / "ablation.json", result)
    if ab.record is not None and update_record:
        _update_record(ab, result, table.scored, log)
    elif ab.record is not None and table.scored:
        log(f"ablation: {ab.record} left as it is; 'make ablation-docs' adds the rows scored now")
    if out:
        write_pages(Path(out), result)
    return result


def _check_kernels_here(ab: Ablation) -> None:
    """A file that names ``kernels`` scores levers only in a process whose kernels are those."""
    why = kernels_mismatch(ab.kernels, numerics("cpu"))
    if why:
        env = f"ONEDNN_MAX_CPU_ISA={ab.kernels} ATEN_CPU_CAPABILITY={ab.kernels.lower()}"
        raise AvoidError(
            f"{ab.path}: field 'kernels' is {ab.kernels}, but this process: {why}; run it with {env} "
            f"(as make ablation-speed-avx2 does), or with --no-run for the table alone"
        )


def _checked_focus(ab: Ablation):
    """The ablation's suite, each family its ``focus`` names checked to be one of it."""
    the_suite = suite.load_suite(ab.suite)
    unknown = [f for f in ab.focus if f not in {g.name for g in the_suite.families}]
    if unknown:
        raise AvoidError(f"{ab.path}: field 'focus' names '{unknown[0]}', no family of {ab.suite}")
    return the_suite


def _report(ab: Ablation, table) -> dict:
    """The ablation report (avoid.ablation-report v1) of the rows the table holds."""
    return {
        "format": REPORT_FORMAT,
        "version": REPORT_VERSION,
        "file": str(ab.path),
        "sha256": sha256_file(ab.path),
        "code": code_provenance(),
        "baseline": ab.baseline,
        "split": ab.split,
        "focus": ab.focus,
        "record": str(ab.record) if ab.record else None,
        "rows": table.rows,
        "not_run": table.not_run,
    }


def run_lever(path: str | Path, name: str, worlds_cache: str | Path, cwd: str | None = None) -> dict:
    """One pipeline lever's run and validation suite, as ``run`` makes them (a Ray task of
    ``levers_side_by_side``); its row."""
    if cwd:
        os.chdir(cwd)  # a Ray worker starts elsewhere; the ablation file's paths are the checkout's
    ab = load_ablation(path)
    lever = next(lv for lv in ab.levers if lv.name == name)
    table = _Table(ab, load_record(ab), suite.load_suite(ab.suite).sha256, worlds_cache, False, lambda m: None)
    table.pipeline_lever(lever, True)
    return table.rows[-1]


@dataclass
class _Table:
    """The ablation table as it is filled, lever by lever: each row scored here (its pipeline and its
    validation suite, run where asked and missing), or taken from the committed record (and marked
    stale where its key no longer matches), or listed as not run."""

    ab: Ablation
    recorded: dict[str, dict]
    suite_sha: str
    worlds_cache: str | Path
    progress: bool
    log: Callable[[str], None]
    cluster: object = None  # a Ray cluster (util/cluster.py) for every recording, eval and suite flight
    rows: list[dict] = field(default_factory=list)
    not_run: list[dict] = field(default_factory=list)
    scored: list[str] = field(default_factory=list)
    finals: dict[str, Path] = field(default_factory=dict)

    def from_record(self, lever: Lever, config: dict, why_here: str) -> None:
        """The record's row for a lever not scored from this disk: recorded, or stale with the reason."""
        row = self.recorded.get(lever.name)
        if row is None:
            self.log(f"ablation: lever {lever.name}: {why_here}; listed as not run")
            self.not_run.append({"name": lever.name, "description": lever.description, "set": lever.overrides})
            return
        why = _stale_reason(row, config, self.suite_sha)
        stale = f", stale: {why}" if why else ""
        self.log(f"ablation: lever {lever.name}: {why_here}; its row comes from {self.ab.record}{stale}")
        self.rows.append({**row, "status": "stale" if why else "recorded", "stale_reason": why})

    def ensemble_lever(self, lever: Lever, go: bool) -> None:
        cfg, config = lever_config(self.ab, lever), {"ensemble": list(lever.ensemble)}
        where = (self.worlds_cache, self.progress, self.log, self.cluster)
        row = _ensemble_row(self.ab, lever, cfg, self.finals, go, *where)
        if row is None:
            self.from_record(lever, config, "no finished ensemble suite here")
            return
        self.rows.append({**row, **provenance(config), "status": "live", "stale_reason": None})
        if go:
            self.scored.append(lever.name)

    def pipeline_lever(self, lever: Lever, go: bool) -> None:
        """A lever's row from its pipeline run (made again where its key changed, when ``go``) and its suite."""
        cfg = lever_config(self.ab, lever)
        run_dir, config = Path(cfg.run_dir), result_config(cfg)
        if go:
            lever_runs.ensure_run(cfg, lever.name, self.log, self.progress, self.cluster)
        why = lever_runs.why_not_usable(cfg) or self.wrong_kernels(run_dir)
        if why:
            self.from_record(lever, config, f"its run in {run_dir} cannot be used ({why})")
            return
        report, ck = pipeline_final(run_dir)
        self.finals[lever.name] = ck
        have, why_not = self.suite_report(lever, cfg, run_dir, ck, go)
        if have is None:
            self.from_record(lever, config, why_not)
            return
        self.rows.append(_lever_row(self.ab, lever, run_dir, report, have, config))

    def wrong_kernels(self, run_dir: Path) -> str | None:
        """Why the lever's run did not fly with the file's ``kernels`` (None where it did, or the file names none)."""
        if not self.ab.kernels:
            return None
        report = loads_json((run_dir / REPORT_JSON).read_text(), run_dir / REPORT_JSON)
        return kernels_mismatch(self.ab.kernels, report.get("machine") or {})

    def search_lever(self, go: bool) -> None:
        """The search's row: its best trial's run and validation suite (searched now when ``go``)."""
        s = self.ab.search
        found = search.run(self.ab, self.worlds_cache, self.cluster, self.log) if go else search.finished(self.ab)
        if found is None:
            recorded = self.recorded.get(s.name, {}).get("config", {})
            self.from_record(Lever(s.name, s.description, [], []), recorded, "no search of these fields here")
            return
        best = found["trials"][found["best"]]
        lever, trial = Lever(s.name, s.description, best["set"], []), search.trial_lever(self.ab, best["set"])
        run_dir = Path(lever_config(self.ab, trial).run_dir)
        report, ck = pipeline_final(run_dir)
        done = run_dir / f"suite-{self.ab.split}" / SUITE_JSON
        have = loads_json(done.read_text(), done)
        row = _lever_row(self.ab, lever, run_dir, report, have, result_config(lever_config(self.ab, trial)))
        row["search"] = {"trials": len(found["trials"]), "file": str(self.ab.runs_dir / search.SEARCH_DIR)}
        self.rows.append(row)
        if go:
            self.scored.append(s.name)

    def suite_report(self, lever: Lever, cfg: Config, run_dir: Path, ck: Path, go: bool):
        """The lever's validation suite report (flown now when ``go``), or None and why it cannot be used."""
        suite_dir = run_dir / f"suite-{self.ab.split}"
        done = suite_dir / SUITE_JSON
        if go:
            self.log(f"ablation: lever {lever.name}: suite ({self.ab.split}) on {ck}")
            have = suite.run(
                copy.deepcopy(cfg),
                [(lever.name, ck)],
                self.ab.suite,
                suite_dir,
                self.ab.split,
                worlds_cache=self.worlds_cache,
                progress=self.progress,
                log=self.log,
                cluster=self.cluster,
            )
            self.scored.append(lever.name)
            return have, None
        have = loads_json(done.read_text(), done) if done.is_file() else None
        if have is None:
            return None, f"no suite report in {suite_dir}"
        if have["checkpoints"][0]["sha256"] != sha256_file(ck) or have["suite"]["sha256"] != self.suite_sha:
            return None, f"its suite report in {suite_dir} is of another checkpoint or suite file"
        return have, None


def _lever_row(ab: Ablation, lever: Lever, run_dir: Path, report: dict, have: dict, config: dict) -> dict:
    """A lever's live row: its pipeline's final variant and its suite's success per family."""
    fams = {f["name"]: f for f in have["families"]}
    return {
        "name": lever.name,
        "description": lever.description,
        "set": lever.overrides,
        "split": ab.split,
        "run": str(run_dir),
        "final": report["final"]["variant"],
        "unseen": report["final"]["unseen"],
        "canonical": report["final"]["canonical"],
        "checkpoint_sha256": have["checkpoints"][0]["sha256"],
        "suite": {
            "file": have["suite"]["file"],
            "sha256": have["suite"]["sha256"],
            "dir": str(run_dir / f"suite-{ab.split}"),
        },
        "families": {n: f["policies"][lever.name] for n, f in fams.items()},
        "forensics": _focus_forensics(ab, fams, lever.name),
        # the whole pipeline's wall time, and the processor it ran on: a lever's cost beside its quality
        "pipeline_s": report.get("elapsed_s"),
        "cpu_id": (report.get("machine") or {}).get("cpu_id"),
        "kernels": (report.get("machine") or {}).get("onednn_isa"),
        **provenance(config),
        "code": report.get("code"),
        "status": "live",
        "stale_reason": None,
    }


def _update_record(ab: Ablation, result: dict, scored: list[str], log) -> None:
    """Merge the rows scored now into the committed record; every other row stays as it was."""
    if not scored:
        return  # a table from what is there (--no-run) never rewrites the record
    old = loads_json(ab.record.read_text(), ab.record) if ab.record.is_file() else None
    if old is not None and old.get("file") not in (None, str(ab.path)):
        log(f"ablation: {ab.record} is the record of {old['file']}, not of {ab.path}: left as it is")
        return
    kept = {r["name"]: r for r in (old or {}).get("rows", [])}
    fresh = {
        r["name"]: {k: v for k, v in r.items() if k not in ("status", "stale_reason")}
        for r in result["rows"]
        if r["name"] in scored
    }
    order = [lv.name for lv in ab.levers] + [n for n in kept if n not in {lv.name for lv in ab.levers}]
    merged = [fresh.get(n) or kept[n] for n in order if n in fresh or n in kept]
    write_json(
        ab.record,
        {
            **result,
            "file": str(ab.path),
            "rows": merged,
            "not_run": [r for r in result["not_run"] if r["name"] not in kept],
        },
    )


def _ensemble_row(
    ab: Ablation, lever: Lever, cfg: Config, finals: dict, run: bool, worlds_cache, progress, log, cluster=None
) -> dict | None:
    """An ensemble lever: its members' final networks as one policy on the validation suite."""
    if any(m not in finals for m in lever.ensemble):
        log(f"ablation: lever {lever.name}: a member has no finished run here")
        return None
    folder = Path(cfg.run_dir)
    suite_dir = folder / f"suite-{ab.split}"
    spec = folder / "ensemble.json"
    done = suite_dir / SUITE_JSON
    if run:
        folder.mkdir(parents=True, exist_ok=True)
        write_ensemble([finals[m] for m in lever.ensemble], spec)
        log(f"ablation: lever {lever.name}: suite ({ab.split}) on the ensemble {spec}")
        suite.run(
            copy.deepcopy(cfg),
            [(lever.name, spec)],
            ab.suite,
            suite_dir,
            ab.split,
            worlds_cache=worlds_cache,
            progress=progress,
            log=log,
            cluster=cluster,
        )
    if not done.is_file() or not spec.is_file():
        return None
    have = loads_json(done.read_text(), done)
    members = [m["sha256"] for m in loads_json(spec.read_text(), spec)["members"]]
    if (
        have["checkpoints"][0]["sha256"] != sha256_file(spec)
        or members != [sha256_file(finals[m]) for m in lever.ensemble]
        or have["suite"]["sha256"] != suite.load_suite(ab.suite).sha256
    ):
        log(f"ablation: lever {lever.name}: its suite in {suite_dir} flew other members or another suite file")
        return None
    fams = {f["name"]: f for f in have["families"]}
    return {
        "name": lever.name,
        "description": lever.description,
        "set": [_ensemble_set(lever)],
        "split": ab.split,
        "run": str(folder),
        "final": "vote",
        "unseen": None,
        "canonical": None,
        "checkpoint_sha256": have["checkpoints"][0]["sha256"],
        "suite": {"file": have["suite"]["file"], "sha256": have["suite"]["sha256"], "dir": str(suite_dir)},
        "families": {n: f["policies"][lever.name] for n, f in fams.items()},
        "forensics": _focus_forensics(ab, fams, lever.name),
    }


def _focus_forensics(ab: Ablation, fams: dict, label: str) -> dict:
    """The lever's crash forensics (avoid.forensics' shares) on each focus family of the ablation file."""
    return {n: fams[n].get("forensics", {}).get(label) for n in ab.focus if n in fams}


def _ensemble_set(lever: Lever) -> str:
    return f"ensemble of {', '.join(lever.ensemble)}"


# ------------------------------------------------------------------ avoid ablation --ray
# `avoid ablation --ray`: the levers side by side, each lever's pipeline and validation suite one task
# asking ``--ray-cpus`` of a node, so N nodes run N levers at once.
#
# Each task runs ``ablation.run_lever`` on its node, in the checkout at the driver's path (the lever's
# config, the suite and the ablation file are read there), and writes the lever's run under the
# ablation's ``runs_dir`` there. Then ``ablation.run`` makes the table as without Ray: each lever's
# run is found under its key and not made again, and its suite flights are reused under theirs. So
# the runs folder must be one folder for all nodes (a shared filesystem, or one machine); without
# one, ``--ray`` spreads each lever's flights instead (``avoid ablation --ray`` with one lever).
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
        run_lever,
        [(absolute, name, str(Path(worlds_cache).resolve()), cwd) for name in levers],
        "ablation",
        lambda i, row: log(f"ablation: lever {row['name']} finished on the cluster"),
        lambda i: f"lever {levers[i]}",
        progress,
    )
