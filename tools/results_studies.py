"""Sections 4-9 of docs/RESULTS.md: each study of a paper-scale run (``avoid study NAME``), its
command and file, then its table and picture, or a line saying it has not run."""

from __future__ import annotations

import math
from typing import Callable

from avoidcli.util.markdown import md_table
from avoidcli.util.paths import STUDIES_DIR, STUDY_JSON, WORLDS_DIR
from avoidcli.util.provenance import describe_code
from avoidcli.util.stats import format_group
from tools.docblocks import describe_machine
from tools.run_view import RunView, copy_picture, load_run_file, pct, policy_table, same_worlds


def section_studies(d: RunView) -> None:
    """Sections 4-9, in order; the data section reads the checkpoints study for its last row."""
    cfg = d.run_cfg
    density = f"{cfg.gen_world.train.obstacle_density:g} per 100 m², from the run's config.yaml" if cfg else None
    _study_section(
        d,
        "density",
        "## 4. Harder than the paper: obstacle density\n",
        f". Each point: fresh unseen test maps at that density (training density: {density or 'not recorded'}), "
        "flown by the final network, the scripted pilot and always-straight. The scripted pilot's row is a ceiling "
        "by construction: gen-world keeps only worlds that it crosses.",
        lambda st: d.add(policy_table(st["rows"], "density")),
    )
    _study_section(
        d,
        "appearance",
        "## 5. Harder than the paper: obstacles that look unlike training\n",
        ".",
        lambda st: d.add(policy_table(st["rows"], "variant")),
    )
    checkpoints = _study_section(
        d,
        "checkpoints",
        "## 6. Offline accuracy against closed loop\n",
        ": every checkpoint that the bc variant's training kept, its offline test accuracy, and the "
        "unseen maps it crossed.",
        lambda st: _checkpoints_body(d, st),
    )
    _study_section(
        d,
        "split",
        "## 7. The split question: by episode against by clip\n",
        ": the bc variant's demonstrations, preprocessed with `preprocess.split=clip` and trained with the same "
        "config and budget.",
        lambda st: _split_body(d, st),
    )
    heading = "## 8. What the journal version compared: model families\n"
    _study_section(d, "models", heading, lambda st: _models_about(d, st), lambda st: _models_body(d, st))
    _study_section(
        d,
        "data",
        "## 9. Data efficiency\n",
        ": the 3D-CNN, plain behaviour cloning with bc's training config, on the first N minutes of "
        "demonstrations; the full two hours are the bc row of section 2.",
        lambda st: _data_body(d, st, checkpoints),
    )


def _study_section(d: RunView, name: str, heading: str, about, body: Callable[[dict], None]) -> dict | None:
    """One study's section: heading, command and file, then ``body(study)`` and its picture, or
    '_Not run yet._'. ``about`` is text, or a function of the study (None when it has not run)."""
    studies = d.run_dir / STUDIES_DIR
    study = load_run_file(studies / name / STUDY_JSON)
    d.add(heading)
    about = about(study) if callable(about) else about
    # each study names the commit and machine that ran it: studies run after the pipeline, at commits of their own
    ran = f"; {describe_code(study.get('code'))}; machine: {describe_machine(study.get('machine'))}" if study else ""
    file = f"`{studies}/{name}/study.json`{ran}"
    d.add(f"Command: `avoid study {name} --config configs/paper.yaml` (file {file}){about}\n")
    if study:
        body(study)
        d.add(f"![{name}]({copy_picture(studies / name / 'study.png', d.images, f'study_{name}.png', d.docs)})\n")
    else:
        d.add("_Not run yet._\n")
    return study


def _checkpoints_body(d: RunView, st: dict) -> None:
    rows = st["rows"]
    cells = [[r["step"], pct(r["test_acc"]), format_group(r)] for r in rows]
    d.add(md_table(["step", "offline test acc", "unseen maps crossed"], cells))
    accs = [r["test_acc"] for r in rows]
    wins = [r["successes"] for r in rows]
    n = rows[0]["worlds"]
    most_accurate = max(range(len(accs)), key=lambda i: accs[i])
    verdict = (
        "the most accurate checkpoint is not among those that fly best"
        if wins[most_accurate] < max(wins)
        else "the most accurate checkpoint is also among those that fly best"
    )
    d.add(
        f"Offline test accuracy stays within {pct(min(accs))}-{pct(max(accs))} while the same checkpoints cross "
        f"{min(wins)} to {max(wins)} of {n} maps; {verdict} (step {rows[most_accurate]['step']}: "
        f"{wins[most_accurate]}/{n}).\n"
    )


def _split_body(d: RunView, st: dict) -> None:
    columns = ["split", "train acc", "test acc", "test clips sharing all but one frame with a training clip"]
    cells = [
        [f"by {r['split']}", pct(r["train_acc"]), pct(r["test_acc"]), pct(r["test_overlapping_train"])]
        for r in st["rows"]
    ]
    d.add(md_table(columns, cells))
    by = {r["split"]: r for r in st["rows"]}
    if "episode" in by and "clip" in by:
        d.add(split_verdict(by, d.meta["clip_length"] if d.meta else d.run_cfg.preprocess.clip_length))


def _models_about(d: RunView, st: dict | None) -> str:
    studies = d.run_dir / STUDIES_DIR
    same = same_worlds(studies / "models" / WORLDS_DIR, studies / "checkpoints" / WORLDS_DIR)
    return (
        ": every model.kind trained from scratch with the same data, split and budget "
        f"({st['rows'][0]['epochs'] if st else '?'} epochs), once on plain behaviour cloning's clips and once "
        "on the final variant's clips (the remedy's aggregated demonstrations; those were collected while the "
        "3D-CNN flew, so for the other kinds this is the remedy's data, not a DAgger run of their own). Closed "
        "loop on fresh unseen maps" + (" (the same ones as sections 6 and 9)" if same else "") + "."
    )


def _models_body(d: RunView, st: dict) -> None:
    cells = [[r["kind"], r["data"], pct(r["test_acc"]), format_group(r)] for r in st["rows"]]
    d.add(md_table(["model", "data", "offline test acc", "unseen maps crossed"], cells))


def _data_body(d: RunView, st: dict, checkpoints: dict | None) -> None:
    studies = d.run_dir / STUDIES_DIR
    meta = d.meta
    cells = [[f"{r['minutes']:g}", f"{r['frames']:,}", pct(r["test_acc"]), format_group(r)] for r in st["rows"]]
    # The whole bc data set on the same fresh worlds: the checkpoints study flew bc's final checkpoint
    # on worlds of the same seed and count; shown only where the worlds are provably the same.
    if checkpoints and meta and same_worlds(studies / "checkpoints" / WORLDS_DIR, studies / "data" / WORLDS_DIR):
        last = checkpoints["rows"][-1]
        whole = f"{meta['frames'] / d.fps / 60:.0f} (all of bc; checkpoints study, same worlds)"
        cells.append([whole, f"{meta['frames']:,}", pct(last["test_acc"]), format_group(last)])
    d.add(md_table(["minutes", "frames", "offline test acc", "unseen maps crossed"], cells))


def split_verdict(by: dict, clip_length: int) -> str:
    """What the split study's numbers say, computed from them: the gap between the split by
    clip and by episode, against the spread that sampling the test clips alone gives (a lower
    bound on the noise: neighbouring clips of one episode are not independent)."""
    ep, cl = by["episode"], by["clip"]
    gap = cl["test_acc"] - ep["test_acc"]
    spread = 1.96 * math.sqrt(
        sum(r["test_acc"] * (1 - r["test_acc"]) / max(r.get("test_clips") or 1, 1) for r in (ep, cl))
    )
    text = (
        f"The split by clip reads {100 * gap:+.1f} points against the split by episode "
        f"(sampling the test clips alone spreads the difference by ±{100 * spread:.1f} points). A clip of "
        f"{clip_length} frames shares {clip_length - 1} with the clips that end one frame before and after it; "
        f"split by clip, {pct(cl['test_overlapping_train'], 0)} of the test clips have such a neighbour in the "
        f"training split, split by episode {pct(ep['test_overlapping_train'], 0)}. "
    )
    if abs(gap) <= spread:
        text += (
            "The gap is inside that spread: on these demonstrations the split by clip does not measurably inflate "
            "offline accuracy, though neither split tells how the network flies unseen maps"
        )
    elif gap > 0:
        text += (
            "The gap is outside that spread: the split by clip scores recall of frames seen in training as "
            "generalisation and overstates offline accuracy"
        )
    else:
        text += (
            "The split by clip reads lower, outside that spread: its test split holds clips of every episode, the "
            "hard stretches included, where the split by episode's test episodes happened to be easier"
        )
    return text + "; an accuracy on unseen maps is what section 2 measures in closed loop.\n"
