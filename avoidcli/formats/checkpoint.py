"""Checkpoints (avoid.checkpoint) and the training manifest (avoid.train): formats, weight digest, and
the checked loader."""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np
import torch

from avoidcli.errors import AvoidError
from avoidcli.formats.header import check_header
from avoidcli.util.fileio import failure_kind, loads_json, read_text, sha256_file

# --------------------------------------------------------------------- checkpoints
CHECKPOINT_FORMAT = "avoid.checkpoint"


CHECKPOINT_VERSION = 1


TRAIN_MANIFEST, TRAIN_MANIFEST_FORMAT, TRAIN_MANIFEST_VERSION = "manifest.json", "avoid.train", 1


def _check_train_manifest(path) -> bool:
    """A checkpoint beside the manifest its training wrote must be the file it lists; True
    when it was checked against one."""

    manifest = path.parent / TRAIN_MANIFEST
    if not manifest.is_file():
        return False
    try:
        text = read_text(manifest, "training manifest")
        m = loads_json(text, manifest)
    except ValueError as e:
        raise AvoidError(f"{manifest}: not valid JSON ({e}); train again to rewrite it") from e
    if not isinstance(m, dict) or m.get("format") != TRAIN_MANIFEST_FORMAT:
        return False  # another stage's manifest: not ours to check
    check_header(m, TRAIN_MANIFEST_FORMAT, TRAIN_MANIFEST_VERSION, manifest, "train again with this avoid")
    want = (m.get("files") or {}).get(path.name)
    if want and sha256_file(path) != want:
        raise AvoidError(
            f"{path}: does not match {manifest} (sha256): the checkpoint was swapped or changed after "
            "training; use the file that run wrote, or train again"
        )
    return bool(want)


def trained_with_privileged_flow(ck: dict) -> bool:
    """Whether the checkpoint's network was trained with the privileged flow beside its frames
    (sim.privileged_flow): a diagnostic's network, that flies only with it and never ships."""
    return bool(ck.get("config", {}).get("sim", {}).get("privileged_flow", False))


def weights_digest(model_state: dict) -> str:
    """SHA-256 over a state dict's tensors: equal digests, equal weights."""

    h = hashlib.sha256()
    for k in sorted(model_state):
        h.update(k.encode())
        h.update(model_state[k].detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


_UNVERIFIED_NOTED: set[str] = set()


def load_checkpoint(path, map_location="cpu") -> dict:
    """A checkpoint written by ``avoid train`` (format in avoidcli/formats/checkpoint.py), checked.

    Beside its training manifest, the file must be the one the manifest lists; elsewhere its
    weights must match the digest embedded in it (``weights_sha256``). A checkpoint with
    neither (written before the digest existed) loads with a one-line note on stderr that it
    is unverified."""

    path = Path(path)
    if not path.is_file():
        raise AvoidError(f"{path}: checkpoint not found; train one with 'avoid train' or pass --checkpoint PATH")
    verified = _check_train_manifest(path)
    try:
        ck = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as e:  # torch.load raises many kinds: name the kind, keep the cause for --debug
        raise AvoidError(f"{path}: not a readable checkpoint: {failure_kind(e)}; train again with 'avoid train'") from e
    check_header(ck, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, path, "train again with 'avoid train'")
    if not verified:
        if "weights_sha256" in ck:
            if not isinstance(ck.get("model_state"), dict) or weights_digest(ck["model_state"]) != ck["weights_sha256"]:
                raise AvoidError(
                    f"{path}: its weights do not match the digest stored in it (weights_sha256): the file "
                    "was changed after training; use the file that run wrote, or train again"
                )
        elif str(path.resolve()) not in _UNVERIFIED_NOTED:
            _UNVERIFIED_NOTED.add(str(path.resolve()))
            print(
                f"note: {path}: unverified: no training manifest beside it and no weight digest in it (written "
                "before avoid stored one); its weights are used as they are",
                file=sys.stderr,
            )
    return ck


def check_compatible(ck: dict, data_info: dict, path: Path) -> None:
    d = ck["data"]
    for key, fix in (("clip_length", "preprocess.clip_length"), ("image_size", "preprocess.image_size")):
        if list(np.atleast_1d(d[key])) != list(np.atleast_1d(data_info[key])):
            raise AvoidError(
                f"{path}: checkpoint has {key} {d[key]} but the clips have {data_info[key]}; "
                f"preprocess with {fix}={d[key]} or train a new checkpoint"
            )
