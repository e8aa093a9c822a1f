"""Shipped checkpoints (``avoid ship``): a trained checkpoint (avoidcli/formats/checkpoint.py) without its
optimiser state, with its weights digest and ``shipped_from`` (the source's path and sha256), listed in its
folder's training manifest (``models/manifest.json``, format avoid.train), which loading it checks."""

from __future__ import annotations

from pathlib import Path

import torch

from avoidcli.errors import AvoidError
from avoidcli.formats.checkpoint import (
    TRAIN_MANIFEST,
    TRAIN_MANIFEST_FORMAT,
    TRAIN_MANIFEST_VERSION,
    trained_with_privileged_flow,
    weights_digest,
)
from avoidcli.util.fileio import loads_json, sha256_file, torch_bytes, write_bytes, write_json


def ship_checkpoint(src: Path, dst: Path) -> str:
    """The checkpoint without its optimiser state (a third of the size; eval never needs it)."""
    src_sha = sha256_file(src)
    if dst.is_file():  # rewrite only what changed
        old = torch.load(dst, map_location="cpu", weights_only=False)
        if isinstance(old, dict) and old.get("shipped_from", {}).get("sha256") == src_sha:
            write_shipped_manifest(dst)
            return sha256_file(dst)
    ck = torch.load(src, map_location="cpu", weights_only=False)
    if trained_with_privileged_flow(ck):
        raise AvoidError(
            f"{src}: trained with sim.privileged_flow, the simulator's own motion beside each frame: a "
            "diagnostic's bound, never a network to ship; ship one trained on the camera alone"
        )
    ck.pop("optimizer_state", None)
    ck["shipped_from"] = {"path": str(src), "sha256": src_sha}
    # no training manifest travels with it: the embedded digest is what verifies it on load
    ck["weights_sha256"] = weights_digest(ck["model_state"])
    dst.parent.mkdir(parents=True, exist_ok=True)
    write_bytes(dst, torch_bytes(ck))
    write_shipped_manifest(dst)
    return sha256_file(dst)


def write_shipped_manifest(dst: Path) -> None:
    """The training manifest's format beside a shipped checkpoint, listing it (merged with
    what the folder already lists), so that loading it checks its bytes as for a trained one."""
    path = dst.parent / TRAIN_MANIFEST
    files = {}
    if path.is_file():
        old = loads_json(path.read_text(), path)
        if old.get("format") == TRAIN_MANIFEST_FORMAT:
            files = old.get("files", {})
    files[dst.name] = sha256_file(dst)
    write_json(
        path, {"format": TRAIN_MANIFEST_FORMAT, "version": TRAIN_MANIFEST_VERSION, "files": dict(sorted(files.items()))}
    )
