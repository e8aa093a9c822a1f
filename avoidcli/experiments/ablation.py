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

For each lever, in order: ``avoid pipeline`` into ``<runs_dir>/NAME`` unless a finished run is
there whose key (``lever-key.json``, ``reuse.make_key``: the lever's resolved config, the
pipeline's code) is the key of the lever now (a run made under another ``set:`` or other code is
moved aside to ``NAME.replaced`` and run again), then ``avoid suite`` on the run's final
checkpoint into ``<run>/suite-<split>/`` (the suite reuses flights only under its own key:
checkpoint, worlds, settings, code). Then the table, from those files only::

    <runs_dir>/ablation.json   format avoid.ablation-report v1: the file's sha256, the code that
                               wrote it (commit, dirty), and per lever a row (below)
    <out> (--out)              the markdown table (docs/ABLATION.md)

    <record>                   the committed copy of the rows (runs/ is never committed; a machine
                               that is lost takes its runs with it). Rows are merged into it by
                               lever name: a lever scored now replaces its row; every other row
                               stays as it is, whatever the ablation file says now. It is written
                               only by a run that scored something (never by --no-run) of the
                               ablation file it names (its ``file`` field).

A row: name, description, set, split, run, final, unseen, canonical, checkpoint_sha256, suite
(file, sha256, dir), families, and its provenance: ``config`` (the lever's resolved config, without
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
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from avoidcli.config import Config, ConfigError, apply_overrides, from_dict, load_config, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.docblocks import provenance_line
from avoidcli.formats.header import check_header
from avoidcli.learn.policies import write_ensemble
from avoidcli.stages import suite as robustness
from avoidcli.util import reuse
from avoidcli.util.fileio import loads_json, read_yaml, sha256_file, write_json, write_text
from avoidcli.util.paths import REPORT_JSON, SUITE_JSON, SUITE_WORLDS_CACHE
from avoidcli.util.provenance import code_provenance, describe_code, refuse_dirty_docs
from avoidcli.util.stats import format_group

from . import pipeline
from .studies import pipeline_final

ABLATION_FORMAT = "avoid.ablation"
ABLATION_VERSION = 1
FIX = "see the format in avoidcli/experiments/ablation.py and ablations/quick.yaml"


@dataclass
class Lever:
    name: str
    description: str
    overrides: list[str]
    ensemble: list[str]  # other levers whose final networks fly together (no pipeline of its own)


@dataclass
class Ablation:
    path: Path
    config: Path
    suite: Path
    split: str
    runs_dir: Path
    baseline: str
    levers: list[Lever]
    record: Path | None = None  # the committed copy of the report (rows of runs not on this disk)


@dataclass
class LeverFile:
    """A lever as the ablation file writes it."""

    name: str = ""  # the lever's name: its run folder under runs_dir and its row in the table
    description: str = ""
    set: list[str] = field(default_factory=list)  # KEY=VALUE overrides of the config
    ensemble: list[str] = field(default_factory=list)  # levers above it whose final networks fly together


@dataclass
class AblationFile:
    """An ablation file, read by the config's typed loader (unknown keys and wrong types name the field)."""

    format: str = ABLATION_FORMAT
    version: int = ABLATION_VERSION
    config: str = ""  # the pipeline config every lever starts from
    suite: str = ""  # the suite whose validation seeds score each lever
    split: str = "validation"  # always validation: levers are chosen on validation seeds only
    runs_dir: str = ""  # where each lever's pipeline runs
    record: str = ""  # the committed copy of the report (rows of runs not on this disk)
    baseline: str = ""  # the lever the others are read against
    levers: list[LeverFile] = field(default_factory=list)


def load_ablation(path: str | Path) -> Ablation:
    path = Path(path)
    if not path.is_file():
        raise AvoidError(f"{path}: ablation file not found; pass ablations/quick.yaml")
    data = read_yaml(path, "ablation file", f"fix the syntax ({FIX})")
    if not isinstance(data, dict):
        raise AvoidError(f"{path}: an ablation file is a mapping; {FIX}")
    check_header(data, ABLATION_FORMAT, ABLATION_VERSION, path, FIX)
    raw = from_dict(AblationFile, data, str(path))
    for key in ("config", "suite", "runs_dir", "baseline"):
        if not getattr(raw, key):
            raise AvoidError(f"{path}: field '{key}' must be a non-empty string; {FIX}")
    if raw.split != "validation":
        raise AvoidError(f"{path}: field 'split' is {raw.split!r}: levers are chosen on validation seeds only")
    levers, names = [], set()
    for i, lv in enumerate(raw.levers):
        if not lv.name:
            raise AvoidError(f"{path}: field 'levers[{i}].name' must be a non-empty string; {FIX}")
        if any(m not in names for m in lv.ensemble) or len(lv.ensemble) == 1:
            raise AvoidError(f"{path}: field 'levers[{i}].ensemble' must list two or more levers named above it")
        if lv.name in names:
            raise AvoidError(f"{path}: field 'levers[{i}].name' {lv.name!r} is used twice")
        names.add(lv.name)
        levers.append(Lever(lv.name, lv.description, lv.set, lv.ensemble))
    if raw.baseline not in names:
        raise AvoidError(f"{path}: field 'baseline' {raw.baseline!r} names no lever; pick one of {', '.join(names)}")
    return Ablation(
        path,
        Path(raw.config),
        Path(raw.suite),
        raw.split,
        Path(raw.runs_dir),
        raw.baseline,
        levers,
        Path(raw.record) if raw.record else None,
    )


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


LEVER_KEY = "lever-key.json"  # in a lever's run folder: the key its pipeline ran under
PIPELINE_CODE = ("avoidcli.experiments.pipeline", "avoidcli.stages.suite")  # what makes a row's numbers


def result_config(cfg: Config) -> dict:
    """The settings a lever's results depend on: its resolved config without the run folder and
    the worker counts (results never depend on them: make repro)."""

    def strip(d):
        return {k: strip(v) if isinstance(v, dict) else v for k, v in d.items() if k not in ("run_dir", "workers")}

    return strip(to_dict(cfg))


def lever_key(cfg: Config) -> dict:
    return reuse.make_key("lever run", {}, {"lever": result_config(cfg)}, reuse.code_key(*PIPELINE_CODE))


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


def _provenance(config: dict) -> dict:
    return {
        "config": config,
        "config_sha256": reuse.json_digest(config),
        "code": code_provenance(),
        "code_sha256": reuse.code_digest(*PIPELINE_CODE),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d"),
    }


def lever_config(ab: Ablation, lever: Lever) -> Config:
    base = load_config(ab.config)
    try:
        raw = apply_overrides(
            to_dict(base), [*lever.overrides, f"run_dir={ab.runs_dir / lever.name}"], f"{ab.path}: lever {lever.name}"
        )
        return from_dict(Config, raw, f"{ab.path}: lever {lever.name}")
    except ConfigError as e:
        raise AvoidError(str(e)) from None


def run(
    path: str | Path,
    out: str | Path | None = None,
    only: list[str] | None = None,
    run_missing: bool = True,
    worlds_cache: str | Path = SUITE_WORLDS_CACHE,
    progress: bool = True,
    log=print,
    allow_dirty: bool = False,
) -> dict:
    ab = load_ablation(path)
    if only:
        unknown = set(only) - {lv.name for lv in ab.levers}
        if unknown:
            raise AvoidError(f"ablation --only: no lever '{sorted(unknown)[0]}' in {ab.path}")
    if out:
        refuse_dirty_docs(Path(out), allow_dirty)
    rows, not_run, scored = [], [], []
    finals: dict[str, Path] = {}
    recorded = load_record(ab)
    suite_sha = sha256_file(ab.suite)

    def from_record(lever: Lever, config: dict, why_here: str) -> None:
        """The record's row for a lever not scored from this disk: recorded, or stale with the reason."""
        row = recorded.get(lever.name)
        if row is None:
            log(f"ablation: lever {lever.name}: {why_here}; listed as not run")
            not_run.append({"name": lever.name, "description": lever.description, "set": lever.overrides})
            return
        why = _stale_reason(row, config, suite_sha)
        log(
            f"ablation: lever {lever.name}: {why_here}; its row comes from {ab.record}"
            + (f", stale: {why}" if why else "")
        )
        rows.append({**row, "status": "stale" if why else "recorded", "stale_reason": why})

    for lever in ab.levers:
        cfg = lever_config(ab, lever)
        run_dir = Path(cfg.run_dir)
        wanted = not only or lever.name in only
        go = wanted and run_missing
        if lever.ensemble:
            config = {"ensemble": list(lever.ensemble)}
            row = _ensemble_row(ab, lever, cfg, finals, go, worlds_cache, progress, log)
            if row is None:
                from_record(lever, config, "no finished ensemble suite here")
            else:
                rows.append({**row, **_provenance(config), "status": "live", "stale_reason": None})
                scored.append(lever.name) if go else None
            continue
        config, key = result_config(cfg), lever_key(cfg)
        finished = (run_dir / REPORT_JSON).is_file()
        why = reuse.mismatch(reuse.read_key(run_dir / LEVER_KEY), key) if finished else "no finished run here"
        if why and go:
            if finished:
                aside = run_dir.with_name(run_dir.name + ".replaced")
                log(
                    f"ablation: lever {lever.name}: its run in {run_dir} does not match the lever now ({why}); "
                    f"moved to {aside}, running it again"
                )
                shutil.rmtree(aside, ignore_errors=True)
                run_dir.rename(aside)
            log(f"ablation: lever {lever.name}: pipeline into {run_dir}")
            pipeline.run(cfg, progress=progress, log=log)
            write_json(run_dir / LEVER_KEY, key)
            why = None
        if why:
            from_record(lever, config, f"its run in {run_dir} cannot be used ({why})")
            continue
        report, ck = pipeline_final(run_dir)
        finals[lever.name] = ck
        suite_dir = run_dir / f"suite-{ab.split}"
        done = suite_dir / SUITE_JSON
        if go:
            log(f"ablation: lever {lever.name}: suite ({ab.split}) on {ck}")
            have = robustness.run(
                copy.deepcopy(cfg),
                [(lever.name, ck)],
                ab.suite,
                suite_dir,
                ab.split,
                worlds_cache=worlds_cache,
                progress=progress,
                log=log,
            )
            scored.append(lever.name)
        else:
            have = loads_json(done.read_text(), done) if done.is_file() else None
            if have is not None and (
                have["checkpoints"][0]["sha256"] != sha256_file(ck) or have["suite"]["sha256"] != suite_sha
            ):
                from_record(lever, config, f"its suite report in {suite_dir} is of another checkpoint or suite file")
                continue
        if have is None:
            from_record(lever, config, f"no suite report in {suite_dir}")
            continue
        fams = {f["name"]: f for f in have["families"]}
        rows.append(
            {
                "name": lever.name,
                "description": lever.description,
                "set": lever.overrides,
                "split": ab.split,
                "run": str(run_dir),
                "final": report["final"]["variant"],
                "unseen": report["final"]["unseen"],
                "canonical": report["final"]["canonical"],
                "checkpoint_sha256": have["checkpoints"][0]["sha256"],
                "suite": {"file": have["suite"]["file"], "sha256": have["suite"]["sha256"], "dir": str(suite_dir)},
                "families": {n: f["policies"][lever.name] for n, f in fams.items()},
                **_provenance(config),
                "code": report.get("code"),
                "status": "live",
                "stale_reason": None,
            }
        )
    names = {lv.name for lv in ab.levers}
    for name, row in recorded.items():  # rows of levers this file no longer names: kept, and shown as such
        if name not in names:
            rows.append({**row, "status": "stale", "stale_reason": f"no lever '{name}' in {ab.path}"})
    result = {
        "format": REPORT_FORMAT,
        "version": REPORT_VERSION,
        "file": str(ab.path),
        "sha256": sha256_file(ab.path),
        "code": code_provenance(),
        "baseline": ab.baseline,
        "split": ab.split,
        "record": str(ab.record) if ab.record else None,
        "rows": rows,
        "not_run": not_run,
    }
    ab.runs_dir.mkdir(parents=True, exist_ok=True)
    write_json(ab.runs_dir / "ablation.json", result)
    if ab.record is not None:
        _update_record(ab, result, scored, log)
    if out:
        write_text(Path(out), markdown(result))
    return result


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
    ab: Ablation, lever: Lever, cfg: Config, finals: dict, run: bool, worlds_cache, progress, log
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
        robustness.run(
            copy.deepcopy(cfg),
            [(lever.name, spec)],
            ab.suite,
            suite_dir,
            ab.split,
            worlds_cache=worlds_cache,
            progress=progress,
            log=log,
        )
    if not done.is_file() or not spec.is_file():
        return None
    have = loads_json(done.read_text(), done)
    members = [m["sha256"] for m in loads_json(spec.read_text(), spec)["members"]]
    if (
        have["checkpoints"][0]["sha256"] != sha256_file(spec)
        or members != [sha256_file(finals[m]) for m in lever.ensemble]
        or have["suite"]["sha256"] != sha256_file(ab.suite)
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
    }


def _ensemble_set(lever: Lever) -> str:
    return f"ensemble of {', '.join(lever.ensemble)}"


def _overlap(a: dict, b: dict) -> bool:
    return a["ci95"][0] <= b["ci95"][1] and b["ci95"][0] <= a["ci95"][1]


def _row_commit(r: dict):
    return (r.get("code") or {}).get("commit") if isinstance(r.get("code"), dict) else r.get("code")


def markdown(result: dict) -> str:
    rows = result["rows"]
    base = next((r for r in rows if r["name"] == result["baseline"]), None)
    families = [f for f in (rows[0]["families"] if rows else {}) if f != "all"]
    commits = {_row_commit(r) for r in rows}
    one = next(iter(commits)) if len(commits) == 1 and None not in commits else None
    status = {
        s: sum(r.get("status", "recorded" if r.get("recorded") else "live") == s for r in rows)
        for s in ("live", "recorded", "stale")
    }
    where = (
        f"{status['live']} from this disk's runs, {status['recorded']} from `{result['record']}` (scored under "
        f"the same config, suite file and code as the file and the code say now), {status['stale']} *stale*: "
        "scored under other settings or code than now, or before rows kept their provenance (the reason is in "
        "the row); stale rows are kept, not dropped, until their lever is run again"
    )
    lines = [
        "<!-- generated by `avoid ablation` from the runs named in each row; do not edit by hand -->",
        provenance_line(one),
        f"Each lever is a whole quick pipeline (`{result['file']}`), its final network flown on the "
        f"{result['split']} seeds of the suite (never the test seeds). Success with 95% Wilson intervals; "
        "'inside the noise' where the pooled interval overlaps the baseline's, 'outside the noise' where not. "
        f"Rows: {where}. Each row names the commit of the code that scored it.",
        "",
        "| lever | overrides | run | final | run's 20 unseen | run's canonical | validation suite, all families "
        "| in distribution | out of distribution | against the baseline |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        allg, ind = r["families"].get("all"), r["families"].get("in_distribution")
        ood = [r["families"][f] for f in families if f != "in_distribution"]
        k, n = sum(g["successes"] for g in ood), sum(g["worlds"] for g in ood)
        oodg = {"successes": k, "worlds": n} if n else None
        if base is None or r is base:
            verdict = "baseline" if r is base else "-"
        else:
            b = base["families"]["all"]
            diff = allg["success_rate"] - b["success_rate"]
            verdict = f"{100 * diff:+.0f} points" + (
                " (inside the noise)"
                if _overlap(allg, b)
                else f" ({'better' if diff > 0 else 'worse'}, outside the noise)"
            )
        sets = "<br>".join(f"`{s}`" for s in r["set"]) or "(none)"
        state = r.get("status", "recorded" if r.get("recorded") else "live")
        made = describe_code(r.get("code")) + (f", {r['source']}" if r.get("source") else "")
        where = (
            f"`{r['run']}` ({made})"
            + {"live": "", "recorded": " (*recorded*)", "stale": f" (*stale*: {r.get('stale_reason')})"}[state]
        )
        lines.append(
            f"| **{r['name']}**: {r['description']} | {sets} | {where} | {r['final']} | "
            f"{format_group(r['unseen'])} | {format_group(r['canonical'])} | {format_group(allg)} | "
            f"{format_group(ind)} | {format_group(oodg)} | {verdict} |"
        )
    for r in result.get("not_run", []):
        sets = "<br>".join(f"`{s}`" for s in r["set"]) or "(none)"
        lines.append(
            f"| **{r['name']}**: {r['description']} | {sets} | not run yet (`avoid ablation {result['file']} "
            f"--only {r['name']}`) | - | - | - | - | - | - | - |"
        )
    lines += [
        "",
        "Per family (validation seeds):",
        "",
        "| lever | " + " | ".join(families) + " |",
        "|---|" + "---|" * len(families),
    ]
    for r in rows:
        lines.append(
            f"| {r['name']} | "
            + " | ".join(f"{r['families'][f]['successes']}/{r['families'][f]['worlds']}" for f in families)
            + " |"
        )
    return "\n".join(lines) + "\n"
