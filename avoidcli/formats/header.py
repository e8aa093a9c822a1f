"""The one check of a file's header: every versioned avoid file names its ``format`` and
``version``, and every reader refuses another format or a version it does not know with the
same one line, naming the file and ending with the fix.

``read_json`` applies it to the JSON manifests and summaries; the episode, checkpoint,
world and run-manifest readers apply it to the header their own file kinds carry."""

from __future__ import annotations

import json
from pathlib import Path

from avoidcli.errors import AvoidError
from avoidcli.util.fileio import loads_json, read_text


def check_header(data, fmt: str, version: int | tuple[int, ...], source, fix: str, error=AvoidError) -> dict:
    """``data`` (a file's parsed header: a dict) if it names ``fmt`` at ``version`` (or one of
    several versions a reader still takes); else ``error`` with one line naming ``source``
    and ending with ``fix``."""
    found = data.get("format") if isinstance(data, dict) else None
    if found != fmt:
        raise error(f"{source}: not an {fmt} file (its format is {found!r}); {fix}")
    versions = version if isinstance(version, tuple) else (version,)
    found_version = data.get("version")
    if isinstance(found_version, bool) or found_version not in versions:
        readable = ", ".join(map(str, versions))
        raise error(f"{source}: {fmt} version {found_version!r} is not one this avoid reads ({readable}); {fix}")
    return data


def read_json(path: str | Path, fmt: str, version: int | tuple[int, ...], fix: str) -> dict:
    """A JSON file avoid wrote, checked for its format and version; ``fix`` ends every error."""
    path = Path(path)
    if not path.is_file():
        raise AvoidError(f"{path}: missing; {fix}")
    text = read_text(path, f"{fmt} file")
    try:
        data = loads_json(text, path)
    except json.JSONDecodeError as e:
        raise AvoidError(f"{path}: line {e.lineno}: not valid JSON (truncated or edited?); {fix}") from None
    except (ValueError, RecursionError) as e:  # a 5,000-digit integer, or nesting deeper than Python parses
        raise AvoidError(f"{path}: cannot be parsed as JSON ({type(e).__name__}: {str(e)[:80]}); {fix}") from e
    return check_header(data, fmt, version, path, fix)


def read_stage_output(
    folder: str | Path, name: str, fmt: str, version: int | tuple[int, ...], what: str, command: str, fix: str
) -> dict:
    """The manifest ``name`` of a stage's output ``folder`` (``what``: the folder's kind, for the
    message; ``command``: the stage that writes it), checked; one line naming what is missing."""
    folder = Path(folder)
    path = folder / name
    if not folder.is_dir():
        raise AvoidError(f"{folder}: {what} folder not found; run '{command} --out {folder}' first")
    if not path.is_file():
        raise AvoidError(f"{path}: missing; {folder} is not a finished '{command}' output ({fix})")
    return read_json(path, fmt, version, fix)
