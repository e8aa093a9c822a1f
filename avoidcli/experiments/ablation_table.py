"""The ablation table (docs/ABLATION.md) as markdown, from an ablation report: each lever's success
per family beside the baseline's (a difference inside both intervals is marked as inside the noise),
the rows' status (live, recorded, stale) and the commits they were made at."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from avoidcli.render.markdown import FORENSICS_COLUMNS, forensics_cells
from avoidcli.util.fileio import write_text
from avoidcli.util.markdown import md_table
from avoidcli.util.provenance import describe_code, provenance_line
from avoidcli.util.stats import format_group, wilson_interval


def overlap(a: dict, b: dict) -> bool:
    return a["ci95"][0] <= b["ci95"][1] and b["ci95"][0] <= a["ci95"][1]


def row_commit(r: dict):
    return (r.get("code") or {}).get("commit") if isinstance(r.get("code"), dict) else r.get("code")


# The page is one generated block (its provenance line first: avoidcli/util/provenance.py), so that every
# line of it is known for generated, by docs-check and by the scan for figures typed into prose alike.
PAGE = "ablation-page"
PAGE_BEGIN, PAGE_END = f"<!-- {PAGE}:begin -->", f"<!-- {PAGE}:end -->"


def page_name(ablation_file) -> str:
    """The block an ablation file's table is: ``ablation-<stem>-page`` for those of OWN_PAGES
    (ablations/realism.yaml, motion.yaml, dynamics.yaml, speed.yaml, speed-avx2.yaml), ``ablation-page`` for any other
    (ablations/quick.yaml), so that one page can hold several."""
    stem = Path(str(ablation_file)).stem
    return f"ablation-{stem}-page" if stem in OWN_PAGES else PAGE


# ablation files whose table is a block of its own beside the quick one's
OWN_PAGES = {"realism", "motion", "dynamics", "speed", "speed-avx2"}


def families_page(out: Path) -> Path:
    """The page beside ``out`` that holds its table per family and the levers not run yet (one page
    each keeps both readable: docs/ABLATION.md's beside is docs/ablation-families.md)."""
    return out.with_name(f"{out.stem.lower()}-families{out.suffix}")


def write_page(out: Path, page: str, name: str) -> None:
    """``page`` (the block ``name``) into ``out``: in place of that block where the file has it, after
    the file's other blocks where it has others, else as the whole file."""
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    text = out.read_text() if out.is_file() else ""
    if begin in text and end in text:
        text = text[: text.index(begin)] + page + text[text.index(end) + len(end) :].lstrip("\n")
    elif "<!-- ablation" in text:
        text = text.rstrip("\n") + "\n\n" + page
    else:
        text = page
    write_text(out, text)


def write_pages(out: Path, result: dict) -> None:
    """``avoid ablation --out``: the lever table into ``out`` and its page per family beside it."""
    name, families = page_name(result["file"]), families_page(out)
    table, per_family = markdown(result, families.name)
    write_page(out, table, name)
    write_page(families, per_family, f"{name}-families")


def markdown(result: dict, families_name: str) -> tuple[str, str]:
    """The lever table (the block ``page_name``) and, for the page ``families_name`` beside it, the
    table per family and the levers not run yet (the block ``page_name``-families)."""
    rows = result["rows"]
    # The page's run is the code that judged its rows: each row names the commit that scored it, and is
    # shown live or recorded only where its key (config, suite, the pipeline's code) is this code's, stale
    # with its reason where not. So the page says what this commit's code gives, and docs-check reads it
    # against this commit (its fingerprint, its own ablation file and record), not the rows' oldest.
    one = result.get("code")
    name = page_name(result["file"])
    # every family of any row, in the order rows name them: rows scored on a suite that has grown since
    # (stale) lack the new families, whose cells are then '-'
    families = [f for f in dict.fromkeys(f for r in rows for f in r["families"]) if f != "all"]
    return _table(result, name, one, families, families_name), _families(result, name, one, families)


def pooled(r: dict, families: list[str]) -> dict | None:
    """A row's successes over ``families`` (those it has) as one group with its interval, or None."""
    gs = [r["families"][f] for f in families if f in r["families"]]
    k, n = sum(g["successes"] for g in gs), sum(g["worlds"] for g in gs)
    if not n:
        return None
    lo, hi = wilson_interval(k, n)
    return {"successes": k, "worlds": n, "success_rate": k / n, "ci95": [lo, hi]}


def against(g: dict | None, b: dict | None) -> str:
    """A group's difference to the baseline's in points, inside or outside the noise (the intervals)."""
    if g is None or b is None:
        return "-"
    diff = g["success_rate"] - b["success_rate"]
    noise = " (inside the noise)" if overlap(g, b) else f" ({'better' if diff > 0 else 'worse'}, outside the noise)"
    return f"{100 * diff:+.0f} points" + noise


def _table(result: dict, name: str, one, families: list[str], families_name: str) -> str:
    rows = result["rows"]
    base = next((r for r in rows if r["name"] == result["baseline"]), None)
    where = _where(result)
    focus = result.get("focus") or []
    focus_head = f" | {', '.join(focus)} | against the baseline there" if focus else ""
    # the pipelines' wall time, where any row kept it (a lever's cost beside its quality: ablations/speed.yaml)
    timed = any(r.get("pipeline_s") for r in rows)
    time_head = " | pipeline time" if timed else ""
    lines = [
        f"<!-- {name}:begin -->",
        "<!-- generated by `avoid ablation` from the runs named in each row; do not edit by hand -->",
        provenance_line(one),
        f"Each lever is a whole quick pipeline (`{result['file']}`), its final network flown on the "
        f"{result['split']} seeds of the suite (never the test seeds). Success with 95% Wilson intervals; "
        "'inside the noise' where the pooled interval overlaps the baseline's, 'outside the noise' where not. "
        f"Rows: {where}. Each row names the commit of the code that scored it and the processor it ran on."
        + (
            f" The families the levers are about ({', '.join(focus)}) are pooled in a column of their own."
            if focus
            else ""
        )
        + (
            " The pipeline time is the whole pipeline's wall time on the row's processor, which drifts "
            "between runs on a shared machine: compare rows run on one machine, one after the other."
            if timed
            else ""
        ),
        "",
        "| lever | overrides | run | final | validation suite, all families "
        f"| in distribution | out of distribution | against the baseline{focus_head}{time_head} |",
        "|---|---|---|---|---|---|---|---|" + ("---|---|" if focus else "") + ("---|" if timed else ""),
    ]
    # a text two rows or more share (where they came from, why they are stale) is said once, as a note
    said = Counter(t for r in rows for t in (r.get("source"), r.get("stale_reason")) if t)
    notes: dict[str, int] = {t: 0 for t, n in said.items() if n > 1}
    base_focus = pooled(base, focus) if base is not None else None
    for r in rows:
        line = _lever_line(r, base, families, notes)
        if focus:
            mine = pooled(r, focus)
            verdict = "baseline" if r is base else against(mine, base_focus)
            line += f" {format_group(mine)} | {verdict} |"
        if timed:
            s, kernels = r.get("pipeline_s"), r.get("kernels")  # the processor stands in the run column
            line += (f" {s:.0f} s" + (f" (oneDNN {kernels})" if kernels else "") + " |") if s else " - |"
        lines.append(line)
    if any(notes.values()):
        said_once = sorted((n, text) for text, n in notes.items() if n)  # numbered as the rows met them
        lines += ["", "Notes: " + "; ".join(f"({n}) {text}" for n, text in said_once) + "."]
    lines += [
        "",
        f"Per family, and the levers not run yet: [{families_name}]({families_name}).",
        f"<!-- {name}:end -->",
    ]
    return "\n".join(lines) + "\n"


def _families(result: dict, name: str, one, families: list[str]) -> str:
    rows = result["rows"]
    fam = [
        f"<!-- {name}-families:begin -->",
        "<!-- generated by `avoid ablation` from the runs named in each row; do not edit by hand -->",
        provenance_line(one),
        f"The levers of `{result['file']}` per family ({result['split']} seeds): worlds crossed; beside them, each "
        "run's own unseen and canonical maps (the pipeline's eval: reported, never chosen on).",
        "",
    ]
    per_family = [
        [
            r["name"],
            *(
                f"{r['families'][f]['successes']}/{r['families'][f]['worlds']}" if f in r["families"] else "-"
                for f in families
            ),
            format_group(r["unseen"]),
            format_group(r["canonical"]),
            describe_code(r.get("code")) + f", {r.get('cpu_id') or 'processor not kept'}",
        ]
        for r in rows
    ]
    head = ["lever", *families, "run's unseen", "run's canonical", "scored at"]
    fam.append(md_table(head, per_family).rstrip("\n"))
    focus = result.get("focus") or []
    crashes = [
        [r["name"], f, *forensics_cells(r["forensics"][f])]
        for f in focus
        for r in rows
        if (r.get("forensics") or {}).get(f)
    ]
    if crashes:
        fam += [
            "",
            f"Crash forensics on the families the levers are about ({result['split']} seeds, each lever's "
            "crashes there): the share the teacher, put at the drone's state k ticks before the crash, still "
            "flies through (avoidable: decisions come late), the share where the obstacle was never in the "
            "camera's view, and the teacher's disagreement with the network's last commands.",
            "",
            md_table(["lever", "family", *FORENSICS_COLUMNS], crashes).rstrip("\n"),
        ]
    not_run = result.get("not_run", [])
    if not_run:
        fam += ["", f"Not run yet (each: `avoid ablation {result['file']} --only NAME`):", ""]
        for r in not_run:
            sets = ", ".join(f"`{s}`" for s in r["set"]) or "no overrides"
            fam.append(f"- **{r['name']}**: {r['description']} ({sets})")
    return "\n".join([*fam, f"<!-- {name}-families:end -->"]) + "\n"


def _note(notes: dict[str, int], text: str) -> str:
    """``text`` itself, or "note N" where it is one of ``notes`` (numbered as first met)."""
    if text not in notes:
        return text
    if not notes[text]:
        notes[text] = 1 + max(notes.values())
    return f"note {notes[text]}"


def _where(result: dict) -> str:
    """Where the table's rows come from: this disk's runs, the committed record, or neither (stale)."""
    rows = result["rows"]
    status = {
        s: sum(r.get("status", "recorded" if r.get("recorded") else "live") == s for r in rows)
        for s in ("live", "recorded", "stale")
    }
    return (
        f"{status['live']} from this disk's runs, {status['recorded']} from `{result['record']}` (scored under "
        f"the same config, suite file and code as the file and the code say now), {status['stale']} *stale*: "
        "scored under other settings or code than now, or before rows kept their provenance (the row says "
        "why); stale rows are kept, not dropped, until their lever is run again"
    )


def _lever_line(r: dict, base: dict | None, families: list[str], notes: dict[str, int]) -> str:
    """A lever's row: its overrides, its run and where it was scored, its success pooled, in and out of
    distribution, and its difference to the baseline (inside the noise or not)."""
    allg, ind = r["families"].get("all"), r["families"].get("in_distribution")
    oodg = pooled(r, [f for f in families if f != "in_distribution"])
    verdict = "baseline" if r is base else "-" if base is None else against(allg, base["families"]["all"])
    sets = "<br>".join(f"`{s}`" for s in r["set"]) or "(none)"
    state = r.get("status", "recorded" if r.get("recorded") else "live")
    cpu = r.get("cpu_id") or "processor not kept"  # rows scored before rows kept it have none
    made = describe_code(r.get("code")) + f", {cpu}" + (f", {_note(notes, r['source'])}" if r.get("source") else "")
    stale = {"live": "", "recorded": " (*recorded*)", "stale": f" (*stale*: {_note(notes, r.get('stale_reason'))})"}[
        state
    ]
    return (
        f"| **{r['name']}**: {r['description']} | {sets} | `{r['run']}` ({made}){stale} | {r['final']} | "
        f"{format_group(allg)} | "
        f"{format_group(ind)} | {format_group(oodg)} | {verdict} |"
    )
