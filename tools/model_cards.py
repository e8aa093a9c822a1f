"""`python -m tools results models`: models/README.md, a card for every file the models folder ships, each
computed from the file itself and a suite report.

The page is one generated block (``models``, tools/docblocks.py) under a title::

    # Shipped checkpoints

    <!-- models:begin -->
    <!-- avoid:provenance run=<the suite report's commit> ... -->
    what the folder holds, which checkpoint is the default, which suite report gave the rows
    ## <default>.pt (default)       its card first
    ## <name>.pt ...                every other checkpoint, by name
    ## <name>.json ...              every ensemble (avoid.ensemble), by name
    <!-- models:end -->

A checkpoint's card: its recipe (the fields of its stored config that differ from the built-in
quick config, paths left out), its network and schedule, the commands that made and shipped it
(from ``shipped_from``), its data and offline metrics, where it was trained and at which commit
where it recorded them, its digests, and its row of the suite report (matched by the file's
sha256; the report's split must be ``test``). An ensemble's card: its members (linked to their
cards) and its suite row. ``manifest.json`` (the folder's digest list) has no card.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

from avoidcli.config import Config, ModelConfig, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.checkpoint import (
    TRAIN_MANIFEST,
    TRAIN_MANIFEST_FORMAT,
    TRAIN_MANIFEST_VERSION,
    load_checkpoint,
    weights_digest,
)
from avoidcli.formats.header import read_json
from avoidcli.formats.suite_report import load_report
from avoidcli.learn.policies import ENSEMBLE_FORMAT, ENSEMBLE_VERSION
from avoidcli.render.markdown import percent
from avoidcli.util.fileio import sha256_file, write_text
from avoidcli.util.markdown import md_table
from avoidcli.util.paths import RESOLVED_CONFIG, SUITE_JSON
from avoidcli.util.provenance import describe_code, refuse_dirty_docs
from avoidcli.util.stats import format_group
from tools.blocks import flown_at, write_block
from tools.docblocks import dirty_note, provenance_line

BLOCK = "models"
TITLE = "# Shipped checkpoints"
README = "README.md"
ABLATION_FILE = "ablations/quick.yaml"  # the file whose levers wrote runs/ablation/<lever>/
SCHEDULE = ("epochs", "batch_size", "lr", "lr_schedule", "weight_decay", "seed")  # train fields of the schedule
NOT_FLOWN = "not flown on the suite's test seeds by the report given"


# ------------------------------------------------------------------ recipe
def flatten(tree: dict, prefix: str = "") -> dict:
    """A nested config dict as dotted keys (``train.photometric.prob``); lists stay values."""
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict) and value:
            out.update(flatten(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def _show(value) -> str:
    """A value as ``--set`` takes it (YAML: lists in brackets, true/false)."""
    return value if isinstance(value, str) else json.dumps(value)


def _is_path(key: str, value, run_dir: str) -> bool:
    """run_dir itself, and any value naming a file of the run (its run_dir or '{run_dir}' in it)."""
    values = value if isinstance(value, list) else [value]
    return key == "run_dir" or any(
        isinstance(v, str) and ((run_dir and run_dir in v) or "{run_dir}" in v) for v in values
    )


def recipe(config: dict) -> tuple[list[str], list[str]]:
    """The stored config's fields that differ from the built-in quick config, as ``key=value``
    (paths left out), and the built-in fields it does not have (it was written before them)."""
    ours, base = flatten(config), flatten(to_dict(Config()))
    run_dir = str(config.get("run_dir", ""))
    differ = [
        f"{k}={_show(v)}" for k, v in ours.items() if (k not in base or base[k] != v) and not _is_path(k, v, run_dir)
    ]
    return differ, [k for k in base if k not in ours]


def made_by(shipped_from: dict | None, run_dir: str, to: Path) -> str:
    """The commands that made the checkpoint and shipped it to ``to``, from its ``shipped_from``."""
    if not shipped_from:
        return "not recorded (no `shipped_from` in the checkpoint)"
    src = Path(shipped_from["path"])
    if src.parts[:2] == ("runs", "ablation") and len(src.parts) > 3:
        run, first = Path(*src.parts[:3]), f"avoid ablation {ABLATION_FILE} --only {src.parts[2]}"
    else:
        run = src.parents[2] if len(src.parts) > 3 else src.parent
        first = f"avoid pipeline --config {run / RESOLVED_CONFIG}"
    text = f"`{first}`, then `avoid ship {src} --to {to}`"
    if run_dir and Path(run_dir) != run:
        text += f" (the run's config names run_dir `{run_dir}`)"
    return text


# ------------------------------------------------------------------ the suite
def read_suite(suite_dir: Path) -> dict:
    fix = f"run the suite into {suite_dir} first (make suite), or pass --suite DIR of a finished one"
    return load_report(Path(suite_dir) / SUITE_JSON, fix)


def suite_section(report: dict, suite_dir: Path, file_sha: str) -> list[str]:
    """The card's suite rows: each family's success of the report's checkpoint with this file's
    sha256 beside the baselines, the pooled 'all' row first; the 'not flown' sentence when none."""
    where = f"`{Path(suite_dir) / SUITE_JSON}`"
    label = next((c["label"] for c in report["checkpoints"] if c.get("sha256") == file_sha), None)
    if report.get("split") != "test" or label is None:
        why = f", whose split is {report.get('split')}" if report.get("split") != "test" else ""
        return [f"- **Suite**: {NOT_FLOWN} ({where}{why})."]
    order = sorted(report["families"], key=lambda f: (f["name"] != "all", f["name"] != "in_distribution"))
    rows = [
        [f["name"], f["worlds"], *(format_group(f["policies"].get(p)) for p in (label, "scripted", "straight"))]
        for f in order
    ]
    return [
        f"- **Suite** ({where}, test seeds, label `{label}`): worlds crossed, 95% Wilson interval:",
        "",
        md_table(["family", "worlds", "this file", "scripted", "straight"], rows).rstrip("\n"),
    ]


# ------------------------------------------------------------------ cards
def _anchor(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation gone, spaces as '-'."""
    return re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")


def _heading(name: str, default: bool) -> str:
    return f"{name} (default)" if default else name


def _describe_compute(c: dict | None) -> str:
    """A checkpoint's ``compute`` (learn.hardware.numerics) in words."""
    if not c:
        return "not recorded in the checkpoint"
    where = f"GPU {c['gpu']}" if c.get("gpu") else f"{c.get('device', 'cpu')}, {c.get('cpu_model', '?')}"
    ident = f" ({c['cpu_id']})" if c.get("cpu_id") else ""
    kernels = (
        f"; kernels: ATen {c.get('aten_isa')}, oneDNN {c.get('onednn_isa')}, {c.get('threads')} threads"
        if c.get("aten_isa")
        else ""
    )
    return f"{where}{ident}, {c.get('precision', 'precision not recorded')}{kernels}"


def _metrics(m: dict) -> str:
    shown = lambda k, v: percent(v, 1) if k.endswith("/acc") else f"{v:.4g}"  # noqa: E731
    return ", ".join(f"{k} {shown(k, v)}" for k, v in m.items() if k not in ("step", "epoch"))


def _model(model_config: dict) -> str:
    """The network's kind and widths; the fields the checkpoint predates take today's defaults (as on load)."""
    base = to_dict(ModelConfig())
    shown = [f"{k} {_show(model_config[k])}" for k in base if k in model_config]
    missing = [f"{k} {_show(v)}" for k, v in base.items() if k not in model_config]
    return ", ".join(shown) + (f" (not stored, loaded as today's default: {', '.join(missing)})" if missing else "")


def _schedule(ck: dict) -> str:
    train = ck["config"].get("train", {})
    fields = ", ".join(f"train.{k} {_show(train[k]) if k in train else 'not recorded'}" for k in SCHEDULE)
    dagger = ck["config"].get("dagger", {})
    rounds = f"; dagger.rounds {dagger['rounds']}, dagger.epochs {dagger['epochs']}" if "rounds" in dagger else ""
    return f"{fields}{rounds}; saved at step {ck['step']} (epoch {ck.get('epoch', '?')})"


def _weights(ck: dict) -> str:
    if "weights_sha256" in ck:
        return f"`{ck['weights_sha256']}`"
    return f"not stored (written before the digest; its weights hash to `{weights_digest(ck['model_state'])}`)"


def checkpoint_card(path: Path, ck: dict, file_sha: str, listed: str | None, report: dict, suite_dir: Path) -> list:
    """A checkpoint's card (markdown lines below its heading)."""
    differ, predates = recipe(ck["config"])
    data = ck["data"]
    size = "x".join(str(v) for v in data["image_size"])
    split = ck["config"].get("preprocess", {}).get("split")
    split = f"split by {split}" if split else "split not recorded"
    code = ck.get("code") or ck["config"].get("code")
    listing = "listed in manifest.json" if listed == file_sha else "not listed in manifest.json"
    lines = [
        f"- **Made by**: {made_by(ck.get('shipped_from'), str(ck['config'].get('run_dir', '')), path)}",
        f"- **Network**: {_model(ck['model_config'])}",
        f"- **Schedule**: {_schedule(ck)}",
        "- **Recipe** (its stored config where it differs from the built-in quick config, `avoid config`; "
        "paths left out): " + (", ".join(f"`{d}`" for d in differ) or "the built-in config itself"),
    ]
    if predates:
        lines.append(f"- **Not in its config** (written before these fields): {', '.join(f'`{k}`' for k in predates)}")
    lines += [
        f"- **Data**: {data['train_clips']} train clips, {data['test_clips']} test clips ({split}), "
        f"clips of {data['clip_length']} frames at {size}",
        f"- **Offline** (step {ck['metrics'].get('step', ck['step'])}): {_metrics(ck['metrics'])}",
        f"- **Trained on**: {_describe_compute(ck.get('compute'))}",
        f"- **Code**: {describe_code(code) if code else 'not recorded in the checkpoint'}",
        f"- **Digests**: weights_sha256 {_weights(ck)}; file sha256 `{file_sha}` ({listing})",
    ]
    return lines + suite_section(report, suite_dir, file_sha)


def ensemble_card(path: Path, spec: dict, file_sha: str, cards: dict, report: dict, suite_dir: Path) -> list:
    """An ensemble's card: its members, linked to their cards, and its suite row."""
    members = []
    for i, m in enumerate(spec.get("members") or []):
        member = path.parent / m["path"]
        if not member.is_file() or sha256_file(member) != m.get("sha256"):
            raise AvoidError(
                f"{path}: members[{i}] ({member}) is missing or not the file listed (sha256); "
                "write the ensemble again with 'avoid ensemble'"
            )
        heading = cards.get(member.name) if member.parent.resolve() == path.parent.resolve() else None
        link = f"[{member.name}](#{_anchor(heading)})" if heading else f"`{member}` (no card: not in this folder)"
        members.append(f"{link} (sha256 `{m['sha256'][:16]}`)")
    written = " ".join(str(path.parent / m["path"]) for m in spec["members"])
    return [
        f"An ensemble ({ENSEMBLE_FORMAT} v{ENSEMBLE_VERSION}): its members fly as one, their softmax "
        "averaged each tick.",
        "",
        f"- **Members**: {', '.join(members)}",
        f"- **Written by**: `avoid ensemble {written} --out {path}`",
        f"- **Digests**: file sha256 `{file_sha}`",
        *suite_section(report, suite_dir, file_sha),
    ]


# ------------------------------------------------------------------ the page
def _files(models_dir: Path, into: Path | None) -> tuple[list[Path], list[Path]]:
    """The folder's checkpoints and ensembles (its digest list and the page itself aside)."""
    skip = {TRAIN_MANIFEST, README} | (
        {into.name} if into is not None and into.parent.resolve() == models_dir else set()
    )
    checkpoints, ensembles = [], []
    for p in sorted(models_dir.iterdir()):
        if p.name in skip or p.name.startswith("."):
            continue
        if p.suffix == ".pt":
            checkpoints.append(p)
        elif p.suffix == ".json":
            ensembles.append(p)
        else:
            raise AvoidError(
                f"{p}: neither a checkpoint (.pt) nor an ensemble (.json), so it gets no card; "
                f"move it out of {p.parent}"
            )
    return checkpoints, ensembles


def _listed(models_dir: Path) -> dict:
    path = models_dir / TRAIN_MANIFEST
    if not path.is_file():
        return {}
    fix = f"ship the checkpoints again with 'avoid ship CK --to {models_dir}/NAME.pt'"
    return read_json(path, TRAIN_MANIFEST_FORMAT, TRAIN_MANIFEST_VERSION, fix).get("files") or {}


def _load(path: Path) -> dict:
    """A shipped checkpoint (checked against manifest.json, or its weights digest) with what a card reads."""
    ck = load_checkpoint(path)
    for key in ("config", "model_config", "data", "metrics", "step"):
        if not isinstance(ck.get(key), (dict, int)):
            raise AvoidError(f"{path}: no '{key}' in the checkpoint; ship one that 'avoid train' wrote (avoid ship)")
    return ck


def _oldest(codes: list):
    """Of the reports' code provenances, the one whose commit is an ancestor of every other's (an
    unrecorded one wins: then nothing younger can be claimed); the first where none is."""
    known = [c for c in codes if isinstance(c, dict) and c.get("commit") not in (None, "", "unknown")]
    if len(known) < len(codes):
        return next(c for c in codes if c not in known)

    def ancestor(a: str, b: str) -> bool:
        return subprocess.run(["git", "merge-base", "--is-ancestor", a, b], capture_output=True).returncode == 0

    return next((c for c in known if all(ancestor(c["commit"], o["commit"]) for o in known)), known[0])


def _flown_by(reports: list[tuple[Path, dict]], file_sha: str) -> tuple[Path, dict]:
    """The first suite report (folder, report) that flew the file of ``file_sha`` on its test seeds, else the first."""
    for suite_dir, report in reports:
        if report.get("split") == "test" and any(c.get("sha256") == file_sha for c in report["checkpoints"]):
            return suite_dir, report
    return reports[0]


def models_block(models_dir: Path, suite_dirs, default: Path, into: Path | None = None) -> str:
    """The page's block: a card for every checkpoint and ensemble of ``models_dir``, ``default``'s
    first and marked, each with its rows of the first suite report of ``suite_dirs`` (one folder or
    several) that flew it."""
    suite_dirs = [Path(d) for d in ([suite_dirs] if isinstance(suite_dirs, (str, Path)) else suite_dirs)]
    models_dir, default = Path(models_dir), Path(default)
    if not models_dir.is_dir():
        raise AvoidError(f"{models_dir}: not a folder; pass the models folder (models)")
    reports = [(d, read_suite(d)) for d in suite_dirs]
    code = _oldest([r.get("code") for _, r in reports])  # the block is as old as its oldest report
    checkpoints, ensembles = _files(models_dir.resolve(), into)
    names = [p.name for p in checkpoints]
    if default.resolve().parent != models_dir.resolve() or default.name not in names:
        raise AvoidError(f"--default {default}: not a checkpoint of {models_dir}; pass one of {', '.join(names)}")
    checkpoints.sort(key=lambda p: p.name != default.name)
    headings = {p.name: _heading(p.name, p.name == default.name) for p in checkpoints + ensembles}
    listed = _listed(models_dir)
    cards = []
    for p in checkpoints:
        ck = _load(models_dir / p.name)
        sha = sha256_file(p)
        suite_dir, report = _flown_by(reports, sha)
        cards += [
            f"## {headings[p.name]}",
            "",
            *checkpoint_card(models_dir / p.name, ck, sha, listed.get(p.name), report, suite_dir),
            "",
        ]
    for p in ensembles:
        spec = read_json(p, ENSEMBLE_FORMAT, ENSEMBLE_VERSION, "write it again with 'avoid ensemble'")
        suite_dir, report = _flown_by(reports, sha256_file(p))
        card = ensemble_card(models_dir / p.name, spec, sha256_file(p), headings, report, suite_dir)
        cards += [f"## {headings[p.name]}", "", *card, ""]
    suites = " ".join(f"--suite {d}" for d in suite_dirs)
    command = f"python -m tools results models {models_dir} {suites} --default {default}"
    note = dirty_note(code)
    sources = ", ".join(
        f"`{d / SUITE_JSON}` (suite `{r['suite']['name']}`, {r['split']} seeds, {flown_at(r)})" for d, r in reports
    )
    head = [
        f"<!-- {BLOCK}:begin -->",
        provenance_line(code),
        f"Every file of `{models_dir}`, one card each, computed from the file itself and a suite report by "
        f"`{command}{f' --into {into}' if into else ''}`; nothing here is typed by hand. `{TRAIN_MANIFEST}` has "
        "no card: it is the folder's digest list (format avoid.train), each checkpoint's file sha256, which avoid "
        "checks whenever it loads one." + (f" {note}" if note else ""),
        "",
        f"**The default checkpoint is `{default}`**: its card comes first. The suite rows are from "
        f"{sources}: each card's from the first that flew the file, matched by its sha256. A recipe lists the "
        "fields of "
        "the checkpoint's stored config (its training stage's, as the pipeline set them) that differ from the "
        "built-in quick config (`avoid config`), paths left out.",
        "",
        "Cards: " + ", ".join(f"[{h}](#{_anchor(h)})" for h in headings.values()),
        "",
    ]
    return "\n".join([*head, *cards]).rstrip("\n") + f"\n<!-- {BLOCK}:end -->\n"


def write(models_dir: Path, suite_dirs, default: Path, into: Path | None = None, allow_dirty: bool = False) -> Path:
    """``into`` (default ``<models_dir>/README.md``) with its models block written anew; a file that
    does not exist yet is made: the title, then the block."""
    into = Path(into) if into is not None else Path(models_dir) / README
    block = models_block(models_dir, suite_dirs, default, into)
    into.parent.mkdir(parents=True, exist_ok=True)
    refuse_dirty_docs(into, allow_dirty)
    if not into.is_file():
        write_text(into, f"{TITLE}\n\n<!-- {BLOCK}:begin -->\n<!-- {BLOCK}:end -->\n")
    return write_block(into, block, BLOCK, allow_dirty)
