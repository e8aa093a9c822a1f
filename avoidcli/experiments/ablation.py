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

For each lever, in order: ``avoid pipeline`` (skipped when ``<run>/report.json`` is there: a
run interrupted part-way is run again), then ``avoid suite`` on the run's final checkpoint
(skipped when its ``suite.json`` names that checkpoint's sha256), into
``<run>/suite-<split>/``. Then the table, from those files only::

    <runs_dir>/ablation.json   format avoid.ablation-report v1: the file's sha256, and per lever:
                               name, description, set, run, final variant, the run's own unseen
                               and canonical rows, the suite's pooled and per-family groups
    <out> (--out)              the markdown table (docs/ABLATION.md)

    <record>                   the same report, committed beside the ablation file: a lever whose
                               run is not on this disk (runs/ is never committed; a machine that
                               is lost takes its runs with it) keeps its row from the record when
                               the record's row has the same name, overrides, split and suite
                               sha256; the table marks such rows 'recorded'. A lever run again
                               replaces its recorded row.

A lever's difference from the baseline is called inside the noise when the two pooled
validation intervals overlap.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

from avoidcli.config import Config, ConfigError, apply_overrides, from_dict, load_config, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.header import check_header
from avoidcli.learn.models import write_ensemble
from avoidcli.stages import suite as robustness
from avoidcli.util.fileio import loads_json, read_yaml, sha256_file, write_json, write_text
from avoidcli.util.paths import REPORT_JSON, SUITE_JSON, SUITE_WORLDS_CACHE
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


def load_ablation(path: str | Path) -> Ablation:
    path = Path(path)
    if not path.is_file():
        raise AvoidError(f"{path}: ablation file not found; pass ablations/quick.yaml")
    data = read_yaml(path, "ablation file", f"fix the syntax ({FIX})")
    if not isinstance(data, dict):
        raise AvoidError(f"{path}: an ablation file is a mapping; {FIX}")
    check_header(data, ABLATION_FORMAT, ABLATION_VERSION, path, FIX)
    known = {"format", "version", "config", "suite", "split", "runs_dir", "record", "baseline", "levers"}
    if set(data) - known:
        raise AvoidError(f"{path}: unknown field '{sorted(set(data) - known)[0]}'; {FIX}")
    for key in ("config", "suite", "runs_dir", "baseline"):
        if not isinstance(data.get(key), str) or not data[key]:
            raise AvoidError(f"{path}: field '{key}' must be a non-empty string; {FIX}")
    if "record" in data and (not isinstance(data["record"], str) or not data["record"]):
        raise AvoidError(f"{path}: field 'record' must be a non-empty path; {FIX}")
    split = data.get("split", "validation")
    if split != "validation":
        raise AvoidError(f"{path}: field 'split' is {split!r}: levers are chosen on validation seeds only")
    levers, names = [], set()
    for i, lv in enumerate(data.get("levers") or []):
        if (not isinstance(lv, dict) or set(lv) - {"name", "description", "set", "ensemble"}
                or not isinstance(lv.get("name"), str)):
            raise AvoidError(f"{path}: field 'levers[{i}]' must be a mapping of name, description, set or ensemble; {FIX}")
        members = lv.get("ensemble") or []
        if not isinstance(members, list) or any(m not in names for m in members) or len(members) == 1:
            raise AvoidError(f"{path}: field 'levers[{i}].ensemble' must list two or more levers named above it")
        sets = lv.get("set") or []
        if not isinstance(sets, list) or not all(isinstance(s, str) for s in sets):
            raise AvoidError(f"{path}: field 'levers[{i}].set' must be a list of KEY=VALUE strings")
        if lv["name"] in names:
            raise AvoidError(f"{path}: field 'levers[{i}].name' {lv['name']!r} is used twice")
        names.add(lv["name"])
        levers.append(Lever(lv["name"], str(lv.get("description", "")), sets, members))
    if data["baseline"] not in names:
        raise AvoidError(f"{path}: field 'baseline' {data['baseline']!r} names no lever; pick one of {', '.join(names)}")
    return Ablation(path, Path(data["config"]), Path(data["suite"]), split, Path(data["runs_dir"]), data["baseline"],
                    levers, Path(data["record"]) if data.get("record") else None)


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
        raise AvoidError(f"{ab.record}: field 'rows' must be a list of lever rows; write it again with "
                         f"'avoid ablation {ab.path}'")
    return {r["name"]: r for r in rows}


def _recorded_row(recorded: dict[str, dict], lever: Lever, sets: list[str], split: str, suite_sha: str) -> dict | None:
    """The record's row for a lever whose run is not here, when it was scored the way this file says."""
    row = recorded.get(lever.name)
    if row is None or row.get("set") != sets or row.get("split", split) != split:
        return None
    if row.get("suite", {}).get("sha256") != suite_sha:
        return None
    return {**row, "recorded": True}


def lever_config(ab: Ablation, lever: Lever) -> Config:
    base = load_config(ab.config)
    try:
        raw = apply_overrides(to_dict(base), [*lever.overrides, f"run_dir={ab.runs_dir / lever.name}"],
                              f"{ab.path}: lever {lever.name}")
        return from_dict(Config, raw, f"{ab.path}: lever {lever.name}")
    except ConfigError as e:
        raise AvoidError(str(e)) from None


def run(path: str | Path, out: str | Path | None = None, only: list[str] | None = None, run_missing: bool = True,
        worlds_cache: str | Path = SUITE_WORLDS_CACHE, progress: bool = True, log=print) -> dict:
    ab = load_ablation(path)
    if only:
        unknown = set(only) - {lv.name for lv in ab.levers}
        if unknown:
            raise AvoidError(f"ablation --only: no lever '{sorted(unknown)[0]}' in {ab.path}")
    rows, not_run = [], []
    finals: dict[str, Path] = {}
    recorded = load_record(ab)
    suite_sha = sha256_file(ab.suite)
    for lever in ab.levers:
        cfg = lever_config(ab, lever)
        run_dir = Path(cfg.run_dir)
        wanted = not only or lever.name in only
        if lever.ensemble:
            row = _ensemble_row(ab, lever, cfg, finals, wanted and run_missing, worlds_cache, progress, log)
            if row is None:
                row = _recorded_row(recorded, lever, [_ensemble_set(lever)], ab.split, suite_sha)
            if row is None:
                not_run.append({"name": lever.name, "description": lever.description, "set": []})
            else:
                rows.append(row)
            continue
        if wanted and run_missing and not (run_dir / REPORT_JSON).is_file():
            log(f"ablation: lever {lever.name}: pipeline into {run_dir}")
            pipeline.run(cfg, progress=progress, log=log)
        if not (run_dir / REPORT_JSON).is_file():
            row = _recorded_row(recorded, lever, lever.overrides, ab.split, suite_sha)
            if row is not None:
                log(f"ablation: lever {lever.name}: no run in {run_dir}; its row comes from {ab.record}")
                rows.append(row)
                continue
            log(f"ablation: lever {lever.name}: no finished run in {run_dir}; listed as not run")
            not_run.append({"name": lever.name, "description": lever.description, "set": lever.overrides})
            continue
        report, ck = pipeline_final(run_dir)
        finals[lever.name] = ck
        suite_dir = run_dir / f"suite-{ab.split}"
        done = suite_dir / SUITE_JSON
        have = loads_json(done.read_text(), done) if done.is_file() else None
        if wanted and run_missing and (have is None or have["checkpoints"][0]["sha256"] != sha256_file(ck)):
            log(f"ablation: lever {lever.name}: suite ({ab.split}) on {ck}")
            have = robustness.run(copy.deepcopy(cfg), [(lever.name, ck)], ab.suite, suite_dir, ab.split,
                                  worlds_cache=worlds_cache, progress=progress, log=log)
        if have is None and (row := _recorded_row(recorded, lever, lever.overrides, ab.split, suite_sha)) is not None:
            log(f"ablation: lever {lever.name}: no suite report in {suite_dir}; its row comes from {ab.record}")
            rows.append(row)
            continue
        if have is None:
            log(f"ablation: lever {lever.name}: no suite report in {suite_dir}; listed as not run")
            not_run.append({"name": lever.name, "description": lever.description, "set": lever.overrides})
            continue
        fams = {f["name"]: f for f in have["families"]}
        rows.append({"name": lever.name, "description": lever.description, "set": lever.overrides, "split": ab.split,
                     "run": str(run_dir),
                     "final": report["final"]["variant"], "unseen": report["final"]["unseen"],
                     "canonical": report["final"]["canonical"], "checkpoint_sha256": have["checkpoints"][0]["sha256"],
                     "suite": {"file": have["suite"]["file"], "sha256": have["suite"]["sha256"], "dir": str(suite_dir)},
                     "families": {n: f["policies"][lever.name] for n, f in fams.items()}})
    result = {"format": REPORT_FORMAT, "version": REPORT_VERSION, "file": str(ab.path), "sha256": sha256_file(ab.path),
              "baseline": ab.baseline, "split": ab.split, "record": str(ab.record) if ab.record else None,
              "rows": rows, "not_run": not_run}
    ab.runs_dir.mkdir(parents=True, exist_ok=True)
    write_json(ab.runs_dir / "ablation.json", result)
    if ab.record is not None:
        write_json(ab.record, result)
    if out:
        write_text(Path(out), markdown(result))
    return result


def _ensemble_row(ab: Ablation, lever: Lever, cfg: Config, finals: dict, run: bool, worlds_cache, progress,
                  log) -> dict | None:
    """An ensemble lever: its members' final networks as one policy on the validation suite."""
    if any(m not in finals for m in lever.ensemble):
        log(f"ablation: lever {lever.name}: a member has no finished run; listed as not run")
        return None
    folder = Path(cfg.run_dir)
    suite_dir = folder / f"suite-{ab.split}"
    spec = folder / "ensemble.json"
    done = suite_dir / SUITE_JSON
    if run:
        folder.mkdir(parents=True, exist_ok=True)
        write_ensemble([finals[m] for m in lever.ensemble], spec)
        if not done.is_file() or loads_json(done.read_text(), done)["checkpoints"][0]["sha256"] != sha256_file(spec):
            log(f"ablation: lever {lever.name}: suite ({ab.split}) on the ensemble {spec}")
            robustness.run(copy.deepcopy(cfg), [(lever.name, spec)], ab.suite, suite_dir, ab.split,
                           worlds_cache=worlds_cache, progress=progress, log=log)
    if not done.is_file():
        return None
    have = loads_json(done.read_text(), done)
    fams = {f["name"]: f for f in have["families"]}
    return {"name": lever.name, "description": lever.description, "set": [_ensemble_set(lever)], "split": ab.split,
            "run": str(folder), "final": "vote", "unseen": None, "canonical": None,
            "checkpoint_sha256": have["checkpoints"][0]["sha256"],
            "suite": {"file": have["suite"]["file"], "sha256": have["suite"]["sha256"], "dir": str(suite_dir)},
            "families": {n: f["policies"][lever.name] for n, f in fams.items()}}


def _ensemble_set(lever: Lever) -> str:
    return f"ensemble of {', '.join(lever.ensemble)}"


def _overlap(a: dict, b: dict) -> bool:
    return a["ci95"][0] <= b["ci95"][1] and b["ci95"][0] <= a["ci95"][1]


def markdown(result: dict) -> str:
    rows = result["rows"]
    base = next((r for r in rows if r["name"] == result["baseline"]), None)
    families = [f for f in (rows[0]["families"] if rows else {}) if f != "all"]
    lines = [
        "<!-- generated by `avoid ablation` from the runs named in each row; do not edit by hand -->",
        f"Each lever is a whole quick pipeline (`{result['file']}`), its final network flown on the "
        f"{result['split']} seeds of the suite (never the test seeds). Success with 95% Wilson intervals; "
        "'inside the noise' where the pooled interval overlaps the baseline's, 'outside the noise' where not."
        + (f" Rows marked *recorded* come from `{result['record']}`, the report written when their run was last "
           "scored; their run folders are not on the disk that wrote this table."
           if any(r.get("recorded") for r in rows) else ""), "",
        "| lever | overrides | run | final | run's 20 unseen | run's canonical | validation suite, all families "
        "| in distribution | out of distribution | against the baseline |",
        "|---|---|---|---|---|---|---|---|---|---|"]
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
            verdict = f"{100 * diff:+.0f} points" + (" (inside the noise)" if _overlap(allg, b)
                                                     else f" ({'better' if diff > 0 else 'worse'}, outside the noise)")
        sets = "<br>".join(f"`{s}`" for s in r["set"]) or "(none)"
        where = f"`{r['run']}`" + (" (*recorded*)" if r.get("recorded") else "")
        lines.append(f"| **{r['name']}**: {r['description']} | {sets} | {where} | {r['final']} | "
                     f"{format_group(r['unseen'])} | {format_group(r['canonical'])} | {format_group(allg)} | "
                     f"{format_group(ind)} | {format_group(oodg)} | {verdict} |")
    for r in result.get("not_run", []):
        sets = "<br>".join(f"`{s}`" for s in r["set"]) or "(none)"
        lines.append(f"| **{r['name']}**: {r['description']} | {sets} | not run yet (`avoid ablation {result['file']} "
                     f"--only {r['name']}`) | - | - | - | - | - | - | - |")
    lines += ["", "Per family (validation seeds):", "", "| lever | " + " | ".join(families) + " |",
              "|---|" + "---|" * len(families)]
    for r in rows:
        lines.append(f"| {r['name']} | " + " | ".join(
            f"{r['families'][f]['successes']}/{r['families'][f]['worlds']}" for f in families) + " |")
    return "\n".join(lines) + "\n"
