"""Small helpers every stage uses: atomic writes, hashes, JSON."""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import re
import shutil
import tempfile
import zipfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import yaml

from avoidcli.errors import AvoidError

MAX_TEXT_BYTES = 64 * 2**20  # configs, worlds and keystroke files are small; a bigger file is a wrong path
# Limits checked before YAML is parsed, where Python's own limits would end in a traceback: an
# integer of more than 4300 digits stops int() with ValueError, and nesting of a few hundred
# levels stops PyYAML's recursive constructor with RecursionError. No field of avoid's files
# needs a number of more than a few dozen digits or more than a few levels.
MAX_YAML_BYTES = 4 * 2**20  # a 500 m world with thousands of obstacles is a few hundred kB
MAX_NUMBER_DIGITS = 100
MAX_YAML_DEPTH = 32


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    A crash or Ctrl-C mid-write leaves the old file (or none) in place, never a torn one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; finished files get the usual mode
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def failure_kind(e: BaseException) -> str:
    """The kind of failure behind an unreadable file, in a few words, for the one-line error.

    Loaders that catch everything (numpy, zipfile and torch raise many kinds) name the kind
    with this and chain the exception (``raise ... from e``), so ``--debug`` shows the cause."""

    detail = (str(e).strip().splitlines() or [""])[0][:160]
    named = f"{type(e).__name__}: {detail}" if detail else type(e).__name__
    if isinstance(e, PermissionError):
        return "permission denied"
    if isinstance(e, IsADirectoryError):
        return "it is a folder, not a file"
    if isinstance(e, OSError):
        return f"cannot be read ({e.strerror or named})"
    if isinstance(e, (ImportError, AttributeError)):
        return f"written by another version of torch, numpy or avoid ({named})"
    if isinstance(e, (zipfile.BadZipFile, EOFError, pickle.UnpicklingError)) or (
        isinstance(e, RuntimeError) and ("zip archive" in detail or "PytorchStreamReader" in detail)
    ):
        return f"corrupt or truncated ({named})"
    return named


def read_text(path: str | Path, what: str, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """A small UTF-8 text file (config, world, keystroke file), or one line saying why not;
    a file above ``max_bytes`` is refused before it is read."""
    path = Path(path)
    try:
        if path.stat().st_size > max_bytes:
            raise AvoidError(
                f"{path}: {path.stat().st_size:,} bytes is too big for a {what} (at most {max_bytes:,}); "
                "pass the right file"
            )
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise AvoidError(
            f"{path}: byte {e.start} is not UTF-8 text, so this is not a {what}; pass the right file"
        ) from None
    except OSError as e:
        raise AvoidError(
            f"{path}: cannot read this {what} ({e.strerror}); check the path and its permissions"
        ) from None


def check_number_digits(text: str, source: str, what: str) -> None:
    """Refuse a number of more than MAX_NUMBER_DIGITS digits, naming the line (int() would stop
    with a traceback past 4300, and no field needs a fraction of that)."""

    m = re.search(r"\d{%d,}" % (MAX_NUMBER_DIGITS + 1), text)
    if m:
        run = re.match(r"\d+", text[m.start() :]).group()
        raise AvoidError(
            f"{source}: line {text.count(chr(10), 0, m.start()) + 1}: a number of {len(run):,} digits "
            f"(at most {MAX_NUMBER_DIGITS} in a {what}): fix the value"
        )


def check_json_depth(text: str, source: str) -> None:
    """Refuse JSON nested deeper than MAX_YAML_DEPTH, before json.loads: past ~1000 levels it
    raises RecursionError, and a RecursionError caught in Python 3.11 can leave the interpreter's
    AST recursion counter wrong, so that a later, unrelated ``ast.literal_eval`` (numpy's .npy
    header) fails with SystemError. Strings are blanked first; the rest is two cumulative sums."""

    code = np.frombuffer(re.sub(r'"(?:[^"\\]|\\.)*"', '""', text).encode("utf-8", "replace"), np.uint8)
    if len(code) == 0:
        return
    opens = (code == ord("[")) | (code == ord("{"))
    closes = (code == ord("]")) | (code == ord("}"))
    depth = np.cumsum(opens.astype(np.int32)) - np.cumsum(closes.astype(np.int32))
    if depth.max() > MAX_YAML_DEPTH:
        raise AvoidError(
            f"{source}: nested more than {MAX_YAML_DEPTH} levels deep; no avoid file is: it is damaged or "
            "not one of avoid's"
        )


def loads_json(text: str, source) -> Any:
    """``json.loads`` behind the nesting check (check_json_depth), for every JSON file avoid reads:
    the check sits with the parse so no reader can skip it. json's own errors pass through."""
    check_json_depth(text, str(source))
    return json.loads(text)


def check_yaml_limits(text: str, source: str, what: str) -> None:
    """Refuse, naming ``source`` and the line, YAML text that Python could not parse without a
    traceback: numbers of more than MAX_NUMBER_DIGITS digits, or flow or block nesting deeper
    than MAX_YAML_DEPTH. Checked on the text, before parsing: a bound on the work parsing does."""

    check_number_digits(text, source, what)
    depth, quote = 0, ""
    for i, ch in enumerate(text):  # flow nesting: brackets and braces outside quotes and comments
        if quote:
            quote = "" if ch == quote or ch == "\n" else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
            if depth > MAX_YAML_DEPTH:
                raise AvoidError(
                    f"{source}: line {text.count(chr(10), 0, i) + 1}: nested more than {MAX_YAML_DEPTH} "
                    f"levels deep; a {what} needs a few: fix the brackets"
                )
        elif ch in "]}":
            depth = max(0, depth - 1)
    for n, line in enumerate(text.splitlines(), 1):  # block nesting: indentation and '- ' items
        stripped = line.lstrip(" ")
        if not stripped or stripped.startswith("#"):
            continue
        level = (len(line) - len(stripped)) // 2 + len(re.match(r"(?:-\s+)*", stripped).group().split("-")) - 1
        if level > MAX_YAML_DEPTH:
            raise AvoidError(
                f"{source}: line {n}: nested more than {MAX_YAML_DEPTH} levels deep; a {what} needs a "
                "few: fix the indentation"
            )


def file_hashes(folder: str | Path, names) -> dict[str, str]:
    """{name: sha256} of the files ``names`` in ``folder`` (for a stage's manifest)."""
    return {n: sha256_file(Path(folder) / n) for n in names}


def check_file_hashes(folder: str | Path, files: dict, listed_in: str | Path, fix: str) -> None:
    """Each file a manifest lists is there and has the content hash it lists (else one line naming it)."""
    for name, want in (files or {}).items():
        p = Path(folder) / name
        if not p.is_file():
            raise AvoidError(f"{p}: missing, though {listed_in} lists it; {fix}")
        if sha256_file(p) != want:
            raise AvoidError(
                f"{p}: does not match its sha256 in {listed_in}: the file is truncated, corrupted or swapped; {fix}"
            )


def check_free_disk(folder: str | Path, need_bytes: float, what: str) -> None:
    """Refuse, before any work, a job whose output would not fit the free disk under ``folder``."""

    p = Path(folder).absolute()
    while not p.exists():
        p = p.parent
    free = shutil.disk_usage(p).free
    if need_bytes > free:
        raise AvoidError(
            f"{folder}: {what} needs about {need_bytes / 1e9:.2f} GB, but only {free / 1e9:.2f} GB is free "
            f"there; free some space, write elsewhere (--out or --set run_dir=...), or make the job smaller"
        )


def remove_stale_temps(folder: str | Path) -> int:
    """Delete the temporary files that ``atomic_path`` leaves behind when a process is killed
    mid-write (``.<name>.<random>.tmp``); a rerun starts clean. Returns how many it removed."""
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    stale = [p for p in folder.glob(".*.tmp") if p.is_file()]
    for p in stale:
        p.unlink()
    return len(stale)


def write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def torch_bytes(obj: Any) -> bytes:
    """``torch.save`` of ``obj`` as bytes. Saving to a path would name the zip's inner folder after
    the file (a random temporary name here), so equal checkpoints would differ in bytes; saved
    to a buffer, equal contents give equal bytes."""

    import torch  # torch takes a second to import; modules that only sometimes need it keep it here

    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def copy_file(src: str | Path, dst: str | Path) -> None:
    """Copy ``src`` onto ``dst`` atomically (a killed copy leaves no torn ``dst``)."""

    with atomic_path(dst) as tmp:
        shutil.copyfile(src, tmp)


def write_text(path: str | Path, text: str) -> None:
    write_bytes(path, text.encode())


def write_json(path: str | Path, obj: Any) -> None:
    write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_npz(path: str | Path, arrays: dict[str, Any]) -> None:
    """Write arrays as an uncompressed ``.npz`` that ``numpy.load`` reads, atomically and
    byte-reproducibly (``numpy.savez`` stamps each member with the current time)."""

    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
            for name, arr in arrays.items():
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                with zf.open(info, "w", force_zip64=True) as f:
                    np.lib.format.write_array(f, np.asanyarray(arr), allow_pickle=False)


# libyaml's parser where PyYAML was built with it (about 10x faster), else the pure-Python one: the same
# constructors behind both, so the same data
YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def read_yaml(path: Path, what: str, fix: str, error=AvoidError, loader=None):
    """A YAML file a user wrote (config, world), parsed, or one line naming the file and line:
    refused above MAX_YAML_BYTES before it is read, and past Python's limits before it is parsed."""
    text = read_text(path, what, MAX_YAML_BYTES)
    check_yaml_limits(text, str(path), what)
    try:
        return yaml.load(text, Loader=loader or YAML_LOADER)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f" line {mark.line + 1}:" if mark else ""
        raise error(f"{path}:{line} not valid YAML; {fix}") from None
    except (ValueError, RecursionError) as e:  # past the limits above all the same: still one line
        raise error(f"{path}: cannot be parsed ({type(e).__name__}: {str(e)[:100]}); {fix}") from e
