"""One rule for reusing a stored result: its key covers everything that made it.

A stored result (a baseline's flight, a suite checkpoint's flights, a lever's pipeline run, a row
of the committed ablation record) is reused only when the key stored with it equals the key a
fresh run would write now. A key, format ``avoid.result-key`` version 1 (JSON)::

    format, version
    what        what the result is, for messages ("suite flights", "lever run")
    inputs      {name: sha256}: every input file by content (worlds, checkpoint, suite file)
    config      {section: resolved config section}: the settings the stage reads (in full, so
                that a mismatch names the field that changed)
    code        {"modules": [avoidcli module names], "sha256": code_digest(modules)}: the source
                of those modules and of every avoidcli module they import, transitively
    machine     where a result depends on the processor (a network's forward pass): the torch
                device kind and the instruction sets ATen and oneDNN use (learn.hardware.kernel_key)

``mismatch(stored, wanted)`` gives None for equal keys and otherwise the first field that
differs, as a reason a person can act on ("config.sim.speed_mps: 2.0 -> 3.0"). Whoever keeps
results either makes a mismatched one again, or, where it cannot be made again here (a row of
the committed record whose run is on another disk), keeps it and marks it stale with that reason.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import json
from pathlib import Path

KEY_FORMAT, KEY_VERSION = "avoid.result-key", 1
PACKAGE = "avoidcli"
_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # avoidcli/util/reuse.py -> avoidcli/


def json_digest(data) -> str:
    """sha256 of the canonical JSON of ``data`` (sorted keys)."""
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def _module_file(name: str) -> Path | None:
    parts = name.split(".")[1:]
    if not parts:
        return _PACKAGE_DIR / "__init__.py"
    rel = Path(*parts)
    for p in (_PACKAGE_DIR / rel.with_suffix(".py"), _PACKAGE_DIR / rel / "__init__.py"):
        if p.is_file():
            return p
    return None


def _imports(name: str, path: Path) -> set[str]:
    """The avoidcli modules that module ``name`` (file ``path``) imports, at any depth of its code."""
    is_pkg = path.name == "__init__.py"
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == PACKAGE:
                found.add(target)
                found.update(f"{target}.{a.name}" for a in node.names)  # 'from avoidcli.stages import eval'
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == PACKAGE)
    return {m for m in found if _module_file(m) is not None}


@functools.lru_cache(maxsize=None)
def module_closure(*modules: str) -> tuple[str, ...]:
    """``modules`` and every avoidcli module they import, transitively, sorted."""
    seen, todo = set(), list(modules)
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        path = _module_file(m)
        if path is None:
            raise ValueError(f"reuse.code_digest: no module {m!r} in {_PACKAGE_DIR}")
        seen.add(m)
        todo += sorted(_imports(m, path) - seen)
    return tuple(sorted(seen))


@functools.lru_cache(maxsize=None)
def code_digest(*modules: str) -> str:
    """sha256 over the source of ``modules`` and of every avoidcli module they import: it
    changes whenever the code on a result's path does (comments included: a re-made result
    costs time, a stale one costs trust)."""
    h = hashlib.sha256()
    for m in module_closure(*modules):
        h.update(m.encode() + b"\0" + _module_file(m).read_bytes() + b"\0")
    return h.hexdigest()


def code_key(*modules: str) -> dict:
    return {"modules": sorted(modules), "sha256": code_digest(*modules)}


def make_key(what: str, inputs: dict, config: dict, code: dict, machine: dict | None = None) -> dict:
    key = {"format": KEY_FORMAT, "version": KEY_VERSION, "what": what, "inputs": inputs, "config": config, "code": code}
    if machine is not None:
        key["machine"] = machine
    # through JSON once: tuples become lists and floats their repr, as a stored key reads back
    return json.loads(json.dumps(key, sort_keys=True))


def _short(v) -> str:
    s = json.dumps(v, sort_keys=True) if not isinstance(v, str) else v
    if isinstance(v, str) and len(v) == 64 and all(c in "0123456789abcdef" for c in v):
        return v[:12]  # a sha256
    return s if len(s) <= 40 else s[:37] + "..."


def first_difference(a, b, where: str = "") -> str | None:
    """The dotted path of the first field where ``a`` and ``b`` differ, with both values, or None."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a:
                return f"{where}{k}: (absent) -> {_short(b[k])}"
            if k not in b:
                return f"{where}{k}: {_short(a[k])} -> (absent)"
            d = first_difference(a[k], b[k], f"{where}{k}.")
            if d is not None:
                return d
        return None
    if a != b:
        return f"{where.rstrip('.')}: {_short(a)} -> {_short(b)}"
    return None


def mismatch(stored: dict | None, wanted: dict) -> str | None:
    """None when ``stored`` is ``wanted``; else why not, naming the first field that differs."""
    if not isinstance(stored, dict):
        return "no key stored with it (made before results carried one)"
    if (
        stored.get("code") != wanted.get("code")
        and stored.get("config") == wanted.get("config")
        and stored.get("inputs") == wanted.get("inputs")
    ):
        mods = ", ".join((wanted.get("code") or {}).get("modules", []))
        return f"the code changed since it was made ({mods} and what they import)"
    return first_difference(stored, wanted)


def read_key(path: str | Path) -> dict | None:
    """The key stored at ``path``, or None (absent or unreadable: nothing to reuse)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("format") == KEY_FORMAT else None
