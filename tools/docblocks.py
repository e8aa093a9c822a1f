"""Generated blocks in markdown files: their markers, the provenance line each carries (written by
``avoidcli.util.provenance.provenance_line``, which the product's ``avoid ablation --out`` uses too; read
here), the mark of a block whose run is older than the code its numbers depend on, and a run's machine in
the words the blocks use.

A generated block (README.md, docs/*.md) sits between ``<!-- NAME:begin -->`` and
``<!-- NAME:end -->`` (blocks nest: the ablation block inside the robustness block). Its first
line inside is its provenance, written by the command that writes the block::

    <!-- avoid:provenance run=<commit> run_dirty=<true|false|unknown> written=<commit> written_dirty=<true|false> -->

``run`` is the commit of the code that made the numbers (the run's report.json, suite.json or
bench.json says which; 'unknown' where the run recorded none), ``written`` the commit of the
code that wrote the block. A provenance line outside any block applies to the whole file (a
file that a command writes whole, docs/RESULTS.md). ``python -m tools docs-check`` (make docs-check) reads
these lines; with ``--mark`` it puts, right after the provenance line of each block whose run
predates a change to the code it depends on::

    <!-- avoid:stale -->
    > **From an older commit.** ... (why, and the command that regenerates it)
    <!-- /avoid:stale -->

and takes the mark away again once the block is current. Writing the block anew drops it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from avoidcli.util.provenance import provenance_line

BEGIN = re.compile(r"<!--\s*([\w.-]+):begin\s*-->")
END = re.compile(r"<!--\s*([\w.-]+):end\s*-->")
PROVENANCE = re.compile(r"<!--\s*avoid:provenance\s+(.*?)\s*-->")
STALE_BEGIN, STALE_END = "<!-- avoid:stale -->", "<!-- /avoid:stale -->"


def dirty_note(run_code) -> str:
    """A sentence for the block's text when its run or its writing was not a clean commit, else ''."""
    line = provenance_line(run_code)
    fields = parse_provenance(line)
    notes = []
    if fields.get("run_dirty") == "true":
        notes.append("its run's code had uncommitted changes")
    if fields.get("written_dirty") == "true":
        notes.append("it was written from a tree with uncommitted changes (ALLOW_DIRTY)")
    return f"Note: {' and '.join(notes)}; no commit reproduces it exactly." if notes else ""


def parse_provenance(line: str) -> dict:
    m = PROVENANCE.search(line)
    return dict(kv.split("=", 1) for kv in m.group(1).split() if "=" in kv) if m else {}


@dataclass
class Block:
    """One generated block of a file (or the file itself, name ``None``), by line numbers (0-based)."""

    name: str | None
    begin: int  # the marker line (-1 for the file)
    end: int  # the end marker line (len(lines) for the file)
    provenance: dict = field(default_factory=dict)
    provenance_at: int | None = None
    stale_span: tuple[int, int] | None = None  # the mark's first and last line


def blocks(text: str) -> list[Block]:
    """Every block of ``text``, and the file itself where it carries a provenance line of its own."""
    lines = text.splitlines()
    stack, found = [Block(None, -1, len(lines))], []
    for n, line in enumerate(lines):
        if m := BEGIN.search(line):
            stack.append(Block(m.group(1), n, -1))
            continue
        if (m := END.search(line)) and len(stack) > 1 and stack[-1].name == m.group(1):
            b = stack.pop()
            b.end = n
            found.append(b)
            continue
        top = stack[-1]
        if PROVENANCE.search(line) and top.provenance_at is None:
            top.provenance, top.provenance_at = parse_provenance(line), n
        elif line.strip() == STALE_BEGIN and top.stale_span is None:
            close = next((k for k in range(n, len(lines)) if lines[k].strip() == STALE_END), n)
            top.stale_span = (n, close)
    if stack[0].provenance_at is not None:
        found.append(stack[0])
    return sorted(found, key=lambda b: b.begin)


def set_mark(text: str, block: Block, mark: str | None) -> str:
    """``text`` with ``block``'s stale mark replaced by ``mark`` (lines), or removed (None)."""
    lines = text.splitlines()
    if block.stale_span is not None:
        del lines[block.stale_span[0] : block.stale_span[1] + 1]
    if mark is not None:
        at = (block.provenance_at if block.provenance_at is not None else block.begin) + 1
        lines[at:at] = [STALE_BEGIN, mark, STALE_END]
    return "\n".join(lines) + ("\n" if text.endswith("\n") else "")


# an input that names the default checkpoint (the Makefile's DEFAULT_CHECKPOINT) rather than every file in
# models/, resolved by docs_check.resolve_inputs: shipping another file leaves a block that flies the default as it is
DEFAULT_MODEL = "$(DEFAULT_CHECKPOINT)"


def describe_machine(m: dict | None, threads: bool = True) -> str:
    """A report's machine (``learn.hardware.machine_info``) in words: 'AMD EPYC (AuthenticAMD family 25
    model 1), 2 CPU cores; kernels: ATen AVX2, oneDNN Intel AVX2, 2 threads; no GPU; torch 2.13.0+cpu'.
    Reports written before the instruction sets were recorded say less. ``threads`` False leaves the
    thread count out (the machine, not how one run used it)."""
    if not m:
        return "not recorded"
    gpu = f"GPU {m['gpu']}" if m.get("gpu") else "no GPU"
    ident = f" ({m['cpu_id']})" if m.get("cpu_id") else ""
    if m.get("onednn_isa"):
        pins = "".join(f", {k}={v}" for k, v in (m.get("pins") or {}).items())
        used = f", {m.get('threads')} threads" if threads else ""
        kernels = f"; kernels: ATen {m['cpu_capability']}, oneDNN {m['onednn_isa']}{used}{pins}"
    else:
        kernels = f" ({m['cpu_capability']})" if m.get("cpu_capability") else ""
    return f"{m['cpu']}{ident}, {m['cores']} CPU cores{kernels}; {gpu}; torch {m['torch']}"
