"""The README's and docs' generated blocks written from a run's own files: the robustness block
(suite report and ablation table), a pipeline report's block, the machines block (one config on
two processors), and ``write_block``, which puts a block between its markers."""

from __future__ import annotations

import os
from pathlib import Path

from avoidcli.errors import AvoidError
from avoidcli.experiments import manifest
from avoidcli.experiments.pipeline import with_start_validation
from avoidcli.formats.forensics import KS
from avoidcli.formats.suite_file import load_suite
from avoidcli.formats.suite_report import load_report, pooled
from avoidcli.render.markdown import forensics_cells, pipeline_report
from avoidcli.util.fileio import read_yaml, write_text
from avoidcli.util.paths import REPORT_JSON, RESOLVED_CONFIG, SUITE_JSON, SUITE_MD, SUMMARY
from avoidcli.util.provenance import describe_code, refuse_dirty_docs
from avoidcli.util.stats import format_group
from tools.docblocks import describe_machine, dirty_note, provenance_line
from tools.run_view import load_run_file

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
    file = report.get("suite", {}).get("file")
    if file and Path(file).name != "standard.yaml":  # the default suite file goes without saying
        parts.append(f"--suite {file}")
    for c in report["checkpoints"]:
        parts += [f"--checkpoint {c['path']}", f"--label {c['label']}"]
    if report["split"] != "test":
        parts.append(f"--split {report['split']}")
    return " ".join([*parts, f"--out {suite_dir}"])


def flown_at(report: dict) -> str:
    """Where a suite report's flights ran: 'flown at commit abc1234; machine: AMD EPYC (...)' (a report
    written before suites kept their machine says 'machine: not recorded')."""
    machine = describe_machine(report.get("machine"), threads=False)
    return f"flown at {describe_code(report.get('code'))}; machine: {machine}"


def forensics_sentence(report: dict, label: str, control_hz: float = 15.0) -> str:
    """What ``label``'s crash forensics over all families (the suite's pooled 'all' row) say, computed from them."""
    shares = pooled(report)["forensics"][label]
    if not shares["crashes"]:
        return f"`{label}` did not crash on these worlds: no forensics to read.\n"
    cells = forensics_cells(shares)  # crashes, avoidable at each k of KS, never in view, teacher disagreed
    rescued = [f"{k} ticks ({k / control_hz:.1f} s) before in {c}" for k, c in zip(KS, cells[1 : 1 + len(KS)])][::-1]
    text = (
        f"Over all families, the obstacle was never in the camera's view in {cells[-2]} of `{label}`'s "
        f"{shares['crashes']} crashes; the scripted pilot put at the drone's state {rescued[0]} of them still "
        f"crosses, {', '.join(rescued[1:])}, and it disagreed with the network on {cells[-1]} of the last frames"
    )
    late = (shares["out_of_view_share"] or 0) < 0.2 and (shares["avoidable_share"][str(max(KS))] or 0) >= 0.5
    return text + (
        ": the crashes are decisions made too late on obstacles the camera showed, not what the camera cannot see.\n"
        if late
        else ".\n"
    )


def robustness_block(suite_dir: Path, ablation_md: Path, target: Path) -> str:
    """docs/robustness.md's block, between its markers: the suite report of ``suite_dir`` (prose,
    command, leaderboard, forensics), every number read from that report; the levers are linked, not
    copied (``ablation_md``: a block stands in one page). Links relative to ``target``'s folder."""
    rel = lambda p: os.path.relpath(p, Path(target).resolve().parent)  # noqa: E731
    docs = ablation_md.resolve().parent
    report = (
        load_report(suite_dir, f"run the suite again into {suite_dir}") if (suite_dir / SUITE_JSON).is_file() else None
    )
    code = (report or {}).get("code")
    note = dirty_note(code)
    L = [
        BLOCK_BEGIN,
        provenance_line(code),
        "## The shipped checkpoints on the suites",
        "",
        SUITE_PROSE.format(formats=rel(docs / "formats.md")),
    ]
    if report is not None:
        labels = [c["label"] for c in report["checkpoints"]]
        L += [
            f"On the {report['split']} seeds (`{suite_command(report, suite_dir)}`; `{suite_dir / SUITE_MD}`; "
            f"{flown_at(report)}), checkpoints {', '.join(f'`{lb}`' for lb in labels)}:" + (f" {note}" if note else ""),
            "",
            (suite_dir / SUITE_MD).read_text().rstrip("\n"),
            "",
            *(forensics_sentence(report, lb) for lb in labels),
        ]
    else:
        L += [f"No suite report in `{suite_dir}` yet: `make suite-models` writes one.", ""]
    L += [
        f"Every lever behind these recipes, scored on the validation seeds: [{rel(ablation_md)}]({rel(ablation_md)}).",
        BLOCK_END,
    ]
    return "\n".join(L) + "\n"


SUMMARY_BLOCK = "suites"  # the README's block: suites_summary alone


def suite_block(suite_dir: Path, name: str) -> str:
    """A suite report as the block ``name``: the command that made it, its leaderboard (suite.md) and each
    checkpoint's crash forensics, every number read from ``suite_dir``'s files (the realism suite's block);
    the block ``suites`` is the summary per included suite alone (``suites_summary``)."""
    if name == SUMMARY_BLOCK:
        return suites_summary(suite_dir, name)
    if not (suite_dir / SUITE_JSON).is_file():
        raise AvoidError(f"{suite_dir / SUITE_JSON}: not found; run avoid suite --out {suite_dir} first")
    report = load_report(suite_dir, f"run the suite again into {suite_dir}")
    code, labels = report.get("code"), [c["label"] for c in report["checkpoints"]]
    note = dirty_note(code)
    lines = [
        f"<!-- {name}:begin -->",
        provenance_line(code),
        f"On the {report['split']} seeds (`{suite_command(report, suite_dir)}`; `{suite_dir / SUITE_MD}`; "
        f"{flown_at(report)}), checkpoints {', '.join(f'`{lb}`' for lb in labels)}:" + (f" {note}" if note else ""),
        "",
        (suite_dir / SUITE_MD).read_text().rstrip("\n"),
        "",
        *(forensics_sentence(report, lb) for lb in labels),
        f"<!-- {name}:end -->",
    ]
    return "\n".join(lines) + "\n"


# The realism issue's bar on a family: 90% or more, or, where the scripted pilot itself crosses less
# than 95% of it, within 5 points of the scripted pilot.
BAR_RATE, BAR_TEACHER_BELOW, BAR_WITHIN = 0.90, 0.95, 0.05


def meets_bar(student: dict, scripted: dict) -> bool:
    """Whether a checkpoint's group on a family meets the bar (BAR_RATE, or near a teacher that fails)."""
    rate, ceiling = student["successes"] / student["worlds"], scripted["successes"] / scripted["worlds"]
    return rate >= BAR_RATE or (ceiling < BAR_TEACHER_BELOW and rate >= ceiling - BAR_WITHIN - 1e-9)


def _pooled(families: list[dict], policy: str) -> dict:
    return {
        "successes": sum(f["policies"][policy]["successes"] for f in families),
        "worlds": sum(f["policies"][policy]["worlds"] for f in families),
    }


def suites_summary(suite_dir: Path, name: str) -> str:
    """A report of ``suites/harder.yaml`` (or any suite that includes others) as the block ``name``: per
    checkpoint and per included suite, the worlds crossed, the in-distribution family, and how many
    families meet the bar (``meets_bar``) with those that do not, beside the scripted pilot; every
    number read from ``suite_dir``'s report (the README's view of both suites)."""
    if not (suite_dir / SUITE_JSON).is_file():
        raise AvoidError(f"{suite_dir / SUITE_JSON}: not found; run avoid suite --out {suite_dir} first")
    report = load_report(suite_dir, f"run the suite again into {suite_dir}")
    top = Path(report["suite"]["file"])
    data = load_suite(top)  # checks the file; its includes name the parts
    parts = [load_suite(top.parent / inc) for inc in _includes(top)] or [data]
    by_name = {f["name"]: f for f in report["families"]}
    labels = [c["label"] for c in report["checkpoints"]]
    head = "| checkpoint | in distribution | " + " | ".join(
        f"`{p.name}`: worlds crossed | `{p.name}`: families at the bar" for p in parts
    )
    lines = [
        f"<!-- {name}:begin -->",
        provenance_line(report.get("code")),
        f"On the {report['split']} seeds (`{suite_command(report, suite_dir)}`; "
        f"{flown_at(report)}). A family is at the bar where the checkpoint crosses "
        f"{BAR_RATE:.0%} of its worlds or more, or, where the scripted pilot crosses less than "
        f"{BAR_TEACHER_BELOW:.0%}, no more than {BAR_WITHIN * 100:.0f} points below it; those not at it are named.",
        "",
        head + " |",
        "|---" * (2 + 2 * len(parts)) + "|",
    ]
    for policy in [*labels, "scripted"]:
        cells = [f"`{policy}`" if policy in labels else "scripted pilot (the teacher)"]
        in_dist = by_name.get("in_distribution")
        cells.append(format_group(in_dist["policies"][policy]) if in_dist else "-")
        for p in parts:
            fams = [by_name[f.name] for f in p.families if f.name in by_name]
            cells.append(format_group(_pooled(fams, policy)))
            if policy == "scripted":
                cells.append("-")
                continue
            short = [f["name"] for f in fams if not meets_bar(f["policies"][policy], f["policies"]["scripted"])]
            cells.append(f"{len(fams) - len(short)}/{len(fams)}" + (f" (not: {', '.join(short)})" if short else ""))
        lines.append("| " + " | ".join(cells) + " |")
    lines.append(f"<!-- {name}:end -->")
    return "\n".join(lines) + "\n"


def _includes(suite_file: Path) -> list[str]:
    data = read_yaml(suite_file, "suite file", "see avoidcli/formats/suite_file.py")
    return list(data.get("include") or []) if isinstance(data, dict) else []


def report_block(run_dir: Path, name: str, budget_min: float | None = None) -> str:
    """A pipeline run's report (its report.json, rendered as the pipeline renders report.md) as the block
    ``name``, with the command that made it. Rendered afresh, not copied from report.md, so that a run made
    before the rendering learnt something (the noise variant's validation score, read from dagger0's flights)
    shows it; the run's own files are left as they are."""
    report = load_run_file(run_dir / REPORT_JSON)
    if report is None:
        raise AvoidError(f"{run_dir / REPORT_JSON}: not found; run the pipeline into {run_dir} first")
    config = run_dir / RESOLVED_CONFIG
    text = pipeline_report(with_start_validation(report))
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
                *budget_lines(report, budget_min),
                f"<!-- {name}:end -->",
            ]
        )
        + "\n"
    )


def budget_lines(report: dict, budget_min: float | None) -> list[str]:
    """The whole pipeline's wall time against its budget (``--budget-min``: 5 for make demo, 15 for the
    paper config), as the report block's last line; nothing without a budget."""
    if budget_min is None:
        return []
    took = report["elapsed_s"] / 60
    verdict = "within it" if took <= budget_min else "over it"
    return ["", f"The whole pipeline took {took:.1f} min here; its budget is {budget_min:g} min: {verdict}."]


# The paper's reported figures (Park & Oh, section IV): constants of the comparison, not results of ours.
PAPER_REPORTED = {"train_acc": "96%", "test_acc": "81%", "maps": "3 of 3 test maps", "data": "human flight in Gazebo"}


def paper_table_block(run_dir: Path, name: str = "paper-table") -> str:
    """The paper against ``avoid`` on one pipeline run: the paper's recipe (bc) and the run's final
    network, by offline accuracy and by maps flown, from the run's report.json."""
    report = load_run_file(run_dir / REPORT_JSON)
    if report is None:
        raise AvoidError(f"{run_dir / REPORT_JSON}: not found; run the pipeline into {run_dir} first")
    rows = {r["variant"]: r for r in report["rows"]}
    if "bc" not in rows:
        raise AvoidError(f"{run_dir / REPORT_JSON}: no bc variant; the paper-table block compares the paper's recipe")
    bc, final = rows["bc"], report["final"]

    def data(r: dict) -> str:
        return f"{r['episodes']} episodes labelled by the scripted pilot, {r['train_clips']} train clips"

    lines = [
        f"| | the paper (Park & Oh) | avoid: the paper's recipe (bc) | avoid: final network ({final['variant']}) |",
        "|---|---|---|---|",
        f"| data | {PAPER_REPORTED['data']} | {data(bc)} | {data(final)} |",
        *(
            f"| offline {split} accuracy | {PAPER_REPORTED[key]} | {bc[key]:.1%} | {final[key]:.1%} |"
            for split, key in (("train", "train_acc"), ("test", "test_acc"))
        ),
        f"| long maps crossed | {PAPER_REPORTED['maps']} | {format_group(bc['canonical'])} canonical | "
        f"{format_group(final['canonical'])} canonical |",
        f"| unseen corridors crossed | - | {format_group(bc['unseen'])} | {format_group(final['unseen'])} |",
    ]
    return (
        "\n".join(
            [
                f"<!-- {name}:begin -->",
                provenance_line(report.get("code")),
                f"From `{run_dir / REPORT_JSON}` ({describe_code(report.get('code'))}; "
                f"{describe_machine(report.get('machine'))}); 95% Wilson intervals:",
                "",
                *lines,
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
        report = load_run_file(run / REPORT_JSON)
        if report is None:
            raise AvoidError(f"{run / REPORT_JSON}: not found; run the pipeline into {run} first")
        reports.append(report)
    groups = _stage_differences(run_a, run_b)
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
    for label, final, flights in (("A", finals[0], flights_a), ("B", finals[1], flights_b)):
        lines.append(_final_line(label, final, flights))
    if flights_a is not None:
        lines += [
            "",
            f"Many-world flights: each final network in `{flights_a}` and `{flights_b}` (`avoid eval`), "
            "the same worlds for both.",
        ]
    return "\n".join(lines) + f"\n<!-- {name}:end -->\n"


def _stage_differences(run_a: Path, run_b: Path) -> dict[str, list]:
    """stage -> [artifacts of either run, differing, the first difference]: the stages in the order run A
    wrote them (dict order), then any only B has; the differences come in that order too (manifest.compare)."""
    compared = manifest.compare(run_a, run_b)
    names: dict[str, set] = {}
    for run in (run_a, run_b):
        for p in manifest.artifacts(run):
            rel = str(p.relative_to(run))
            names.setdefault(_artifact_group(rel), set()).add(rel)
    groups = {g: [len(n), 0, None] for g, n in names.items()}
    for d in compared["differences"]:
        row = groups.setdefault(_artifact_group(d["artifact"]), [0, 0, None])
        row[1] += 1
        row[2] = row[2] or f"`{d['artifact'].split('/')[-1]}`: {d['what']}"
    return groups


def _final_line(label: str, final: dict, flights: Path | None) -> str:
    """A run's final network in the machines block, with its many-world flights where given."""
    extra = ""
    if flights is not None:
        summary = load_run_file(flights / SUMMARY)
        if summary is None:
            raise AvoidError(f"{flights / SUMMARY}: not found; fly the final network there with 'avoid eval'")
        extra = f" {format_group(summary['policies']['network']['all'])} |"
    return (
        f"| {label} | {final['variant']} | {format_group(final.get('unseen'))} | "
        f"{format_group(final.get('canonical'))} |{extra}"
    )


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
