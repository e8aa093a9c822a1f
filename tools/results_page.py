"""`python -m tools results page`: docs/RESULTS.md from a finished paper-scale pipeline run and its studies.

Every number in the report is read from the run's files (report.json, each variant's
eval/summary.json and clips/meta.json, studies/*/study.json); nothing is typed in. The
pictures it shows are copied next to the report (``<out dir>/images/results/``); nothing else
is written (shipping the final network to ``models/`` is ``avoid ship``'s alone: section 11
names the command). Writing into a file of a git work tree with uncommitted changes is refused
unless asked for (``allow_dirty``; ``provenance.dirty_docs_refusal``).
"""

from __future__ import annotations

from pathlib import Path

from avoidcli.errors import AvoidError
from avoidcli.render.markdown import stage_times
from avoidcli.util.fileio import sha256_file, write_text
from avoidcli.util.paths import (
    CHECKPOINT,
    CLIP_META,
    CLIPS_DIR,
    CURVES,
    EVAL_DIR,
    REPORT_JSON,
    STUDIES_DIR,
    SUITE_JSON,
    SUMMARY,
    TRAIN_DIR,
    TRAJECTORIES_PNG,
)
from avoidcli.util.provenance import code_provenance, describe_code, refuse_dirty_docs
from avoidcli.util.stats import format_group
from tools.blocks import ABLATION_MD, suites_summary
from tools.docblocks import describe_machine, dirty_note, provenance_line
from tools.results_lead import lead_row_inputs, section_lead
from tools.results_studies import section_studies
from tools.run_view import RunView, copy_picture, load_run_file, metres, pct, run_config

PAPER = {"train_acc": 0.96, "test_acc": 0.81, "maps": "3/3"}
SHIPPED_CHECKPOINT = Path("models") / "paper_3dcnn.pt"
PIPELINE_CMD = "Command: `avoid pipeline --config configs/paper.yaml` (the first step of `make paper`). "


PAGE = "results-page"


def write(
    run_dir: str | Path, out: str | Path, ship_to: str | Path = SHIPPED_CHECKPOINT, allow_dirty: bool = False
) -> Path:
    """docs/RESULTS.md from a finished paper-scale run and its studies, section by section; every
    number and sentence from the run's files. ``ship_to`` is where section 11 says to ship the
    final network (with ``avoid ship``); nothing is written there."""
    run_dir, out, ship_to = Path(run_dir), Path(out), Path(ship_to)
    refuse_dirty_docs(out, allow_dirty)
    report = load_run_file(run_dir / REPORT_JSON)
    if report is None:
        raise AvoidError(
            f"{run_dir / 'report.json'}: not found; run 'make paper' (avoid pipeline --config configs/paper.yaml) first"
        )
    d = _view(run_dir, out, ship_to, report)
    _section_header(d)
    section_lead(d)
    _section_paper(d)
    _section_closed_loop(d)
    _section_time(d)
    section_studies(d)
    _section_robustness(d)
    _section_targets(d)
    _section_shipped(d)
    # one generated block, so that every line of the page is known for generated (docs-check, the prose scan)
    write_text(out, "\n".join([f"<!-- {PAGE}:begin -->", *d.lines, f"<!-- {PAGE}:end -->"]) + "\n")
    return out


def _view(run_dir: Path, out: Path, ship_to: Path, report: dict) -> RunView:
    """The run's files the sections read, loaded once, and an empty page."""
    recorded = report.get("run_dir", str(run_dir))

    def show(path) -> str:
        """A path the run recorded, shown under the run folder as given here."""
        p = str(path)
        return str(run_dir) + p[len(recorded) :] if p.startswith(recorded) else p

    rows = {r["variant"]: r for r in report["rows"]}
    final = report["final"]
    run_cfg = run_config(run_dir)
    lines: list[str] = []
    return RunView(
        run_dir=run_dir,
        out=out,
        ship_to=ship_to,
        report=report,
        docs=out.parent,
        show=show,
        images=out.parent / "images" / "results",
        bc=rows.get("bc"),
        final=final,
        bc_sum=load_run_file(run_dir / "bc" / EVAL_DIR / SUMMARY),
        final_sum=load_run_file(Path(final["eval_dir"]) / SUMMARY),
        meta=load_run_file(run_dir / "bc" / CLIPS_DIR / CLIP_META),
        lines=lines,
        add=lines.append,
        machine=describe_machine(report.get("machine")),
        run_cfg=run_cfg,
        fps=run_cfg.sim.control_hz if run_cfg else 15,
    )


def _section_header(d: RunView) -> None:
    """The title, and what made the report: commands, machine, code versions."""
    run_dir, out, report, add, machine = d.run_dir, d.out, d.report, d.add, d.machine
    add(provenance_line(report.get("code")))
    add(lead_row_inputs(run_dir))
    add("# Results: the paper's experiment at its own scale, and beyond\n")
    study_codes = sorted(
        {describe_code(load_run_file(p).get("code")) for p in sorted((run_dir / STUDIES_DIR).glob("*/study.json"))}
    )
    note = dirty_note(report.get("code"))
    add(
        "Everything below was produced by `make paper`, that is `avoid pipeline --config configs/paper.yaml`, then "
        "the "
        "`avoid study` commands named in each section, then "
        f"`python -m tools results page --run {run_dir} --out {out}`. Machine "
        f"(from `report.json`): {machine}. Numbers are read from the run's files; see each section for the file. "
        "Code: the "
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
            f"{PIPELINE_CMD}Data: {meta['frames']:,} frames ({meta['frames'] / fps / 3600:.2f} h at {fps:g} fps) "
            "from the scripted pilot in "
            f"{len({e['world'] for e in meta['episodes']})} training arenas, "
            f"{c['train']['episodes'] + c['test']['episodes']} episodes; "
            f"train {c['train']['clips']:,} clips ({c['train']['episodes']} episodes), test {c['test']['clips']:,} "
            "clips "
            f"({c['test']['episodes']} episodes). Clips of {meta['clip_length']} frames at "
            f"{meta['image_size'][0]}x{meta['image_size'][1]}. File: `{run_dir}/bc/clips/meta.json`.\n"
        )
    if bc:
        add("| | ours (bc) | paper |\n|---|---|---|")
        add(f"| train accuracy | {pct(bc['train_acc'])} | {pct(PAPER['train_acc'], 0)} |")
        add(f"| test accuracy | {pct(bc['test_acc'])} | {pct(PAPER['test_acc'], 0)} |")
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
        add(f"![bc training curves]({copy_picture(curves, images, 'bc_curves.png', docs)})\n")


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
        f"{PIPELINE_CMD}Each network flew the same worlds (`{run_dir}/worlds`, never seen in training, and the "
        "canonical maps in "
        "`worlds/`), beside always-straight (the floor) and the scripted pilot (the ceiling). Success rates carry "
        "95% Wilson intervals. From `report.json` and each variant's `eval/summary.json`.\n"
    )
    add(
        "| variant | train clips | offline test acc | unseen maps crossed | canonical | mean progress of crashed "
        "flights (m) | mean min clearance (m) |"
    )
    add("|---|---|---|---|---|---|---|")
    for r in report["rows"]:
        s = load_run_file(Path(r["eval_dir"]) / SUMMARY) if r.get("eval_dir") else bc_sum
        pol = "network"
        if r["variant"].startswith("baseline: "):
            pol = r["variant"].split(": ")[1]
        u = (s or {}).get("policies", {}).get(pol, {}).get("unseen") or {}
        add(
            f"| {r['variant']} | {r.get('train_clips', '-')} | {pct(r.get('test_acc'))} | "
            f"{format_group(r['unseen'])} | "
            f"{format_group(r['canonical'])} | {metres(u.get('mean_crash_progress_m'))} | "
            f"{metres(u.get('mean_min_clearance_m'))} |"
        )
    add("")
    traj = Path(final["eval_dir"]) / TRAJECTORIES_PNG
    if traj.is_file():
        add(
            f"The final network ({final['variant']}) on the canonical maps (like the paper's Figures 5 and 6; blue: "
            "network, "
            "green: scripted pilot, red: always-straight; a cross marks a crash), "
            f"`{show(final['eval_dir'])}/trajectories.png`:\n"
        )
        add(f"![final trajectories]({copy_picture(traj, images, 'final_trajectories.png', docs)})\n")
    bc_traj = run_dir / "bc" / EVAL_DIR / TRAJECTORIES_PNG
    if bc_traj.is_file():
        add("Plain behaviour cloning on the same maps:\n")
        add(f"![bc trajectories]({copy_picture(bc_traj, images, 'bc_trajectories.png', docs)})\n")


PAPER_BUDGET_MIN = 15  # the paper config's pipeline on 2 CPU cores (issue 46; 25 before it, 60 before that)


def _section_time(d: RunView) -> None:
    """Section 3: each stage's wall time."""
    run_dir, report, L, add, machine = d.run_dir, d.report, d.lines, d.add, d.machine
    add("## 3. Time of each stage\n")
    add(
        f"{PIPELINE_CMD}Wall time in seconds on {machine}, from `{run_dir}/report.json`: gen-world "
        f"{report.get('gen_world_s', '-')} s; "
        f"the whole pipeline, every variant, {report['elapsed_s']:.0f} s ({report['elapsed_s'] / 60:.1f} min; "
        f"budget: {PAPER_BUDGET_MIN} min, {'within' if report['elapsed_s'] <= 60 * PAPER_BUDGET_MIN else 'over'} it).\n"
    )

    L.extend(stage_times(report))
    add("")


def _section_robustness(d: RunView) -> None:
    """The paper run's final network on the robustness suite (make paper's suite-test), as one row per
    suite beside the scripted pilot; the shipped checkpoints' leaderboard and the levers are linked,
    not copied (a block stands in one page)."""
    d.add("## Robustness: the suite\n")
    d.add(
        "The shipped checkpoints on every family of both suites, with crash forensics: "
        "[robustness.md](robustness.md); every lever behind the quick config's defaults: "
        f"[{ABLATION_MD}]({ABLATION_MD}).\n"
    )
    suite_dir = d.run_dir / "suite-test"
    if (suite_dir / SUITE_JSON).is_file():
        summary = suites_summary(suite_dir, "paper-suite").splitlines()
        d.add("\n".join(line for line in summary if not line.startswith("<!-- ")) + "\n")


def _section_targets(d: RunView) -> None:
    """Section 10: the targets, met or not, from the numbers above."""
    report, bc, final, add = d.report, d.bc, d.final, d.add
    add("## 10. Targets\n")
    fin_u = final.get("unseen") or {}
    best_acc = max((r.get("test_acc") or 0) for r in report["rows"])
    add("| target | measured | met |\n|---|---|---|")
    add(
        f"| test accuracy on the episode split >= 90% | bc {pct(bc and bc['test_acc'])}, best variant "
        f"{pct(best_acc)} | "
        f"{'yes' if best_acc >= 0.90 else 'no'} |"
    )
    rate = fin_u.get("success_rate")
    add(
        f"| >= 95% of 100 unseen maps crossed | {format_group(fin_u)} | "
        f"{'yes' if rate is not None and rate >= 0.95 and fin_u.get('worlds', 0) >= 100 else 'no'} |"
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
            f"The final variant's ({final['variant']}) checkpoint is `{ck}` (sha256 {sha256_file(ck)[:16]}...); "
            "`avoid ship "
            f"{ck} --to {ship_to}` ships it without its optimiser state.{shipped} Fly it without training: `avoid eval "
            f"--checkpoint {ship_to} --worlds worlds --out runs/shipped` (the canonical maps).\n"
        )


def _shipped_from(path: Path) -> str | None:
    """The sha256 of the checkpoint that ``path`` (a shipped one) was shipped from."""
    import torch  # torch takes a second to import; modules that only sometimes need it keep it here

    ck = torch.load(path, map_location="cpu", weights_only=False)
    return ck.get("shipped_from", {}).get("sha256") if isinstance(ck, dict) else None
