"""Measured figures typed into the docs' prose, outside the generated blocks.

Every number a run measured (a time, a percentage, a success count such as 19/20, a ratio, a
rate, a size) lives in a generated block (tools/docblocks.py) written by a command
from the run's own files, so it names its commit and ``python -m tools docs-check`` knows when it is old.
A figure typed into the prose around the blocks goes stale silently and then contradicts them;
``find`` lists each such figure, and ``python -m tools docs-check`` fails on any (tests/test_docs.py too).

What is not prose: the lines inside a block (between ``<!-- NAME:begin -->`` and
``<!-- NAME:end -->``; a page a command writes whole is one block: docs/RESULTS.md,
docs/ABLATION.md), fenced code, and inline code that is a command or a config setting
(``avoid eval --fresh 100``, ``train.epochs=4``). What is allowed in prose: the constants of the
method and of the paper (``CONSTANTS``), each named there with why.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from tools import docblocks

_NUM = r"\d[\d,]*(?:\.\d+)?"
_UNITS = (
    r"ms|s|secs?|seconds?|mins?|minutes?|h|hours?|%|times|[kKMG]i?B|[KMG]B/s|"
    r"frames/s|clips/s|steps/s|ticks/s|decisions/s|fps|FPS|[MG]FLOP(?:/s)?"
)
# A figure: a number with a unit of time, share, ratio, rate or size; a count 'k/N' or 'k of N';
# a decimal 'of' something (a ratio); a wall time written as 4m32s.
FIGURE = re.compile(
    rf"(?<![\w./]){_NUM}\s?(?:{_UNITS})(?![\w/])"
    rf"|(?<![\w.\-/]){_NUM}x(?![\w/])"  # a ratio, 1.7x (not 3x3x3, not 8 x 32)
    r"|(?<![\w.\-/$])\d+\s?/\s?\d+(?![\w/]|\.\w)"
    r"|(?<![\w.\-])\d+ of (?:the |its |their )?\d+\b"
    r"|(?<![\w.\-])\d+\.\d+ of\b"
    r"|\b\d+m\d+(?:\.\d+)?s\b"
)
# Constants of the method, not measurements: typed where the method is described.
CONSTANTS = re.compile(
    r"95% (?:Wilson |confidence )?(?:CI|intervals?)"  # the confidence level of every interval
    r"|\b7:3\b"  # the paper's train/test split
    r"|\b15 (?:fps|Hz)\b"  # the paper's control and camera rate
)
# The paper's reported figures (96% train, 81% test accuracy, 3 of 3 maps; its 7:3 split as 70%
# and 30%): constants of the comparison, allowed on a line that names the paper.
PAPER_FIGURES = {"96%", "81%", "3/3", "3 of 3", "70%", "30%"}
_INLINE_CODE = re.compile(r"`([^`]*)`")
_COMMANDISH = re.compile(r"^(?:avoid |make |python|torchrun |pip |--|\.venv/)|=")


@dataclass(frozen=True)
class Figure:
    file: Path
    line: int
    figure: str
    text: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: '{self.figure}' in: {self.text.strip()[:120]}"


def _without_code(line: str) -> str:
    """The line with its command-like inline code spans blanked (their numbers are arguments)."""
    return _INLINE_CODE.sub(lambda m: " " if _COMMANDISH.search(m.group(1)) else m.group(0), line)


def prose_lines(text: str):
    """(line number, line) for each line of a markdown text that is prose: outside generated
    blocks (as ``docblocks.blocks`` finds them, markers included) and fenced code."""
    inside = {n for b in docblocks.blocks(text) if b.name is not None for n in range(b.begin, b.end + 1)}
    fence = False
    for n, line in enumerate(text.splitlines()):
        if n in inside:
            continue
        if line.lstrip().startswith("```"):
            fence = not fence
            continue
        if fence or line.lstrip().startswith("<!--"):
            continue
        yield n + 1, line


def find_in_text(text: str, file: Path) -> list[Figure]:
    found = []
    for n, line in prose_lines(text):
        scan = CONSTANTS.sub(" ", _without_code(line))
        for m in FIGURE.finditer(scan):
            figure = m.group(0)
            if figure in PAPER_FIGURES and "paper" in line.lower():
                continue
            found.append(Figure(file, n, figure, line))
    return found


def find(paths: list[Path]) -> list[Figure]:
    """Every measured figure in the prose of these markdown files."""
    return [f for p in paths for f in find_in_text(Path(p).read_text(encoding="utf-8"), Path(p))]
