"""Checkpoints as policies over clips: one network (``NetworkPolicy``), an ensemble of them
(``EnsemblePolicy``, its file format), an exported file (``ExportedPolicy``), and ``load_policy``, which
picks by the file's suffix."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import torch

from avoidcli.errors import AvoidError
from avoidcli.formats.checkpoint import load_checkpoint, trained_with_privileged_flow, weights_digest
from avoidcli.formats.header import read_json
from avoidcli.learn.hardware import keep_freed_buffers, torch_threads
from avoidcli.learn.models import EXPORTED_SUFFIXES, POLICY_FORMAT, POLICY_VERSION, model_from_checkpoint, normalise
from avoidcli.util.fileio import sha256_file, write_json


class CpuCopy:
    """A policy file's copy for a worker process (the simulator's ``worker_copy``, sim/policy.py):
    picklable, and when called in the worker, the policy on the CPU on one thread."""

    def __init__(self, path: str):
        self.path = path

    def __call__(self):
        torch.set_num_threads(1)  # the share's processes split the cores between them (the process is the worker's)
        keep_freed_buffers()  # each decision's activations reuse the last one's pages
        return load_policy(self.path, device="cpu")


class FilePolicy:
    """What the simulator's policy interface asks beyond ``act`` (sim/policy.py), for a policy read
    from a file: a worker's copy from that file where it runs on the CPU, and torch's threads."""

    path: str

    def worker_copy(self) -> CpuCopy | None:
        on_cpu = str(getattr(self, "device", "cpu")).startswith("cpu")
        return CpuCopy(self.path) if self.path and on_cpu else None

    def using_threads(self, n: int):
        return torch_threads(n)


class NetworkPolicy(FilePolicy):
    """A checkpoint as a policy over clips: everything it needs comes from the checkpoint.

    ``act(clips)`` takes uint8 clips (B, T, H, W), assembled by ``clips.ClipBuffer`` exactly
    as in training, and returns the argmax command of each (B,).
    """

    def __init__(self, checkpoint_path, device: str = "cpu"):
        # Nothing process-wide is set here (torch's threads, malloc): a library user keeps their
        # settings; avoid's stages choose theirs (hardware.torch_threads, keep_freed_buffers).
        self.path = str(checkpoint_path)
        ck = load_checkpoint(checkpoint_path)
        self.device = torch.device(device)
        # Channels-last 3D: oneDNN's fastest convolution layout on CPU, about 1.8x at the
        # batch sizes of lockstep evaluation and the same at batch 1 (benchmarks/bench_eval.py).
        model = model_from_checkpoint(ck)
        self.memory_format = model.memory_format
        self.model = model.to(self.device, memory_format=self.memory_format)
        data = ck["data"]
        self.clip_length = int(data["clip_length"])
        self.image_size = tuple(int(v) for v in data["image_size"])
        self.mean, self.std = float(data["norm_mean"]), float(data["norm_std"])
        # whether the network also reads the drone's heading (model.heading_input); callers pass it always
        self.heading_input = bool(getattr(model, "heading_input", False))
        # trained on frames with the privileged flow beside them (sim.privileged_flow): it must fly with it
        self.privileged_flow = trained_with_privileged_flow(ck)
        self.checkpoint = ck
        # what identifies the network that flies (not the file's bytes, which also hold metrics and paths)
        self.weights_sha256 = ck.get("weights_sha256") or weights_digest(ck["model_state"])

    @torch.inference_mode()
    def logits(self, clips: np.ndarray, heading_rad: np.ndarray | None = None) -> torch.Tensor:
        x = normalise(torch.from_numpy(np.ascontiguousarray(clips)).to(self.device), self.mean, self.std)
        if self.memory_format is torch.channels_last_3d:
            x = x.contiguous(memory_format=torch.channels_last_3d)
        if not self.heading_input:
            return self.model(x)
        if heading_rad is None:
            raise AvoidError(
                f"{self.path}: this network reads the drone's heading (model.heading_input); "
                "this caller gives clips alone"
            )
        return self.model(x, torch.as_tensor(np.asarray(heading_rad, np.float32), device=self.device))

    def act(self, clips: np.ndarray, heading_rad: np.ndarray | None = None) -> np.ndarray:
        """The command (B,) for uint8 clips (B, T, H, W), and each clip's heading (B,) radians where
        the network reads it (callers pass it always; a network without the input ignores it)."""
        return self.logits(clips, heading_rad).argmax(dim=1).cpu().numpy().astype(np.int64)


ENSEMBLE_FORMAT = "avoid.ensemble"


ENSEMBLE_VERSION = 1


class EnsemblePolicy(FilePolicy):
    """Several checkpoints flying as one: each tick every member scores the clip, the softmax
    probabilities are averaged, and the command is their argmax (a vote weighted by confidence).

    Ensemble file, format ``avoid.ensemble`` version 1 (JSON, written by ``write_ensemble``)::

        {"format": "avoid.ensemble", "version": 1,
         "members": [{"path": "a.pt", "sha256": "..."}, ...]}   # paths relative to the file

    Every member must see the same clips (clip length and image size); each member's bytes are
    checked against the sha256 listed."""

    def __init__(self, ensemble_path, device: str = "cpu"):
        path = Path(ensemble_path)
        self.members = [NetworkPolicy(ck, device) for ck in ensemble_members(path)]
        first = self.members[0]
        for i, m in enumerate(self.members[1:], 1):
            if (m.clip_length, m.image_size) != (first.clip_length, first.image_size):
                raise AvoidError(
                    f"{path}: members[{i}] sees clips of {m.clip_length} x {m.image_size}, members[0] "
                    f"{first.clip_length} x {first.image_size}; an ensemble's members must see the same clips"
                )
        self.path, self.clip_length, self.image_size = str(path), first.clip_length, first.image_size
        self.device = first.device  # where its members run (eval shares CPU ensembles out to workers)
        self.checkpoint = {
            "step": [m.checkpoint["step"] for m in self.members],
            "members": [m.path for m in self.members],
        }
        # the vote is its members' weights, in order
        self.weights_sha256 = hashlib.sha256("".join(m.weights_sha256 for m in self.members).encode()).hexdigest()

    @torch.inference_mode()
    def act(self, clips: np.ndarray, heading_rad: np.ndarray | None = None) -> np.ndarray:
        probs = None
        for m in self.members:
            p = torch.softmax(m.logits(clips, heading_rad).float(), dim=1)
            probs = p if probs is None else probs + p
        return probs.argmax(dim=1).cpu().numpy().astype(np.int64)

    @torch.inference_mode()
    def disagreement(self, clips: np.ndarray, heading_rad: np.ndarray | None = None) -> np.ndarray:
        """How far the members disagree on each clip (B,): the largest, over the three commands, of
        the standard deviation of their softmax probabilities (0: all alike; two members sure of
        different commands: 0.5). EnsembleDAgger's gate (record.gate_std) reads it."""
        probs = torch.stack([torch.softmax(m.logits(clips, heading_rad).float(), dim=1) for m in self.members])
        return probs.std(dim=0, unbiased=False).amax(dim=1).cpu().numpy()


def policy_files(path: str) -> list[str]:
    """The files a policy reads: the file itself and, for an ensemble (``.json``), its members."""
    return [path, *map(str, ensemble_members(path))] if str(path).endswith(".json") else [path]


def ensemble_members(ensemble_path) -> list[Path]:
    """The member checkpoints an ensemble file lists, each checked against its sha256."""
    path = Path(ensemble_path)
    spec = read_json(path, ENSEMBLE_FORMAT, ENSEMBLE_VERSION, "write it again with 'avoid ensemble'")
    members = spec.get("members")
    if not isinstance(members, list) or len(members) < 2:
        raise AvoidError(f"{path}: field 'members' must list at least two checkpoints; write it with 'avoid ensemble'")
    paths = []
    for i, m in enumerate(members):
        ck = path.parent / m["path"]
        if not ck.is_file() or sha256_file(ck) != m.get("sha256"):
            raise AvoidError(
                f"{path}: members[{i}] ({ck}) is missing or not the file listed (sha256); "
                "write the ensemble again with 'avoid ensemble'"
            )
        paths.append(ck)
    return paths


def write_ensemble(members: list, out) -> dict:
    """An ensemble file listing ``members`` (checkpoint paths) relative to ``out``'s folder."""
    out = Path(out)
    spec = {
        "format": ENSEMBLE_FORMAT,
        "version": ENSEMBLE_VERSION,
        "members": [
            {"path": os.path.relpath(Path(m).resolve(), out.parent.resolve()), "sha256": sha256_file(m)}
            for m in members
        ],
    }
    write_json(out, spec)
    return spec


class ExportedPolicy(FilePolicy):
    """A policy file of ``avoid export-policy`` (ONNX through onnxruntime, or TorchScript), flown as a checkpoint
    is: its metadata (format ``avoid.policy`` v1, avoidcli/learn/export.py) gives the clip it needs."""

    heading_input = False

    def __init__(self, path, device: str = "cpu", threads: int | None = None):
        self.path = str(path)
        fix = "export it again with 'avoid export-policy'"
        try:
            if self.path.endswith(".onnx"):
                import onnxruntime as ort  # the optional extra avoid[onnx]: only ONNX flights need it

                opts = ort.SessionOptions()
                opts.intra_op_num_threads = threads or torch.get_num_threads()
                self.session = ort.InferenceSession(self.path, opts, providers=["CPUExecutionProvider"])
                raw = self.session.get_modelmeta().custom_metadata_map.get(POLICY_FORMAT)
            else:
                extra = {"avoid.policy.json": ""}
                self.module = torch.jit.load(self.path, map_location=device, _extra_files=extra)
                self.device = torch.device(device)
                raw = extra["avoid.policy.json"] or None
        except ImportError as e:
            raise AvoidError(
                f"{path}: flying an ONNX policy needs onnxruntime ({e}); pip install 'avoidcli[onnx]'"
            ) from e
        except Exception as e:  # a file the runtime cannot read: name it
            raise AvoidError(f"{path}: not a readable policy file ({type(e).__name__}); {fix}") from e
        if not raw:
            raise AvoidError(f"{path}: no avoid.policy metadata; {fix}")
        meta = json.loads(raw)
        if meta.get("format") != POLICY_FORMAT or meta.get("version") != POLICY_VERSION:
            raise AvoidError(
                f"{path}: metadata is {meta.get('format')} v{meta.get('version')}, this avoid reads "
                f"{POLICY_FORMAT} v{POLICY_VERSION}; {fix}"
            )
        self.meta = meta
        self.clip_length, self.image_size = int(meta["clip_length"]), tuple(int(v) for v in meta["image_size"])
        self.checkpoint = {"step": meta["checkpoint"]["step"], "exported_from": meta["checkpoint"]["sha256"]}
        self.weights_sha256 = meta["checkpoint"]["weights_sha256"]

    def logits(self, clips: np.ndarray, heading_rad: np.ndarray | None = None) -> np.ndarray:
        clips = np.ascontiguousarray(clips, dtype=np.uint8)
        if hasattr(self, "session"):
            return self.session.run(None, {"clips": clips})[0]
        with torch.inference_mode():
            return self.module(torch.from_numpy(clips).to(self.device)).float().cpu().numpy()

    def act(self, clips: np.ndarray, heading_rad: np.ndarray | None = None) -> np.ndarray:
        return self.logits(clips).argmax(axis=1).astype(np.int64)


def load_policy(path, device: str = "cpu", threads: int | None = None):
    """A checkpoint (``.pt``) as a ``NetworkPolicy``, an ensemble file (``.json``) as an ``EnsemblePolicy``, or an
    exported policy (``.onnx``, ``.ts``) as an ``ExportedPolicy`` (``threads``: its own session's threads;
    a torch network runs on the process's torch threads, which its caller sets)."""
    if str(path).endswith(EXPORTED_SUFFIXES):
        return ExportedPolicy(path, device, threads)
    return EnsemblePolicy(path, device) if str(path).endswith(".json") else NetworkPolicy(path, device)
