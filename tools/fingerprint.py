"""The behaviour fingerprint: what tells ``docs-check`` that a commit changed what a run would give.

A generated block is current while the code still reproduces its run. Reading that off the source
(any commit touching the result code) marks a block stale after a comment or a refactor; so the
project keeps instead a fingerprint of what the code *does*, measured on small runs that take every
path the blocks' runs take, and committed in ``tools/fingerprint.json``:

- ``pipeline``: the run digest (``avoid manifest``'s canonical digest of every artifact) of the tiny
  pipeline, ``configs/tiny.yaml`` (gen-world, record, preprocess, train, eval, noise injection, a
  DAgger round, with the built-in defaults wherever the tiny config sets nothing);
- ``behaviour``: the same run's behaviour alone, what was flown, learnt and scored: its worlds, its
  episodes, its clips' frames and index, each network's weights (not the resolved config a
  checkpoint carries), its training curves, its eval flights and trajectories, the baselines'
  flights (``BEHAVIOUR``). A new config field at a default that changes nothing changes the
  ``pipeline`` part (every resolved config and checkpoint writes it) but not this one, so
  ``docs-check`` reads ``behaviour``, and ``make repro`` both;
- ``sim``: the sha256 of the flights (``results.jsonl``) of that pipeline's final network and both
  baselines on its test worlds under the simulator settings of every family of ``suites/*.yaml``
  that sets some (sensor noise, blur, dropped frames, latency, speed): the realism families' paths;
- ``dynamics``: the sha256 of what ``avoid dynamics`` measures of the quadrotor flown alone (its
  response.json without the commit that wrote it): docs/dynamics.md's block reads this part, so a
  refactor of the quadrotor that leaves its response as it was leaves the block current.

Training's bits depend on the CPU's kernels (AVX2, AVX-512, AMX), so each part is kept per kind of
processor (``kind()``: ATen's and oneDNN's instruction sets and the CPU's family and model). ``make repro`` measures the
fingerprint (into runs/fingerprint) and fails where this kind's stored one differs: a commit that
changes behaviour must say so, with ``make fingerprint``, which stores the new one and drops the
other kinds' (unknown under the new behaviour until measured there). ``docs-check`` then marks
exactly the blocks whose run predates a commit that changed a part they depend on.

``history`` keeps the fingerprints measured at older commits (``make fingerprint-at COMMIT=...``
measures one in a worktree of that commit): a block whose run commit is there, on this kind, with
the parts it depends on equal to the ones stored now, reproduces with today's code.

File format ``avoid.fingerprint`` v1 (JSON)::

    {"format": "avoid.fingerprint", "version": 1,
     "kinds": {KIND: {"pipeline": sha256, "behaviour": sha256, "sim": sha256, "dynamics": sha256,
                      "commit": sha, "machine": words}},
     "history": {COMMIT: {KIND: {"pipeline": sha256, "behaviour": sha256, "sim": sha256, ...}}}}

(an entry measured before a part came lacks it; a block that reads that part then has no fingerprint
to vouch for its run and docs-check falls back to the source rule).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import yaml

from avoidcli.errors import AvoidError
from avoidcli.experiments import manifest
from avoidcli.formats.header import read_json
from avoidcli.util.fileio import write_json

FINGERPRINT = Path("tools/fingerprint.json")
FORMAT, VERSION = "avoid.fingerprint", 1
PARTS = ("pipeline", "behaviour", "sim", "dynamics")
# the tiny run's artifacts that are its behaviour (names relative to the run's folder); a checkpoint
# counts by its weights, the baselines' files by their flights whatever their names' hashes
BEHAVIOUR = (
    "worlds/*.yaml",
    "*/demos/episode_*.npz",
    "*/clips/frames.npy",
    "*/clips/index.npz",
    "*/train/checkpoint.pt",
    "*/train/metrics.jsonl",
    "*/eval/results.jsonl",
    "*/eval/trajectories.npz",
    "baselines/*.json",
)
ROOT = Path("runs/fingerprint")
TINY = "configs/tiny.yaml"


def kind() -> str:
    """This processor's kind for training's bits: the kernels ATen and oneDNN use, and the CPU by
    number ('AVX2/Intel AVX2/AuthenticAMD family 25 model 1'). The number is there because oneDNN
    also sizes its blocking by the caches: two processors with one instruction set are one kind only
    once both have been measured equal (each stores its own; docs-check compares any kind shared)."""
    from avoidcli.learn.hardware import cpu_identity, kernel_key  # torch: only where a fingerprint is measured

    k = kernel_key("cpu")
    return f"{k['cpu_capability']}/{k['onednn_isa']}/{cpu_identity()['id']}"


def family_sims(suite_files: list[Path]) -> dict[str, dict]:
    """Every suite family's simulator settings, by family name (those that set some), in file order."""
    out = {}
    for f in suite_files:
        for fam in yaml.safe_load(f.read_text()).get("families", []):
            if fam.get("sim"):
                out[fam["name"]] = fam["sim"]
    return out


def set_args(prefix: str, values: dict) -> list[str]:
    """A nested mapping as ``--set a.b=v`` arguments (lists and numbers as YAML writes them)."""
    out = []
    for k, v in values.items():
        if isinstance(v, dict):
            out += set_args(f"{prefix}{k}.", v)
        else:
            out += ["--set", f"{prefix}{k}={json.dumps(v) if not isinstance(v, str) else v}"]
    return out


def _avoid(cwd: Path, *args: str) -> None:
    """An ``avoid`` command of the checkout at ``cwd`` (its own code: PYTHONPATH is that checkout)."""
    env = {**os.environ, "PYTHONPATH": str(cwd)}
    r = subprocess.run([sys.executable, "-m", "avoidcli.cli", *args], cwd=cwd, capture_output=True, text=True, env=env)
    if r.returncode != 0:
        tail = (r.stdout + r.stderr).strip().splitlines()[-3:]
        raise AvoidError(f"fingerprint: 'avoid {' '.join(args[:3])} ...' failed in {cwd}: {' | '.join(tail)}")


def measure(
    checkout: Path = Path("."), root: Path = ROOT, sims: dict[str, dict] | None = None, older: bool = False
) -> dict:
    """The fingerprint's parts, measured by the code of ``checkout`` (through its command line, so a
    worktree of an older commit measures its own behaviour) into ``root`` (under the checkout).
    ``older``: the code of an older commit, which may not know every family's settings; its sim part
    is then left out (unknown), where today's code failing on them is an error."""
    checkout = checkout.resolve()
    root = (checkout / root).resolve()
    sims = family_sims(sorted(Path("suites").glob("*.yaml"))) if sims is None else sims
    run = root / "pipeline"
    _avoid(checkout, "pipeline", "--config", TINY, "--set", f"run_dir={run}", "--no-progress")
    built = manifest.build(run)
    digest, behaviour = manifest.run_digest(built), behaviour_digest(run, built)
    final = run / "dagger1" / "train" / "checkpoint.pt"
    flights = hashlib.sha256()
    for name, sim in sims.items():
        out = root / "sim" / name
        where = ["--checkpoint", str(final), "--worlds", str(run / "worlds"), "--no-canonical", "--out", str(out)]
        base = ["--config", TINY, "--set", f"run_dir={root / 'no-run'}", "--no-progress"]
        try:
            _avoid(checkout, "eval", *where, *base, *set_args("sim.", sim))
        except AvoidError:
            if not older:
                raise
            # an older commit that cannot fly every family: its sim part is unknown
            return {"pipeline": digest, "behaviour": behaviour}
        flights.update(name.encode() + b"\0" + (out / "results.jsonl").read_bytes() + b"\0")
    measured = {"pipeline": digest, "behaviour": behaviour, "sim": flights.hexdigest()}
    try:
        _avoid(checkout, "dynamics", "--out", str(root / "dynamics"))
    except AvoidError:
        if not older:
            raise
        return measured  # an older commit without the quadrotor: its dynamics part is unknown
    return {**measured, "dynamics": response_digest(root / "dynamics" / "response.json")}


def response_digest(path: Path) -> str:
    """One sha256 over what ``avoid dynamics`` measured (response.json without the commit and machine
    that wrote it: the same response from other code, or on another processor, is the same result)."""
    measured = {k: v for k, v in json.loads(path.read_text()).items() if k not in ("code", "machine")}
    return hashlib.sha256(json.dumps(measured, sort_keys=True).encode()).hexdigest()


def _arrays_digest(path: Path, skip: tuple[str, ...] = ()) -> str:
    import numpy as np

    h = hashlib.sha256()
    with np.load(path, allow_pickle=False) as z:
        for key in sorted(set(z.files) - set(skip)):
            a = z[key]
            h.update(f"{key} {a.dtype.str} {a.shape}\n".encode() + np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def behaviour_digest(run: Path, built: dict) -> str:
    """One sha256 over the run's ``BEHAVIOUR`` artifacts: each by its canonical digest (avoid
    manifest's), a checkpoint by its weights, the baselines' files by their flights, sorted."""
    import fnmatch

    import torch

    from avoidcli.formats.checkpoint import weights_digest

    entries = []
    for name, art in built["artifacts"].items():
        if not any(fnmatch.fnmatch(name, p) for p in BEHAVIOUR):
            continue
        if name.endswith(".pt"):
            ck = torch.load(run / name, map_location="cpu", weights_only=False)
            entries.append(f"{name} {weights_digest(ck['model_state'])}")
        elif name.startswith("baselines/"):  # its flights; the key it was cached under echoes the config
            flown = {k: v for k, v in json.loads((run / name).read_text()).items() if k not in ("key", "code_sha256")}
            entries.append(f"baselines {hashlib.sha256(json.dumps(flown, sort_keys=True).encode()).hexdigest()}")
        elif name.endswith(".npz") and "/demos/" in name:  # its arrays; its meta names the spec's hash
            entries.append(f"{name} {_arrays_digest(run / name, skip=('meta',))}")
        else:
            entries.append(f"{name} {art['sha256']}")
    if not entries:
        raise AvoidError(f"{run}: none of its artifacts is behaviour (BEHAVIOUR); did the tiny pipeline run?")
    return hashlib.sha256("\n".join(sorted(entries)).encode()).hexdigest()


def load(path: Path = FINGERPRINT) -> dict:
    if not path.is_file():
        return {"format": FORMAT, "version": VERSION, "kinds": {}, "history": {}}
    return read_json(path, FORMAT, VERSION, "write it again with 'make fingerprint'")


def differs(a: dict | None, b: dict | None, parts=PARTS) -> list[str]:
    """The parts both fingerprints hold and that differ (a part only one holds says nothing)."""
    if not a or not b:
        return []
    return [p for p in parts if p in a and p in b and a[p] != b[p]]


def check(measured: dict, here: str, stored: dict) -> str | None:
    """Why the measured fingerprint does not match the stored one of this kind, or None."""
    known = stored["kinds"].get(here)
    if known is None:
        return None
    changed = differs(known, measured)
    if not changed:
        return None
    return (
        f"{FINGERPRINT}: the {' and '.join(changed)} fingerprint of {here} changed (stored at "
        f"{known.get('commit', '?')[:7]}): this tree changes what runs give; run 'make fingerprint' and "
        "commit tools/fingerprint.json (docs-check then marks the blocks whose runs predate it)"
    )


def updated(stored: dict, here: str, measured: dict, commit: str, machine: str) -> tuple[dict, list[str]]:
    """The file with this kind's fingerprint ``measured``; the kinds dropped (a changed part makes
    every other kind's unknown)."""
    new = json.loads(json.dumps(stored))
    changed = differs(stored["kinds"].get(here), measured)
    dropped = sorted(k for k in new["kinds"] if k != here) if changed else []
    for k in dropped:
        del new["kinds"][k]
    new["kinds"][here] = {**measured, "commit": commit, "machine": machine}
    return new, dropped


def write(new: dict, path: Path = FINGERPRINT) -> None:
    write_json(path, new)


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], capture_output=True, text=True, check=True).stdout.strip()


def measure_at(commit: str, root: Path = ROOT) -> tuple[str, dict]:
    """The fingerprint the code of ``commit`` gives here: measured in a worktree of that commit under
    ``root``, with today's suite families (their settings are the input, the commit's code the subject)."""
    full = _git("rev-parse", "--verify", f"{commit}^{{commit}}")
    tree = (root / f"at-{full[:12]}").resolve()
    if tree.exists():
        subprocess.run(["git", "worktree", "remove", "--force", str(tree)], capture_output=True)
    _git("worktree", "add", "--detach", "--force", str(tree), full)
    try:
        sims = family_sims(sorted(Path("suites").glob("*.yaml")))
        return full, measure(tree, Path("runs/fingerprint"), sims, older=True)
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(tree)], capture_output=True)
