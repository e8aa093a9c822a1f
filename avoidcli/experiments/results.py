"""`avoid results`: docs/RESULTS.md from a finished paper-scale pipeline run and its studies.

Every number in the report is read from the run's files (report.json, each variant's
eval/summary.json and clips/meta.json, studies/*/study.json); nothing is typed in. The
pictures it shows are copied next to the report (``<out dir>/images/results/``); nothing else
is written (shipping the final network to ``models/`` is ``avoid ship``'s alone: section 11
names the command). Writing into a file of a git work tree with uncommitted changes is refused
unless asked for (``allow_dirty``; ``provenance.dirty_docs_refusal``).
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from avoidcli.config import Config, load_config
from avoidcli.errors import AvoidError
from avoidcli.experiments.pipeline import report_markdown, stage_time_table
from avoidcli.formats.checkpoint import TRAIN_MANIFEST, TRAIN_MANIFEST_FORMAT, TRAIN_MANIFEST_VERSION, weights_digest
from avoidcli.formats.clips import CLIPS_FORMAT, CLIPS_VERSION, CLIPS_VERSION_EXTRA
from avoidcli.formats.docblocks import dirty_note, provenance_line
from avoidcli.formats.header import read_json
from avoidcli.formats.summaries import REPORT_FORMAT, REPORT_VERSION, STUDY_FORMAT, STUDY_VERSION, load_summary
from avoidcli.stages import manifest
from avoidcli.stages.suite import SUITE_REPORT_FORMAT, SUITE_REPORT_VERSION
from avoidcli.util.fileio import loads_json, sha256_file, torch_bytes, write_bytes, write_json, write_text
from avoidcli.util.paths import (
    CHECKPOINT,
    CLIP_META,
    CLIPS_DIR,
    CURVES,
    EVAL_DIR,
    REPORT_JSON,
    RESOLVED_CONFIG,
    STUDIES_DIR,
    STUDY_JSON,
    SUITE_JSON,
    SUITE_MD,
    SUMMARY,
    TRAIN_DIR,
    TRAJECTORIES_PNG,
    WORLDS_DIR,
)
from avoidcli.util.provenance import code_provenance, describe_code, describe_machine, refuse_dirty_docs
from avoidcli.util.stats import format_group

PAPER = {"train_acc": 0.96, "test_acc": 0.81, "maps": "3/3"}
SHIPPED_CHECKPOINT = Path("models") / "paper_3dcnn.pt"
PIPELINE_CMD = "Command: `avoid pipeline --config configs/paper.yaml` (the first step of `make paper`). "


def _load(path: Path) -> dict | None:
    """One of the run's JSON files, checked for its format and version (None when missing)."""
    if not path.is_file():
        return None
    if path.name == SUMMARY:
        return load_summary(path)
    fmt, version, fix = {
        REPORT_JSON: (REPORT_FORMAT, REPORT_VERSION, "run 'avoid pipeline' again"),
        "meta.json": (CLIPS_FORMAT, (CLIPS_VERSION, CLIPS_VERSION_EXTRA), "run 'avoid preprocess' again"),
        "study.json": (STUDY_FORMAT, STUDY_VERSION, "run 'avoid study' again"),
    }[path.name]
    return read_json(path, fmt, version, fix)


def _pct(v, digits: int = 1) -> str:
    return "-" if v is None else f"{100 * v:.{digits}f}%"


def _metres(v) -> str:
    return "-" if v is None else f"{v:.1f}"


def _copy(src: Path, images: Path, name: str, rel_to: Path) -> str:
    images.mkdir(parents=True, exist_ok=True)
    dst = images / name
    shutil.copyfile(src, dst)
    return str(dst.relative_to(rel_to))


def _run_config(run_dir: Path):
    """The run's resolved config (config.yaml), or None where it is missing."""
    path = run_dir / RESOLVED_CONFIG
    return load_config(path, []) if path.is_file() else None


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
        f"split by clip, {_pct(cl['test_overlapping_train'], 0)} of the test clips have such a neighbour in the "
        f"training split, split by episode {_pct(ep['test_overlapping_train'], 0)}. "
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


def ship_checkpoint(src: Path, dst: Path) -> str:
    """The checkpoint without its optimiser state (a third of the size; eval never needs it)."""
    import torch  # torch takes a second to import; modules that only sometimes need it keep it here

    src_sha = sha256_file(src)
    if dst.is_file():  # rewrite only what changed
        old = torch.load(dst, map_location="cpu", weights_only=False)
        if isinstance(old, dict) and old.get("shipped_from", {}).get("sha256") == src_sha:
            write_shipped_manifest(dst)
            return sha256_file(dst)
    ck = torch.load(src, map_location="cpu", weights_only=False)
    ck.pop("optimizer_state", None)
    ck["shipped_from"] = {"path": str(src), "sha256": src_sha}
    # no training manifest travels with it: the embedded digest is what verifies it on load
    ck["weights_sha256"] = weights_digest(ck["model_state"])
    dst.parent.mkdir(parents=True, exist_ok=True)
    write_bytes(dst, torch_bytes(ck))
    write_shipped_manifest(dst)
    return sha256_file(dst)


def write_shipped_manifest(dst: Path) -> None:
    """The training manifest's format beside a shipped checkpoint, listing it (merged with
    what the folder already lists), so that loading it checks its bytes as for a trained one."""
    path = dst.parent / TRAIN_MANIFEST
    files = {}
    if path.is_file():
        old = loads_json(path.read_text(), path)
        if old.get("format") == TRAIN_MANIFEST_FORMAT:
            files = old.get("files", {})
    files[dst.name] = sha256_file(dst)
    write_json(
        path, {"format": TRAIN_MANIFEST_FORMAT, "version": TRAIN_MANIFEST_VERSION, "files": dict(sorted(files.items()))}
    )


@dataclass(frozen=True)
class RunView:
    """What every section of docs/RESULTS.md reads: the run's files, loaded once, and the page being written
    (``lines``, appended to through ``add``)."""

    run_dir: Path  # the paper-scale run, as given
    out: Path  # the report being written (docs/RESULTS.md)
    ship_to: Path  # where section 11 says to ship the final network
    report: dict  # report.json
    docs: Path  # the folder of ``out``
    show: Callable[[str | Path], str]  # a path the run recorded, shown under run_dir as given here
    images: Path  # where the report's pictures go
    bc: dict | None  # report.json's bc row
    final: dict  # report.json's final row
    bc_sum: dict | None  # the bc variant's eval summary.json
    final_sum: dict | None  # the final variant's eval summary.json
    meta: dict | None  # the bc clips' meta.json
    lines: list[str]  # the page so far
    add: Callable[[str], None]  # appends one line (or block) to ``lines``
    machine: str  # report.json's machine, in words
    run_cfg: Config | None  # the run's resolved config.yaml
    fps: float  # the run's control rate


def write(
    run_dir: str | Path, out: str | Path, ship_to: str | Path = SHIPPED_CHECKPOINT, allow_dirty: bool = False
) -> Path:
    """docs/RESULTS.md from a finished paper-scale run and its studies, section by section; every
    number and sentence from the run's files. ``ship_to`` is where section 11 says to ship the
    final network (with ``avoid ship``); nothing is written there."""
    run_dir, out, ship_to = Path(run_dir), Path(out), Path(ship_to)
    refuse_dirty_docs(out, allow_dirty)
    report = _load(run_dir / REPORT_JSON)
    if report is None:
        raise AvoidError(
            f"{run_dir / 'report.json'}: not found; run 'make paper' (avoid pipeline --config configs/paper.yaml) first"
        )
    docs = out.parent
    recorded = report.get("run_dir", str(run_dir))

    def show(path) -> str:
        """A path the run recorded, shown under the run folder as given here."""
        p = str(path)
        return str(run_dir) + p[len(recorded) :] if p.startswith(recorded) else p

    images = docs / "images" / "results"
    rows = {r["variant"]: r for r in report["rows"]}
    bc = rows.get("bc")
    final = report["final"]
    bc_sum = _load(run_dir / "bc" / EVAL_DIR / SUMMARY)
    final_sum = _load(Path(final["eval_dir"]) / SUMMARY)
    meta = _load(run_dir / "bc" / CLIPS_DIR / CLIP_META)
    L = []
    add = L.append
    machine = describe_machine(report.get("machine"))
    run_cfg = _run_config(run_dir)
    fps = run_cfg.sim.control_hz if run_cfg else 15
    d = RunView(
        run_dir=run_dir,
        out=out,
        ship_to=ship_to,
        report=report,
        docs=docs,
        show=show,
        images=images,
        bc=bc,
        final=final,
        bc_sum=bc_sum,
        final_sum=final_sum,
        meta=meta,
        lines=L,
        add=add,
        machine=machine,
        run_cfg=run_cfg,
        fps=fps,
    )
    _section_header(d)
    _section_paper(d)
    _section_closed_loop(d)
    _section_time(d)
    _section_studies(d)
    _section_robustness(d)
    _section_targets(d)
    _section_shipped(d)
    text = "\n".join(L)
    write_text(out, text)
    return out


def _section_header(d: RunView) -> None:
    """The title, and what made the report: commands, machine, code versions."""
    run_dir, out, report, add, machine = d.run_dir, d.out, d.report, d.add, d.machine
    add(provenance_line(report.get("code")))
    add("# Results: the paper's experiment at its own scale, and beyond\n")
    study_codes = sorted(
        {describe_code(_load(p).get("code")) for p in sorted((run_dir / STUDIES_DIR).glob("*/study.json"))}
    )
    note = dirty_note(report.get("code"))
    add(
        f"Everything below was produced by `make paper`, that is `avoid pipeline --config configs/paper.yaml`, then the "
        f"`avoid study` commands named in each section, then `avoid results --run {run_dir} --out {out}`. Machine "
        f"(from `report.json`): {machine}. Numbers are read from the run's files; see each section for the file. Code: the "
        f"pipeline ran at {describe_code(report.get('code'))}, the studies at {', '.join(study_codes) or '-'}; this "
        f"report was written at {describe_code(code_provenance())}." + (f" {note}" if note else "") + "\n"
    )


def _section_paper(d: RunView) -> None:
    """Section 1: the paper's experiment, plain behaviour cloning, against the paper's figures."""
    run_dir, docs, images, bc, bc_sum, meta, add, fps = (
        d.run_dir,
        d.docs,
        d.images,
        d.bc,
        d.bc_sum,
        d.meta,
        d.add,
        d.fps,
    )
    add("## 1. The paper's experiment: 3D-CNN, plain behaviour cloning, 7:3 split by episode\n")
    if meta:
        c = meta["counts"]
        add(
            f"{PIPELINE_CMD}Data: {meta['frames']:,} frames ({meta['frames'] / fps / 3600:.2f} h at {fps:g} fps) from the scripted pilot in "
            f"{len({e['world'] for e in meta['episodes']})} training arenas, {c['train']['episodes'] + c['test']['episodes']} episodes; "
            f"train {c['train']['clips']:,} clips ({c['train']['episodes']} episodes), test {c['test']['clips']:,} clips "
            f"({c['test']['episodes']} episodes). Clips of {meta['clip_length']} frames at "
            f"{meta['image_size'][0]}x{meta['image_size'][1]}. File: `{run_dir}/bc/clips/meta.json`.\n"
        )
    if bc:
        add("| | ours (bc) | paper |\n|---|---|---|")
        add(f"| train accuracy | {_pct(bc['train_acc'])} | {_pct(PAPER['train_acc'], 0)} |")
        add(f"| test accuracy | {_pct(bc['test_acc'])} | {_pct(PAPER['test_acc'], 0)} |")
        add(f"| canonical maps crossed | {format_group(bc['canonical'])} | {PAPER['maps']} |\n")
    if bc_sum and bc_sum.get("offline"):
        conf = bc_sum["offline"]["test"]["confusion"]
        names = bc_sum["offline"]["class_names"]
        add(
            "Confusion matrix on the test split (rows: the pilot's command, columns: the network's), "
            f"from `{run_dir}/bc/eval/summary.json`:\n"
        )
        add("| | " + " | ".join(names) + " |\n|---|" + "---|" * len(names))
        for n, row in zip(names, conf):
            add(f"| **{n}** | " + " | ".join(str(v) for v in row) + " |")
        add("")
    curves = run_dir / "bc" / TRAIN_DIR / CURVES
    if curves.is_file():
        add(f"Loss and accuracy during training (like the paper's Figure 4), `{run_dir}/bc/train/curves.png`:\n")
        add(f"![bc training curves]({_copy(curves, images, 'bc_curves.png', docs)})\n")


def _section_closed_loop(d: RunView) -> None:
    """Section 2: every variant in closed loop beside the baselines, with their pictures."""
    run_dir, report, docs, show, images, final, bc_sum, final_sum, add = (
        d.run_dir,
        d.report,
        d.docs,
        d.show,
        d.images,
        d.final,
        d.bc_sum,
        d.final_sum,
        d.add,
    )
    n_unseen = (final_sum or {}).get("policies", {}).get("network", {}).get("unseen", {}).get("worlds", "?")
    add(f"## 2. Closed loop: {n_unseen} unseen test maps and the 3 canonical maps\n")
    add(
        f"{PIPELINE_CMD}Each network flew the same worlds (`{run_dir}/worlds`, never seen in training, and the canonical maps in "
        "`worlds/`), beside always-straight (the floor) and the scripted pilot (the ceiling). Success rates carry "
        "95% Wilson intervals. From `report.json` and each variant's `eval/summary.json`.\n"
    )
    add(
        "| variant | train clips | offline test acc | unseen maps crossed | canonical | mean progress of crashed flights (m) | mean min clearance (m) |"
    )
    add("|---|---|---|---|---|---|---|")
    for r in report["rows"]:
        s = _load(Path(r["eval_dir"]) / SUMMARY) if r.get("eval_dir") else bc_sum
        pol = "network"
        if r["variant"].startswith("baseline: "):
            pol = r["variant"].split(": ")[1]
        u = (s or {}).get("policies", {}).get(pol, {}).get("unseen") or {}
        add(
            f"| {r['variant']} | {r.get('train_clips', '-')} | {_pct(r.get('test_acc'))} | {format_group(r['unseen'])} | "
            f"{format_group(r['canonical'])} | {_metres(u.get('mean_crash_progress_m'))} | {_metres(u.get('mean_min_clearance_m'))} |"
        )
    add("")
    traj = Path(final["eval_dir"]) / TRAJECTORIES_PNG
    if traj.is_file():
        add(
            f"The final network ({final['variant']}) on the canonical maps (like the paper's Figures 5 and 6; blue: network, "
            f"green: scripted pilot, red: always-straight; a cross marks a crash), `{show(final['eval_dir'])}/trajectories.png`:\n"
        )
        add(f"![final trajectories]({_copy(traj, images, 'final_trajectories.png', docs)})\n")
    bc_traj = run_dir / "bc" / EVAL_DIR / TRAJECTORIES_PNG
    if bc_traj.is_file():
        add("Plain behaviour cloning on the same maps:\n")
        add(f"![bc trajectories]({_copy(bc_traj, images, 'bc_trajectories.png', docs)})\n")


def _section_time(d: RunView) -> None:
    """Section 3: each stage's wall time."""
    run_dir, report, L, add, machine = d.run_dir, d.report, d.lines, d.add, d.machine
    add("## 3. Time of each stage\n")
    add(
        f"{PIPELINE_CMD}Wall time in seconds on {machine}, from `{run_dir}/report.json`: gen-world {report.get('gen_world_s', '-')} s; "
        f"the whole pipeline, every variant, {report['elapsed_s']:.0f} s ({report['elapsed_s'] / 60:.1f} min; target: 60 min).\n"
    )

    L.extend(stage_time_table(report))
    add("")


def _section_studies(d: RunView) -> None:
    """Sections 4-9: each study, or a line saying it has not run."""
    run_dir, docs, images, meta, add, run_cfg, fps = d.run_dir, d.docs, d.images, d.meta, d.add, d.run_cfg, d.fps
    # each study section names its command and file, then shows the study or says it has not run
    studies = run_dir / STUDIES_DIR

    def study_section(name: str, heading: str, about, body) -> dict | None:
        study = _load(studies / name / STUDY_JSON)
        add(heading)
        about = about(study) if callable(about) else about
        add(f"Command: `avoid study {name} --config configs/paper.yaml` (file `{studies}/{name}/study.json`){about}\n")
        if study:
            body(study)
            add(f"![{name}]({_copy(studies / name / 'study.png', images, f'study_{name}.png', docs)})\n")
        else:
            add("_Not run yet._\n")
        return study

    density = (
        f"{run_cfg.gen_world.train.obstacle_density:g} per 100 m², from the run's config.yaml"
        if run_cfg
        else "not recorded"
    )
    study_section(
        "density",
        "## 4. Harder than the paper: obstacle density\n",
        f". Each point: fresh unseen test maps at that density (training density: {density}), flown by the "
        "final network, the scripted pilot and always-straight. The scripted pilot's row is a ceiling by "
        "construction: gen-world keeps only worlds that it crosses.",
        lambda st: add(_policy_table(st["rows"], "density")),
    )
    study_section(
        "appearance",
        "## 5. Harder than the paper: obstacles that look unlike training\n",
        ".",
        lambda st: add(_policy_table(st["rows"], "variant")),
    )

    def checkpoints_body(st: dict) -> None:
        rows = st["rows"]
        add(
            md_table(
                ["step", "offline test acc", "unseen maps crossed"],
                [[r["step"], _pct(r["test_acc"]), format_group(r)] for r in rows],
            )
        )
        accs = [r["test_acc"] for r in rows]
        wins = [r["successes"] for r in rows]
        n = rows[0]["worlds"]
        most_accurate = max(range(len(accs)), key=lambda i: accs[i])
        verdict = (
            "the most accurate checkpoint is not among those that fly best"
            if wins[most_accurate] < max(wins)
            else "the most accurate checkpoint is also among those that fly best"
        )
        add(
            f"Offline test accuracy stays within {_pct(min(accs))}-{_pct(max(accs))} while the same checkpoints cross "
            f"{min(wins)} to {max(wins)} of {n} maps; {verdict} (step {rows[most_accurate]['step']}: "
            f"{wins[most_accurate]}/{n}).\n"
        )

    ckpts = study_section(
        "checkpoints",
        "## 6. Offline accuracy against closed loop\n",
        ": every checkpoint that the bc variant's training kept, its offline test accuracy, and the "
        "unseen maps it crossed.",
        checkpoints_body,
    )

    def split_body(st: dict) -> None:
        add(
            md_table(
                ["split", "train acc", "test acc", "test clips sharing all but one frame with a training clip"],
                [
                    [f"by {r['split']}", _pct(r["train_acc"]), _pct(r["test_acc"]), _pct(r["test_overlapping_train"])]
                    for r in st["rows"]
                ],
            )
        )
        by = {r["split"]: r for r in st["rows"]}
        if "episode" in by and "clip" in by:
            add(split_verdict(by, meta["clip_length"] if meta else run_cfg.preprocess.clip_length))

    study_section(
        "split",
        "## 7. The split question: by episode against by clip\n",
        ": the bc variant's demonstrations, preprocessed with `preprocess.split=clip` and trained with the same "
        "config and budget.",
        split_body,
    )

    def models_body(st: dict) -> None:
        add(
            md_table(
                ["model", "data", "offline test acc", "unseen maps crossed"],
                [[r["kind"], r["data"], _pct(r["test_acc"]), format_group(r)] for r in st["rows"]],
            )
        )

    study_section(
        "models",
        "## 8. What the journal version compared: model families\n",
        lambda st: (
            ": every model.kind trained from scratch with the same data, split and budget "
            f"({st['rows'][0]['epochs'] if st else '?'} epochs), once on plain behaviour cloning's clips and once on the "
            "final variant's clips (the remedy's aggregated demonstrations; those were collected while the 3D-CNN flew, so "
            "for the other kinds this is the remedy's data, not a DAgger run of their own). Closed loop on fresh unseen maps"
            + (
                " (the same ones as sections 6 and 9)"
                if _same_worlds(studies / "models" / WORLDS_DIR, studies / "checkpoints" / WORLDS_DIR)
                else ""
            )
            + "."
        ),
        models_body,
    )

    def data_body(st: dict) -> None:
        cells = [[f"{r['minutes']:g}", f"{r['frames']:,}", _pct(r["test_acc"]), format_group(r)] for r in st["rows"]]
        # The whole bc data set on the same fresh worlds: the checkpoints study flew bc's final checkpoint
        # on worlds of the same seed and count; shown only where the worlds are provably the same.
        if ckpts and meta and _same_worlds(studies / "checkpoints" / WORLDS_DIR, studies / "data" / WORLDS_DIR):
            last = ckpts["rows"][-1]
            cells.append(
                [
                    f"{meta['frames'] / fps / 60:.0f} (all of bc; checkpoints study, same worlds)",
                    f"{meta['frames']:,}",
                    _pct(last["test_acc"]),
                    format_group(last),
                ]
            )
        add(md_table(["minutes", "frames", "offline test acc", "unseen maps crossed"], cells))

    study_section(
        "data",
        "## 9. Data efficiency\n",
        ": the 3D-CNN, plain behaviour cloning with bc's training config, on the first N minutes of "
        "demonstrations; the full two hours are the bc row of section 2.",
        data_body,
    )


def _section_robustness(d: RunView) -> None:
    """The robustness suite's leaderboard (make paper-studies runs it) and the ablation table, as the
    block ``avoid results --robustness`` also writes into the README."""
    suite_dir = d.run_dir / "suite-test"
    if (suite_dir / SUITE_JSON).is_file() or (d.docs / ABLATION_MD).is_file():
        d.add(robustness_block(suite_dir, d.docs / ABLATION_MD, d.out))


# ----------------------------------------------------------- the robustness block
BLOCK_BEGIN, BLOCK_END = "<!-- robustness:begin -->", "<!-- robustness:end -->"
ABLATION_MD = "ABLATION.md"

SUITE_PROSE = """`avoid suite` flies checkpoints on named world families (`suites/standard.yaml`, format in
[{formats}]({formats})): the test corridors of training, denser ones, obstacles
lighter than any in training, walls and ground of other shades, textures, another light,
cylinders or boxes only, larger obstacles, a narrower corridor and 500 m corridors. Every family
has fixed test seeds (reported, never used to choose anything) and validation seeds (other
worlds, fewer: for choosing levers and checkpoints); worlds are generated once and cached by
their recipe's hash, and the results are the same for any batch size or worker count (a test).
Beside each checkpoint fly the scripted pilot and always-straight on the same worlds; the
scripted pilot crosses every suite world by construction (gen-world keeps only crossable
draws), so its ceiling is its success on gen-world's raw draws, the last column.
"""


def suite_command(report: dict, suite_dir: Path) -> str:
    """The command line that made a suite report (its checkpoints, labels, split and folder)."""
    parts = ["avoid suite"]
    for c in report["checkpoints"]:
        parts += [f"--checkpoint {c['path']}", f"--label {c['label']}"]
    if report["split"] != "test":
        parts.append(f"--split {report['split']}")
    return " ".join([*parts, f"--out {suite_dir}"])


def forensics_sentence(report: dict, label: str, control_hz: float = 15.0) -> str:
    """What ``label``'s crash forensics over all families (the suite's pooled 'all' row) say, computed from them."""
    pooled = next(f for f in report["families"] if f["name"] == "all")["forensics"][label]
    fx = {
        "crashes": pooled["crashes"],
        "out_of_view": pooled["out_of_view_share"],
        "disagreed": pooled["mean_disagreement_share"],
        **{f"k{k}": pooled["avoidable_share"][str(k)] for k in (5, 10, 20)},
    }
    if not fx["crashes"]:
        return f"`{label}` did not crash on these worlds: no forensics to read.\n"
    pct = lambda v: "-" if v is None else f"{100 * v:.0f}%"  # noqa: E731
    text = (
        f"Over all families, the obstacle was never in the camera's view in {pct(fx['out_of_view'])} of `{label}`'s "
        f"{fx['crashes']} crashes; the scripted pilot put at the drone's state 20 ticks ({20 / control_hz:.1f} s) "
        f"before a crash still crosses in {pct(fx['k20'])} of them, 10 ticks before in {pct(fx['k10'])}, 5 ticks "
        f"before in {pct(fx['k5'])}, and it disagreed with the network on {pct(fx['disagreed'])} of the last 20 frames"
    )
    late = (fx["out_of_view"] or 0) < 0.2 and (fx["k20"] or 0) >= 0.5
    return text + (
        ": the crashes are decisions made too late on obstacles the camera showed, not what the camera cannot see.\n"
        if late
        else ".\n"
    )


def robustness_block(suite_dir: Path, ablation_md: Path, target: Path) -> str:
    """The README's (and RESULTS.md's) robustness block, between its markers: the suite report of
    ``suite_dir`` (prose, command, leaderboard, forensics) and the ablation table ``ablation_md``,
    every number read from those files; links relative to ``target``'s folder."""
    rel = lambda p: os.path.relpath(p, Path(target).resolve().parent)  # noqa: E731
    docs = ablation_md.resolve().parent
    report = (
        read_json(
            suite_dir / SUITE_JSON, SUITE_REPORT_FORMAT, SUITE_REPORT_VERSION, f"run the suite again into {suite_dir}"
        )
        if (suite_dir / SUITE_JSON).is_file()
        else None
    )
    code = (report or {}).get("code")
    note = dirty_note(code)
    L = [
        BLOCK_BEGIN,
        provenance_line(code),
        "## Robustness: `avoid suite`",
        "",
        SUITE_PROSE.format(formats=rel(docs / "formats.md")),
    ]
    if report is not None:
        labels = [c["label"] for c in report["checkpoints"]]
        L += [
            f"On the {report['split']} seeds (`{suite_command(report, suite_dir)}`; `{suite_dir / SUITE_MD}`; "
            f"flown at {describe_code(code)}), checkpoints {', '.join(f'`{lb}`' for lb in labels)}:"
            + (f" {note}" if note else ""),
            "",
            (suite_dir / SUITE_MD).read_text(),
            forensics_sentence(report, labels[0]),
        ]
    else:
        L += [f"No suite report in `{suite_dir}` yet: `make suite` writes one.", ""]
    L += [
        "### The levers",
        "",
        "Every lever is a whole quick pipeline, its final network scored on the suite's validation seeds "
        f"(`make ablation`, that is `avoid ablation ablations/quick.yaml --out docs/{ABLATION_MD}`; the table is "
        f"[{rel(ablation_md)}]({rel(ablation_md)}), generated from the runs named in it):",
        "",
    ]
    L += [ablation_block(ablation_md).rstrip("\n"), BLOCK_END]
    return "\n".join(L) + "\n"


def ablation_block(ablation_md: Path) -> str:
    """The ablation table (docs/ABLATION.md) as the block ``ablation``: inside the robustness block, and
    rewritten on its own (``avoid results --ablation``) when only the levers changed."""
    table = ablation_md.read_text() if ablation_md.is_file() else "No ablation table yet: `make ablation` writes one.\n"
    return f"<!-- ablation:begin -->\n{table.rstrip()}\n<!-- ablation:end -->\n"


def report_block(run_dir: Path, name: str) -> str:
    """A pipeline run's report (its report.json, rendered as the pipeline renders report.md) as the block
    ``name``, with the command that made it. Rendered afresh, not copied from report.md, so that a run made
    before the rendering learnt something (the noise variant's validation score, read from dagger0's flights)
    shows it; the run's own files are left as they are."""
    report = _load(run_dir / REPORT_JSON)
    if report is None:
        raise AvoidError(f"{run_dir / REPORT_JSON}: not found; run the pipeline into {run_dir} first")
    config = run_dir / RESOLVED_CONFIG
    text = report_markdown(report)
    note = dirty_note(report.get("code"))
    precisions = sorted({r["precision"] for r in report["rows"] if r.get("precision")})
    trained = f"; trained in {', '.join(precisions)}" if precisions else ""
    return (
        "\n".join(
            [
                f"<!-- {name}:begin -->",
                provenance_line(report.get("code")),
                f"From `{run_dir / REPORT_JSON}` (`avoid pipeline --config {config}`, the run's resolved config; "
                f"{describe_code(report.get('code'))}; machine: {describe_machine(report.get('machine'))}{trained}):"
                + (f" {note}" if note else ""),
                "",
                text.rstrip("\n"),
                f"<!-- {name}:end -->",
            ]
        )
        + "\n"
    )


def _artifact_group(name: str) -> str:
    """The stage an artifact of a run folder belongs to: 'worlds', 'bc/demos', 'dagger2/train', 'baselines',
    or '(run)' for the run's own report and config."""
    parts = name.split("/")
    if len(parts) == 1:
        return "(run)"
    return parts[0] if parts[0] in ("worlds", "baselines") or len(parts) == 2 else f"{parts[0]}/{parts[1]}"


def machines_block(
    run_a: Path, run_b: Path, flights_a: Path | None = None, flights_b: Path | None = None, name: str = "machines"
) -> str:
    """Two runs of one config on two machines (or two instruction sets), compared stage by stage with
    ``avoid manifest A --compare B``; with ``flights_a`` and ``flights_b`` (eval folders of each run's
    final network on the same worlds), their success beside each other. The block ``name``."""
    reports = []
    for run in (run_a, run_b):
        report = _load(run / REPORT_JSON)
        if report is None:
            raise AvoidError(f"{run / REPORT_JSON}: not found; run the pipeline into {run} first")
        reports.append(report)
    compared = manifest.compare(run_a, run_b)
    # stage -> [artifacts of either run, differing, the first difference]: the stages in the order run A wrote
    # them (dict order), then any only B has; the differences come in that order too (manifest.compare)
    groups: dict[str, list] = {}
    for run in (run_a, run_b):
        for p in manifest.artifacts(run):
            groups.setdefault(_artifact_group(str(p.relative_to(run))), [set(), 0, None])[0].add(
                str(p.relative_to(run))
            )
    groups = {g: [len(names), d, first] for g, (names, d, first) in groups.items()}
    for d in compared["differences"]:
        row = groups.setdefault(_artifact_group(d["artifact"]), [0, 0, None])
        row[1] += 1
        row[2] = row[2] or f"`{d['artifact'].split('/')[-1]}`: {d['what']}"
    lines = [
        f"<!-- {name}:begin -->",
        provenance_line(reports[0].get("code")),
        f"The same config run twice (`{run_a}`, `{run_b}`), then `avoid manifest {run_a} --compare {run_b}`, "
        "stage by stage:",
        "",
        f"- A: {describe_machine(reports[0].get('machine'))} ({describe_code(reports[0].get('code'))})",
        f"- B: {describe_machine(reports[1].get('machine'))} ({describe_code(reports[1].get('code'))})",
        "",
        "| stage | artifacts | differ | first difference |",
        "|---|---|---|---|",
    ]
    lines += [f"| {g} | {n} | {d} | {first or '-'} |" for g, (n, d, first) in groups.items()]
    finals = [r["final"] for r in reports]
    lines += [
        "",
        "| run | final network | unseen worlds | canonical maps |" + (" many-world flights |" if flights_a else ""),
        "|---|---|---|---|" + ("---|" if flights_a else ""),
    ]
    for label, _report, final, flights in (
        ("A", reports[0], finals[0], flights_a),
        ("B", reports[1], finals[1], flights_b),
    ):
        extra = ""
        if flights is not None:
            summary = _load(flights / SUMMARY)
            if summary is None:
                raise AvoidError(f"{flights / SUMMARY}: not found; fly the final network there with 'avoid eval'")
            group = summary["policies"]["network"]["all"]
            extra = f" {format_group(group)} |"
        lines.append(
            f"| {label} | {final['variant']} | {format_group(final.get('unseen'))} | "
            f"{format_group(final.get('canonical'))} |{extra}"
        )
    if flights_a is not None:
        lines += [
            "",
            f"Many-world flights: each final network in `{flights_a}` and `{flights_b}` (`avoid eval`), "
            "the same worlds for both.",
        ]
    return "\n".join(lines) + f"\n<!-- {name}:end -->\n"


def write_block(target: Path, block: str, name: str = "robustness", allow_dirty: bool = False) -> Path:
    """``target`` with its block ``name`` (between its markers) replaced by ``block``."""
    refuse_dirty_docs(target, allow_dirty)
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    text = target.read_text()
    if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
        raise AvoidError(
            f"{target}: needs exactly one '{begin}' ... '{end}' pair where the {name} "
            "block goes; add the two lines there"
        )
    head, rest = text.split(begin)
    write_text(target, head + block.rstrip("\n") + rest.split(end, 1)[1])
    return target


def _section_targets(d: RunView) -> None:
    """Section 10: the targets, met or not, from the numbers above."""
    report, bc, final, add = d.report, d.bc, d.final, d.add
    add("## 10. Targets\n")
    fin_u = final.get("unseen") or {}
    best_acc = max((r.get("test_acc") or 0) for r in report["rows"])
    add("| target | measured | met |\n|---|---|---|")
    add(
        f"| test accuracy on the episode split >= 90% | bc {_pct(bc and bc['test_acc'])}, best variant {_pct(best_acc)} | "
        f"{'yes' if best_acc >= 0.90 else 'no'} |"
    )
    rate = fin_u.get("success_rate")
    add(
        f"| >= 95% of 100 unseen maps crossed | {format_group(fin_u)} | {'yes' if rate is not None and rate >= 0.95 and fin_u.get('worlds', 0) >= 100 else 'no'} |"
    )
    cores = (report.get("machine") or {}).get("cores")
    add(
        f"| paper-scale pipeline <= 60 min on 2 cores | {report['elapsed_s'] / 60:.1f} min on {cores or '?'} cores | "
        f"{'yes' if report['elapsed_s'] <= 3600 and cores == 2 else 'no' if cores == 2 else 'not on 2 cores'} |\n"
    )
    if not (rate is not None and rate >= 0.95):
        tried = ", ".join(
            f"{r['variant']} {r['unseen']['successes']}/{r['unseen']['worlds']}"
            for r in report["rows"]
            if not r["variant"].startswith("baseline") and r.get("unseen")
        )
        add(f"The closed-loop target is not reached. Tried, on the same 100 unseen maps: {tried} (section 2).\n")


def _section_shipped(d: RunView) -> None:
    """Section 11: the final checkpoint, and the command that ships it without its optimiser state."""
    ship_to, final, add = d.ship_to, d.final, d.add
    ck = Path(d.show(final["eval_dir"])).parent / TRAIN_DIR / CHECKPOINT  # under the run folder as given here
    if ck.is_file():
        add("## 11. The shipped checkpoint\n")
        shipped = (
            f" `{ship_to}` is it (sha256 {sha256_file(ship_to)[:16]}...)."
            if ship_to.is_file() and _shipped_from(ship_to) == sha256_file(ck)
            else f" `{ship_to}` does not hold it yet."
        )
        add(
            f"The final variant's ({final['variant']}) checkpoint is `{ck}` (sha256 {sha256_file(ck)[:16]}...); `avoid ship "
            f"{ck} --to {ship_to}` ships it without its optimiser state.{shipped} Fly it without training: `avoid eval "
            f"--checkpoint {ship_to} --worlds worlds --out runs/shipped` (the canonical maps).\n"
        )


def _shipped_from(path: Path) -> str | None:
    """The sha256 of the checkpoint that ``path`` (a shipped one) was shipped from."""
    import torch  # torch takes a second to import; modules that only sometimes need it keep it here

    ck = torch.load(path, map_location="cpu", weights_only=False)
    return ck.get("shipped_from", {}).get("sha256") if isinstance(ck, dict) else None


def md_table(columns: list[str], rows: list[list]) -> str:
    """A markdown table, and the blank line after it."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    return "\n".join(lines + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]) + "\n"


def _same_worlds(a: Path, b: Path) -> bool:
    files = sorted(p.name for p in a.glob("*.yaml"))
    return (
        bool(files)
        and files == sorted(p.name for p in b.glob("*.yaml"))
        and all(sha256_file(a / f) == sha256_file(b / f) for f in files)
    )


def _policy_table(rows: list[dict], key: str) -> str:
    keys = list(dict.fromkeys(r[key] for r in rows))
    lines = [f"| {key} | network | scripted pilot | always straight |", "|---|---|---|---|"]
    for k in keys:
        by = {r["policy"]: r for r in rows if r[key] == k}
        lines.append(
            f"| {k} | " + " | ".join(format_group(by.get(p)) for p in ("network", "scripted", "straight")) + " |"
        )
    return "\n".join(lines) + "\n"
