"""What made a file: the code's commit, in words and as the provenance line of a generated markdown block
(``avoid ablation --out`` writes its table as one), and the refusal to write such a block from a modified tree."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from avoidcli.errors import AvoidError

# tracked files that differ from the commit, the markdown docs and their pictures aside (a block written into
# README.md, or the picture written beside it, does not change the code that writes the next one)
DIRTY_STATUS = ("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)*.md", ":(exclude)docs/images")


def _git(*args, cwd: Path | None = None) -> str:
    return subprocess.run(
        ["git", *args], capture_output=True, text=True, check=True, cwd=cwd or Path(__file__).parent
    ).stdout.strip()


def code_provenance() -> dict:
    """The git commit of this code and whether the tree differs from it (tracked files but the
    markdown docs, which generated blocks are written into): ``{"commit": full sha or "unknown",
    "dirty": bool or None}``."""
    try:
        # status from the top of the work tree: its pathspec '.' is the folder it runs in
        top = Path(_git("rev-parse", "--show-toplevel"))
        return {"commit": _git("rev-parse", "HEAD"), "dirty": bool(_git(*DIRTY_STATUS, cwd=top))}
    except Exception:
        return {"commit": "unknown", "dirty": None}


def _flag(v) -> str:
    return "unknown" if v is None else str(bool(v)).lower()


def provenance_line(run_code) -> str:
    """The line a generated markdown block carries first (docs/formats-results.md, generated docs blocks)::

        <!-- avoid:provenance run=<commit> run_dirty=<bool|unknown> written=<commit> written_dirty=<bool> -->

    for a block made from a run whose code was ``run_code`` (a ``code_provenance`` dict, an older
    report's string, or None), written by this code."""
    if isinstance(run_code, dict):
        run, run_dirty = run_code.get("commit") or "unknown", run_code.get("dirty")
    elif isinstance(run_code, str) and run_code not in ("", "unknown"):
        run, run_dirty = run_code.split("+")[0], run_code.endswith("+changes")
    else:
        run, run_dirty = "unknown", None
    here = code_provenance()
    return (
        f"<!-- avoid:provenance run={run[:12]} run_dirty={_flag(run_dirty)} written={here['commit'][:12]} "
        f"written_dirty={_flag(here['dirty'])} -->"
    )


def describe_code(code) -> str:
    """What made a result, in words: 'commit 9a0caf4', 'commit 9a0caf4 with uncommitted changes',
    or 'an unrecorded commit'. Takes the dict of ``code_provenance`` and the strings older
    reports stored ('9a0caf4', '9a0caf4+changes')."""
    if isinstance(code, str) and code not in ("", "unknown"):
        commit, dirty = code.split("+")[0], code.endswith("+changes")
    elif isinstance(code, dict) and code.get("commit") not in (None, "", "unknown"):
        commit, dirty = code["commit"], bool(code.get("dirty"))
    else:
        return "an unrecorded commit"
    return f"commit {commit[:7]}" + (" with uncommitted changes" if dirty else "")


def dirty_docs_refusal(target: Path, allowed: bool) -> str | None:
    """Why writing a generated docs block into ``target`` is refused, or None: a file inside a
    git work tree with uncommitted changes to tracked files would get a block the commit it
    names did not make. ``allowed`` (ALLOW_DIRTY=1, --allow-dirty) lets it through; the block
    then says so."""
    if allowed:
        return None
    try:
        top = _git("rev-parse", "--show-toplevel", cwd=Path(target).resolve().parent)
        status = _git(*DIRTY_STATUS, cwd=Path(top))
    except Exception:
        return None  # not in a git work tree (a scratch copy): nothing a commit could name
    if status:
        return (
            f"{target}: the tree has uncommitted changes (git status), so the block would name a commit that "
            "did not make it; commit first, or pass ALLOW_DIRTY=1 (--allow-dirty) to write a block marked as "
            "written from a modified tree"
        )
    return None


def refuse_dirty_docs(target: Path, allow_dirty: bool = False) -> None:
    """Stop before a generated block is written into ``target`` from a modified tree, unless
    allowed (``allow_dirty``, or ALLOW_DIRTY=1 in the environment)."""
    refusal = dirty_docs_refusal(target, allow_dirty or bool(os.environ.get("ALLOW_DIRTY")))
    if refusal:
        raise AvoidError(refusal)
