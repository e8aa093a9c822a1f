"""`avoid manifest`: content hashes of every artifact of a run folder, and their comparison.

A run is reproducible when a second run (another machine, another folder, another number of
workers) gives the same artifacts. Most artifacts are compared byte for byte. A few hold, by
design, what a second run cannot repeat: wall-clock times, the run folder's own path, the
number of worker processes, and the byte hashes of files that hold those. They are compared
by a *canonical digest* that leaves exactly these out, and nothing else:

    .json .jsonl .yaml   parsed; the keys VOLATILE_KEYS lists for that file name dropped at any
                         depth; the run folder's path inside strings written as '{run}'; a
                         string that is the sha256 of another artifact of the run written as
                         'sha256 of <its path>' (that artifact is compared in its own right);
                         then hashed as sorted JSON
    .pt                  loaded (weights only); tensors hashed by dtype, shape and bytes;
                         the rest as for JSON
    .md                  text with the run folder written as '{run}', without the lines between
                         '<!-- avoid:volatile -->' and '<!-- /avoid:volatile -->' (wall times)
    anything else        its bytes (.npz, .npy, .png, ...)

File ``run-manifest.json``, format ``avoid.run-manifest`` version 1 (written by ``avoid
pipeline`` at its end and by ``avoid manifest RUN``)::

    format, version
    volatile_keys        {file name pattern: [keys]} left out of canonical digests (VOLATILE_KEYS)
    artifacts            {relative path: {"kind": "bytes" | "json" | "jsonl" | "yaml" | "torch" | "text",
                                          "sha256": canonical digest, "bytes": size}}
                         every file under the run folder but this one, temporary files, and
                         TensorBoard's event files (tensorboard/, train.tensorboard: logs with
                         wall-clock times by nature; metrics.jsonl holds the same numbers)

``avoid manifest A --compare B`` compares two runs (folders or manifest files) artifact by
artifact, in the order run A wrote them, and names the first difference; with both folders
at hand it also says where inside the artifact the two first differ.
"""

from __future__ import annotations

import fnmatch
import functools
import hashlib
import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from avoidcli.errors import AvoidError
from avoidcli.formats.header import check_header
from avoidcli.util.fileio import YAML_LOADER, failure_kind, loads_json, sha256_file, write_json
from avoidcli.util.paths import METRICS, REPORT_JSON, STUDY_JSON, SUITE_JSON, TENSORBOARD_DIR

RUN_MANIFEST = "run-manifest.json"
RUN_MANIFEST_FORMAT, RUN_MANIFEST_VERSION = "avoid.run-manifest", 1
# What a faithful second run cannot repeat, by file name: wall-clock measurements, and the
# number of worker processes (the results never depend on it: the point of make repro)
VOLATILE_KEYS = {
    METRICS: ("time_s", "clips_per_s"),  # train: wall time and throughput per line
    # pipeline: wall time per stage, and what ran it: the machine and the code's commit (the same
    # bytes from another commit are what a refactoring must show)
    REPORT_JSON: ("elapsed_s", "stages_s", "gen_world_s", "machine", "code"),
    STUDY_JSON: ("code", "machine"),
    SUITE_JSON: ("elapsed_s", "machine"),  # avoid suite (a lever's validation suite in its run): wall time, machine
    # the baselines' stored flights: the digest of the code that flew them (reuse.code_digest)
    "straight-*.json": ("code_sha256",),
    "scripted-*.json": ("code_sha256",),
    "*.yaml": ("workers",),  # resolved configs: record.workers, eval.workers
    # checkpoints embed the resolved config; they, the train manifest and the eval summary also say
    # where the network ran (hardware.numerics: CPU, instruction sets, threads), which is what a
    # run on another machine must be compared across, not a difference in itself
    "*.pt": ("workers", "compute"),
    "manifest.json": ("compute",),
    "summary.json": ("compute",),
}
VOLATILE_BEGIN, VOLATILE_END = "<!-- avoid:volatile -->", "<!-- /avoid:volatile -->"
_KINDS = {".json": "json", ".jsonl": "jsonl", ".yaml": "yaml", ".pt": "torch", ".md": "text"}


# ----------------------------------------------------------------- canonical form
def volatile_keys(name: str) -> frozenset:
    return frozenset(k for pattern, keys in VOLATILE_KEYS.items() if fnmatch.fnmatch(name, pattern) for k in keys)


def run_roots(run_dir: Path) -> list[str]:
    """The run folder as artifacts may spell it: as given, resolved, and as the run's own
    config.yaml recorded it (a folder moved or copied after its run still compares)."""
    config = run_dir / "config.yaml"
    try:
        stamp = config.stat()
        stamp = (stamp.st_mtime_ns, stamp.st_size)
    except OSError:
        stamp = None
    return _run_roots(str(run_dir), stamp)


@functools.lru_cache(maxsize=8)
def _run_roots(run_dir_name: str, config_stamp) -> list[str]:
    # once per run folder and state of its config.yaml, not once per artifact (it was half of a manifest's time)
    run_dir = Path(run_dir_name)
    roots = {str(run_dir), str(run_dir.resolve()), os.path.abspath(run_dir)}
    try:
        recorded = yaml.load((run_dir / "config.yaml").read_text(), Loader=YAML_LOADER).get("run_dir")
        if isinstance(recorded, str) and recorded:
            roots |= {recorded, os.path.abspath(recorded)}
    except (OSError, yaml.YAMLError, AttributeError):
        pass  # a stage's folder on its own, or no readable config: the folder's own path only
    return sorted((r for r in roots if r not in ("", ".")), key=len, reverse=True)


class _Canon:
    def __init__(self, run_dir: Path, name: str, hashes: dict[str, str]):
        # a root counts only as a whole path: at a word's start, followed by '/' or its end
        self.roots = re.compile("|".join(rf"(?<![\w./-]){re.escape(r)}(?=/|$|[\s'\"])" for r in run_roots(run_dir)))
        self.drop = volatile_keys(name)
        self.hashes = hashes  # raw sha256 -> the artifact that has it

    def text(self, s: str) -> str:
        if s in self.hashes:
            return f"sha256 of {self.hashes[s]}"
        return self.roots.sub("{run}", s)

    def data(self, v: Any) -> Any:
        if isinstance(v, dict):
            return {str(k): self.data(x) for k, x in v.items() if k not in self.drop}
        if isinstance(v, (list, tuple)):
            return [self.data(x) for x in v]
        if isinstance(v, str):
            return self.text(v)
        if isinstance(v, np.ndarray) or type(v).__module__.startswith("torch"):
            return self.tensor(v)
        if isinstance(v, float) and v != v:
            return "NaN"
        return v

    @staticmethod
    def tensor(t) -> Any:
        import torch  # torch takes a second to import; modules that only sometimes need it keep it here

        if isinstance(t, torch.Tensor):
            t = t.detach().cpu().contiguous()
            raw = t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b""
            return {"tensor": str(t.dtype), "shape": list(t.shape), "sha256": hashlib.sha256(raw).hexdigest()}
        if isinstance(t, np.ndarray):
            return {
                "array": str(t.dtype),
                "shape": list(t.shape),
                "sha256": hashlib.sha256(np.ascontiguousarray(t).tobytes()).hexdigest(),
            }
        return repr(t)


def _kind(path: Path) -> str:
    return _KINDS.get(path.suffix, "bytes")


_SHA: dict[tuple, str] = {}


def _sha(path: Path) -> str:
    """sha256 of a file's bytes, read once per version of the file (a run's files are hashed
    for the hash references and again for their own digest)."""
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _SHA:
        _SHA[key] = sha256_file(path)
    return _SHA[key]


def raw_hashes(run_dir: Path, files: list[Path]) -> dict[str, str]:
    """sha256 of each artifact's bytes -> its path (the first by name when two are equal)."""
    out: dict[str, str] = {}
    for p in sorted(files, key=lambda p: str(p.relative_to(run_dir)), reverse=True):
        out[_sha(p)] = str(p.relative_to(run_dir))
    return out


def canonical(path: Path, run_dir: Path, hashes: dict[str, str]) -> Any:
    """The artifact in the form that is compared (see the module docstring); raw bytes for 'bytes'."""
    c, kind = _Canon(run_dir, path.name, hashes), _kind(path)
    try:
        if kind == "json":
            return c.data(loads_json(path.read_text(), path))
        if kind == "jsonl":
            return [c.data(loads_json(line, path)) for line in path.read_text().splitlines() if line.strip()]
        if kind == "yaml":
            return c.data(yaml.load(path.read_text(), Loader=YAML_LOADER))  # the worlds' files are most of a run
        if kind == "torch":
            import torch  # torch takes a second to import; modules that only sometimes need it keep it here

            return c.data(torch.load(path, map_location="cpu", weights_only=True))
        if kind == "text":
            out, skip = [], False
            for line in path.read_text().splitlines():
                if line.strip() == VOLATILE_BEGIN:
                    skip = True
                elif line.strip() == VOLATILE_END:
                    skip = False
                elif not skip:
                    out.append(c.text(line))
            return out
    except Exception as e:  # noqa: BLE001 - an unreadable artifact is itself a finding
        raise AvoidError(
            f"{path}: cannot be read as {kind} ({type(e).__name__}: {str(e)[:80]}); the file is damaged: "
            "rerun the stage that wrote it"
        ) from e
    return path.read_bytes()


def digest(path: Path, run_dir: Path, hashes: dict[str, str]) -> str:
    kind = _kind(path)
    if kind == "bytes":
        return _sha(path)
    try:
        form = canonical(path, run_dir, hashes)
    except AvoidError:  # damaged: it can only equal a file with the same damage
        return "unreadable:" + _sha(path)
    return hashlib.sha256(json.dumps(form, sort_keys=True).encode()).hexdigest()


# ------------------------------------------------------------------- the manifest
def artifacts(run_dir: Path) -> list[Path]:
    """Every artifact of the run, in the order it was written (modification time, then name)."""
    files = [
        p
        for p in run_dir.rglob("*")
        if p.is_file()
        and p.name != RUN_MANIFEST
        and not p.name.endswith(".tmp")
        and "__pycache__" not in p.parts
        and TENSORBOARD_DIR not in p.parts
    ]
    return sorted(files, key=lambda p: (p.stat().st_mtime_ns, str(p)))


def build(run_dir: str | Path, progress: bool = False) -> dict:
    from tqdm import tqdm  # only long loops show progress

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise AvoidError(f"{run_dir}: run folder not found; pass a folder that 'avoid pipeline' (or a stage) wrote")
    files = artifacts(run_dir)
    hashes = raw_hashes(run_dir, files)
    entries = {}
    for p in tqdm(files, desc="manifest", unit="file", disable=not progress):
        entries[str(p.relative_to(run_dir))] = {
            "kind": _kind(p),
            "sha256": digest(p, run_dir, hashes),
            "bytes": p.stat().st_size,
        }
    return {
        "format": RUN_MANIFEST_FORMAT,
        "version": RUN_MANIFEST_VERSION,
        "volatile_keys": {k: list(v) for k, v in VOLATILE_KEYS.items()},
        "artifacts": dict(sorted(entries.items())),
    }


def run_digest(manifest: dict) -> str:
    """One sha256 for a whole run: over each artifact's name and canonical digest, sorted. Two
    runs that compare equal artifact by artifact have the same run digest."""
    lines = "".join(f"{name} {a['sha256']}\n" for name, a in sorted(manifest["artifacts"].items()))
    return hashlib.sha256(lines.encode()).hexdigest()


def write(run_dir: str | Path, progress: bool = False) -> tuple[Path, dict]:
    manifest = build(run_dir, progress)
    path = Path(run_dir) / RUN_MANIFEST
    write_json(path, manifest)
    return path, manifest


def read(path: str | Path) -> dict:
    path = Path(path)
    try:
        text = path.read_text()
        m = loads_json(text, path)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise AvoidError(
            f"{path}: not a readable run manifest ({failure_kind(e)}); write one with 'avoid manifest RUN'"
        ) from e
    return check_header(
        m, RUN_MANIFEST_FORMAT, RUN_MANIFEST_VERSION, path, "write it again with this avoid ('avoid manifest RUN')"
    )


def _load(source: str | Path) -> tuple[dict, Path | None]:
    """A manifest, built fresh from a run folder or read from a file, and the folder if any."""
    source = Path(source)
    if source.is_dir():
        return build(source), source
    return read(source), None


# ------------------------------------------------------------------- comparison
def first_inner_difference(a: Any, b: Any, where: str = "") -> str:
    """Where two canonical forms first differ: a key path, a list index or a byte offset."""
    if isinstance(a, (bytes, bytearray)) and isinstance(b, (bytes, bytearray)):
        n = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
        return f"byte {n}" + (f" (lengths {len(a)} and {len(b)})" if len(a) != len(b) else "")
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            if k not in a or k not in b:
                return f"{where}{k}: only in {'the second' if k not in a else 'the first'}"
            if a[k] != b[k]:
                return first_inner_difference(a[k], b[k], f"{where}{k}.")
    if isinstance(a, list) and isinstance(b, list):
        for i, (x, y) in enumerate(zip(a, b)):
            if x != y:
                return first_inner_difference(x, y, f"{where}[{i}].")
        if len(a) != len(b):
            return f"{where.rstrip('.')}: {len(a)} against {len(b)} items"
    return f"{where.rstrip('.') or 'value'}: {str(a)[:60]!r} against {str(b)[:60]!r}"


def compare(source_a: str | Path, source_b: str | Path) -> dict:
    """Compare two runs artifact by artifact. Returns {'same', 'compared', 'differences': [...]};
    the differences are in the order run A wrote its artifacts (when A is a folder)."""
    (ma, dir_a), (mb, dir_b) = _load(source_a), _load(source_b)
    aa, ab = ma["artifacts"], mb["artifacts"]
    order = [str(p.relative_to(dir_a)) for p in artifacts(dir_a)] if dir_a else sorted(aa)
    order += sorted(set(ab) - set(aa))
    cache: dict[Path, dict] = {}

    def hashes_of(d: Path) -> dict[str, str]:
        if d not in cache:
            cache[d] = raw_hashes(d, artifacts(d))
        return cache[d]

    diffs = []
    for name in order:
        if name not in ab:
            diffs.append({"artifact": name, "what": f"only in {source_a}"})
        elif name not in aa:
            diffs.append({"artifact": name, "what": f"only in {source_b}"})
        elif aa[name]["sha256"] != ab[name]["sha256"]:
            what = f"{aa[name]['kind']} digest differs"
            if dir_a and dir_b:
                ha, hb = hashes_of(dir_a), hashes_of(dir_b)
                try:
                    what += ": first at " + first_inner_difference(
                        canonical(dir_a / name, dir_a, ha), canonical(dir_b / name, dir_b, hb)
                    )
                except AvoidError as e:
                    what += f": {e}"
            diffs.append({"artifact": name, "what": what})
    return {"same": not diffs, "compared": len(set(aa) & set(ab)), "differences": diffs}


def check(run_dir: str | Path) -> dict:
    """Compare a run folder with the run-manifest.json it holds (a changed, lost or added file)."""
    run_dir = Path(run_dir)
    path = run_dir / RUN_MANIFEST
    if not path.is_file():
        raise AvoidError(f"{path}: missing; write it with 'avoid manifest {run_dir}'")
    stored, now = read(path)["artifacts"], build(run_dir)["artifacts"]
    diffs = [
        {
            "artifact": n,
            "what": "missing"
            if n not in now
            else "added"
            if n not in stored
            else f"{stored[n]['kind']} digest differs from the manifest",
        }
        for n in sorted(set(stored) | set(now))
        if stored.get(n, {}).get("sha256") != now.get(n, {}).get("sha256")
    ]
    return {"same": not diffs, "compared": len(set(stored) & set(now)), "differences": diffs}
