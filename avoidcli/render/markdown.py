"""The records of formats/ as markdown (and the plain text both renderers share): the one place
that writes a percentage, a crash forensics line or a leaderboard."""

from __future__ import annotations

import json

from avoidcli.formats.forensics import KS, CrashShares
from avoidcli.formats.suite_report import SuiteReport, labels
from avoidcli.util.markdown import md_table
from avoidcli.util.stats import format_group, format_rate


def percent(v: float | None, digits: int = 0) -> str:
    """A share as avoid prints it: '42%' ('-' for none)."""
    return "-" if v is None else f"{100 * v:.{digits}f}%"


# ------------------------------------------------------------------ crash forensics
FORENSICS_COLUMNS = ("crashes", *(f"avoidable k={k}" for k in KS), "never in view", "teacher disagreed")


def forensics_cells(shares: CrashShares) -> list[str]:
    """The one rendering of crash forensics' shares, in ``FORENSICS_COLUMNS``' order: crashes, the share
    the teacher still rescues k ticks before (each k of ``KS``), never in view, the teacher's disagreement."""
    return [
        str(shares["crashes"]),
        *(percent(shares["avoidable_share"].get(str(k))) for k in KS),
        percent(shares["out_of_view_share"]),
        percent(shares["mean_disagreement_share"]),
    ]


def forensics_text(shares: CrashShares) -> str:
    """Crash forensics in words (the console's line, a page's sentence), from ``forensics_cells``."""
    cells = forensics_cells(shares)
    avoidable = ", ".join(f"k={k} {c}" for k, c in zip(KS, cells[1 : 1 + len(KS)]))
    return (
        f"the teacher put at the drone's state k ticks before still crosses: {avoidable}; "
        f"obstacle never in view {cells[-2]}; the teacher disagreed on {cells[-1]} of the last frames"
    )


# ------------------------------------------------------------------ the suite report
def leaderboard(report: SuiteReport) -> str:
    """suite.md: one row per family, one column per checkpoint and per baseline; the families'
    simulator settings; mean progress and clearance; each checkpoint's crash forensics."""
    lbs = labels(report)
    cols = [*lbs, "scripted", "straight"]
    rows = []
    for f in report["families"]:
        ceil = f["ceiling"]
        cells = [format_rate(f["policies"][c]["successes"], f["policies"][c]["worlds"]) for c in cols]
        rows.append([f["name"], f["worlds"], *cells, format_rate(ceil["raw_crossed"], ceil["raw_draws"])])
    lines = [
        f"Suite `{report['suite']['name']}` ({report['split']} seeds; suite file sha256 "
        f"{report['suite']['sha256'][:12]}): worlds crossed, 95% Wilson interval.",
        "",
        md_table(["family", "worlds", *cols, "scripted ceiling (raw draws)"], rows).rstrip("\n"),
    ]
    settings = [[f["name"], f"`{json.dumps(f['sim'], sort_keys=True)}`"] for f in report["families"] if f.get("sim")]
    if settings:
        title = "Simulator settings a family sets over the run's config (`sim:` in the suite file):"
        lines += ["", title, "", md_table(["family", "sim"], settings).rstrip("\n")]
    progress = [
        [
            f["name"],
            *(
                f"{f['policies'][c]['mean_progress_frac']:.2f} / {f['policies'][c]['mean_min_clearance_m']:.2f}"
                for c in cols
            ),
        ]
        for f in report["families"]
    ]
    title = "Mean progress (share of the map) and mean minimum clearance (m):"
    lines += ["", title, "", md_table(["family", *cols], progress).rstrip("\n")]
    crashed = [
        [f["name"], lb, *forensics_cells(f["forensics"][lb])]
        for f in report["families"]
        for lb in lbs
        if f["forensics"][lb]["crashes"]
    ]
    lines += [
        "",
        "Crash forensics per checkpoint (share of its crashes): the teacher put at the drone's state "
        "k ticks before the crash still crosses; the obstacle hit was never in the camera's view:",
        "",
        md_table(["family", "checkpoint", *FORENSICS_COLUMNS], crashed).rstrip("\n"),
    ]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ the pipeline report
def _attention(rows: list[dict]) -> list[str]:
    """What each variant cost the person (or the stand-in), for the variants that record it."""
    costed = [r for r in rows if "attention" in r]
    if not costed:
        return []
    keys = ("flights", "minutes_watched", "key_ticks", "person_ticks", "takeovers")
    return [
        "",
        "What each variant cost the person (here the stand-in, flying in real time): flights, minutes of "
        "flight watched, ticks at the keys, ticks in control, takeovers:",
        "",
        md_table(
            ["variant", "flights", "minutes watched", "ticks at the keys", "ticks in control", "takeovers"],
            [[r["variant"], *(r["attention"][k] for k in keys)] for r in costed],
        ).rstrip("\n"),
    ]


def stage_times(report: dict) -> list[str]:
    """Markdown rows of each variant's wall time per stage (report.md and the results pages)."""
    lines = ["| variant | record | preprocess | train | eval | total |", "|---|---|---|---|---|---|"]
    for r in report["rows"]:
        if "stages_s" in r:
            st = r["stages_s"]
            lines.append(
                f"| {r['variant']} | "
                + " | ".join(str(st.get(k, "-")) for k in ("record", "preprocess", "train", "eval"))
                + f" | {r['elapsed_s']} |"
            )
    return lines


def pipeline_report(report: dict) -> str:
    """report.md: each variant's data, offline accuracy and closed-loop success (validation too, where
    the final network was chosen on it), what the person's variants cost, the wall times."""
    validation = any("validation" in r for r in report["rows"])
    extra = " validation worlds crossed |" if validation else ""
    lines = [
        "| variant | episodes | train clips | offline test acc (paper 81%) | offline train acc (paper 96%) "
        "| unseen worlds crossed | canonical maps crossed |" + extra,
        "|---|---|---|---|---|---|---|" + "---|" * validation,
    ]
    for r in report["rows"]:
        lines.append(
            f"| {r['variant']} | {r.get('episodes', '-')} | {r.get('train_clips', '-')} "
            f"| {percent(r.get('test_acc'), 1)} | {percent(r.get('train_acc'), 1)} "
            f"| {format_group(r['unseen'])} | {format_group(r['canonical'])} |"
            + (f" {format_group(r.get('validation'))} |" if validation else "")
        )
    samples = sorted({r["train_acc_sample"] for r in report["rows"] if r.get("train_acc_sample")})
    if samples:
        lines += [
            "",
            f"Offline train accuracy: on a seeded sample of {', '.join(map(str, samples))} of each larger "
            "train split (eval.offline_train_clips); the test accuracy on the whole test split.",
        ]
    lines += _attention(report["rows"])
    if report.get("final_chosen_by") == "validation":
        lines += [
            "",
            f"Final network: {report['final']['variant']}, the best on the validation worlds "
            "(dagger.validation_worlds; the test worlds choose nothing).",
        ]
    # wall times differ from run to run by nature: marked so that 'avoid manifest' leaves them out
    lines += [
        "",
        "<!-- avoid:volatile -->",
        f"Wall time, seconds (gen-world {report.get('gen_world_s', '-')} s, "
        f"whole pipeline {report.get('elapsed_s', '-')} s):",
        "",
        *stage_times(report),
        "<!-- /avoid:volatile -->",
    ]
    return "\n".join(lines) + "\n"
