"""The paper's 3D-CNN, the model families it is compared with, and the policy that flies a checkpoint.

``Paper3DCNN`` follows Park & Oh: four 3x3x3 convolutions, two 2x2x2 max-pools, one
fully connected hidden layer and a softmax over the three commands (0 left, 1 right,
2 straight), initialised from a truncated normal. The paper does not give the widths,
the input size or where the pools sit; ours (``ModelConfig``) are chosen for a 2-core
CPU: each pool follows a convolution early (conv-pool-conv-pool-conv-conv), which keeps
the full-resolution work to one thin layer, and the default input is 8 frames of 32x32.

``model.kind`` picks the family (``MODEL_KINDS``): ``cnn3d`` (the paper's, the default),
``mlp_frame`` and ``cnn2d_frame`` (the last frame only), ``cnn2d_stack`` (the T frames as
channels) and ``cnn_gru`` (a 2D-CNN per frame, then a GRU); docs/RESULTS.md compares them.

Input: uint8 clips (B, T, H, W) are normalised by the training split's mean and standard
deviation (kept in the checkpoint) into float (B, 1, T, H, W).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import inspect
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from avoidcli.config import ModelConfig, from_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.checkpoint import load_checkpoint, weights_digest
from avoidcli.formats.header import read_json
from avoidcli.util.fileio import sha256_file, write_json


class Conv3d(nn.Conv3d):
    """``nn.Conv3d`` (the same parameters, the same state_dict) whose forward pass on one clip runs
    oneDNN's kernel as every larger batch does. For an fp32 batch of one with 3x3x3 kernels PyTorch
    picks its reference im2col convolution instead (``ConvParams::use_mkldnn``): a single-clip
    decision, as `avoid fly` and DAgger's recording take them, then cost 1.5 ms against 0.7 ms
    (benchmarks/probe_forward.py). The sums agree with the reference path to ~1e-7, the same as
    between two batch sizes of oneDNN's."""

    fp32_under_autocast = False  # train.first_conv_fp32 sets it on the first convolution

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.fp32_under_autocast and torch.is_autocast_enabled(x.device.type):
            with torch.autocast(x.device.type, enabled=False):
                return super().forward(x.float())
        if (
            x.shape[0] == 1
            and x.device.type == "cpu"
            and x.dtype == torch.float32
            and not torch.is_grad_enabled()
            and not torch.is_autocast_enabled("cpu")
            and self.padding_mode == "zeros"
            and torch.backends.mkldnn.is_available()
        ):
            return torch.mkldnn_convolution(
                x, self.weight, self.bias, self.padding, self.stride, self.dilation, self.groups
            )
        return super().forward(x)


class Paper3DCNN(nn.Module):
    """With ``depth_bins`` > 0 an auxiliary linear head reads the hidden layer and predicts the
    depth scan of the clip's last frame (log metres per bin; train.depth_weight): the features
    the commands are read from must then carry the geometry, not only the shades. Flying uses
    the commands alone; ``forward(x, with_depth=True)`` also returns the prediction.

    With ``cfg.heading_input`` the hidden layer also reads the drone's heading (radians, one
    number per clip, that of its last frame) beside the flattened features: ``forward(x, heading)``."""

    def __init__(
        self, cfg: ModelConfig, clip_length: int, image_size: tuple[int, int], n_classes: int = 3, depth_bins: int = 0
    ):
        super().__init__()
        if clip_length < 4 or image_size[0] < 4 or image_size[1] < 4:
            raise AvoidError(
                f"model: two 2x2x2 pools need clips of >= 4 frames of >= 4x4 pixels, got "
                f"{clip_length} x {image_size}; raise preprocess.clip_length or image_size"
            )
        c1, c2, c3, c4 = cfg.channels
        # Each pool comes before its ReLU: max and ReLU commute, values and gradients alike (ties
        # included), so the network is the paper's conv-ReLU-pool, but the ReLU and its backward pass
        # touch an eighth of the activations (a tenth off a CPU training step; benchmarks/bench_train_step.py).
        self.features = nn.Sequential(
            Conv3d(1, c1, 3, padding=1),
            nn.MaxPool3d(2),
            nn.ReLU(inplace=True),
            Conv3d(c1, c2, 3, padding=1),
            nn.MaxPool3d(2),
            nn.ReLU(inplace=True),
            Conv3d(c2, c3, 3, padding=1),
            nn.ReLU(inplace=True),
            Conv3d(c3, c4, 3, padding=1),
            nn.ReLU(inplace=True),
        )
        t, h, w = clip_length // 4, image_size[0] // 4, image_size[1] // 4
        self.heading_input = cfg.heading_input
        self.head = nn.Sequential(
            nn.Flatten(),
            nn.Linear(c4 * t * h * w + int(cfg.heading_input), cfg.hidden),
            nn.ReLU(inplace=True),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.hidden, n_classes),
        )
        for m in self.modules():
            if isinstance(m, (nn.Conv3d, nn.Linear)):
                fan_in = m.weight[0].numel()
                std = cfg.init_std or math.sqrt(2.0 / fan_in)
                nn.init.trunc_normal_(m.weight, std=std, a=-2 * std, b=2 * std)
                nn.init.zeros_(m.bias)
        # made (and drawn) last, so that the rest draws the same weights from the same seed as without it
        self.depth_head = None
        if depth_bins:
            self.depth_head = nn.Linear(cfg.hidden, depth_bins)
            _init(self.depth_head, cfg)

    memory_format = torch.channels_last_3d  # its fastest layout on CPU (oneDNN)

    def forward(self, x: torch.Tensor, heading: torch.Tensor | None = None, with_depth: bool = False):
        """Logits (B, 3) for normalised clips (B, 1, T, H, W); softmax gives the command probabilities.
        ``heading`` (B,) radians, for a network with heading_input; ``with_depth``: (logits, predicted
        log-depth scan (B, depth_bins))."""
        flat = self.head[0](self.features(x))
        if self.heading_input:
            if heading is None:
                raise AvoidError("this network reads the drone's heading (model.heading_input): pass it with the clips")
            flat = torch.cat([flat, heading.to(flat.dtype).reshape(-1, 1)], dim=1)
        hidden = self.head[1:4](flat)  # linear, ReLU, dropout: the layer both heads read
        logits = self.head[4](hidden)
        return (logits, self.depth_head(hidden)) if with_depth else logits


# --------------------------------------------------------------------- the other families
# For the comparison the journal version of the paper made (docs/RESULTS.md): the same input
# (B, 1, T, H, W), the same widths (ModelConfig.channels, hidden), the same initialisation and
# head; only how time is seen differs. Selected by model.kind.
def _init(module: nn.Module, cfg: ModelConfig) -> None:
    for m in module.modules():
        if isinstance(m, (nn.Conv2d, nn.Conv3d, nn.Linear)):
            std = cfg.init_std or math.sqrt(2.0 / m.weight[0].numel())
            nn.init.trunc_normal_(m.weight, std=std, a=-2 * std, b=2 * std)
            nn.init.zeros_(m.bias)


def _features_2d(in_channels: int, channels) -> nn.Sequential:
    """The 3D-CNN's pattern in 2D: conv-pool-conv-pool-conv-conv, 3x3 kernels, 2x2 pools."""
    c1, c2, c3, c4 = channels
    return nn.Sequential(
        nn.Conv2d(in_channels, c1, 3, padding=1),
        nn.MaxPool2d(2),
        nn.ReLU(inplace=True),  # pool first, as Paper3DCNN
        nn.Conv2d(c1, c2, 3, padding=1),
        nn.MaxPool2d(2),
        nn.ReLU(inplace=True),
        nn.Conv2d(c2, c3, 3, padding=1),
        nn.ReLU(inplace=True),
        nn.Conv2d(c3, c4, 3, padding=1),
        nn.ReLU(inplace=True),
        nn.Flatten(),
    )


def _head(n_in: int, cfg: ModelConfig, n_classes: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(n_in, cfg.hidden), nn.ReLU(inplace=True), nn.Dropout(cfg.dropout), nn.Linear(cfg.hidden, n_classes)
    )


class FrameMLP(nn.Module):
    """Fully connected on the last frame only: no convolution, no time."""

    memory_format = torch.contiguous_format

    def __init__(self, cfg: ModelConfig, clip_length: int, image_size: tuple[int, int], n_classes: int = 3):
        super().__init__()
        h, w = image_size
        self.body = nn.Sequential(nn.Flatten(), nn.Linear(h * w, cfg.hidden), nn.ReLU(inplace=True))
        self.head = _head(cfg.hidden, cfg, n_classes)
        _init(self, cfg)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.body(x[:, 0, -1]))


class Frame2DCNN(nn.Module):
    """A 2D-CNN on the last frame only (no time), or with ``stacked`` on all T frames as channels."""

    memory_format = torch.channels_last

    def __init__(
        self, cfg: ModelConfig, clip_length: int, image_size: tuple[int, int], n_classes: int = 3, stacked: bool = False
    ):
        super().__init__()
        self.stacked = stacked
        h, w = image_size[0] // 4, image_size[1] // 4
        self.features = _features_2d(clip_length if stacked else 1, cfg.channels)
        self.head = _head(cfg.channels[3] * h * w, cfg, n_classes)
        _init(self, cfg)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x[:, 0] if self.stacked else x[:, 0, -1:]  # (B, T, H, W) or (B, 1, H, W)
        return self.head(self.features(x.contiguous(memory_format=torch.channels_last)))


class FrameCNNGRU(nn.Module):
    """A 2D-CNN encodes each frame, a GRU runs over the T encodings, the head reads its last state."""

    memory_format = torch.channels_last

    def __init__(self, cfg: ModelConfig, clip_length: int, image_size: tuple[int, int], n_classes: int = 3):
        super().__init__()
        h, w = image_size[0] // 4, image_size[1] // 4
        self.encoder = nn.Sequential(
            _features_2d(1, cfg.channels), nn.Linear(cfg.channels[3] * h * w, cfg.hidden), nn.ReLU(inplace=True)
        )
        self.gru = nn.GRU(cfg.hidden, cfg.hidden, batch_first=True)
        self.head = _head(cfg.hidden, cfg, n_classes)
        _init(self, cfg)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, _, t, hh, ww = x.shape
        frames = x.reshape(b * t, 1, hh, ww).contiguous(memory_format=torch.channels_last)
        z = self.encoder(frames).reshape(b, t, -1)
        out, _ = self.gru(z)
        return self.head(out[:, -1])


MODEL_KINDS = {
    "cnn3d": Paper3DCNN,
    "mlp_frame": FrameMLP,
    "cnn2d_frame": Frame2DCNN,
    "cnn2d_stack": lambda cfg, t, size, n=3: Frame2DCNN(cfg, t, size, n, stacked=True),
    "cnn_gru": FrameCNNGRU,
}


@functools.lru_cache(maxsize=None)  # one import per kind and process (a file is executed once)
def custom_model_class(kind: str) -> type:
    """The ``torch.nn.Module`` subclass that ``model.kind`` names by import path: ``package.module:Class``
    (importable where avoid runs: installed, or on PYTHONPATH) or ``path/to/file.py:Class`` (relative to
    the working directory). The interface is in docs/custom-models.md."""
    where, name = kind.rsplit(":", 1)
    fix = (
        "name an importable module ('package.module:Class', on PYTHONPATH) or a file "
        "('path/to/file.py:Class', from the working directory)"
    )
    try:
        if where.endswith(".py"):
            path = Path(where)
            if not path.is_file():
                raise AvoidError(f"model.kind {kind!r}: no file {path}; {fix}")
            module_name = "avoid_user_model_" + hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:12]
            spec = importlib.util.spec_from_file_location(module_name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[module_name] = module  # as an import would: inspect and pickle find the class's module
            spec.loader.exec_module(module)
        else:
            module = importlib.import_module(where)
    except AvoidError:
        raise
    except Exception as e:  # the user's module failed to import: say which, and how
        raise AvoidError(f"model.kind {kind!r}: importing {where} failed ({type(e).__name__}: {e}); {fix}") from e
    cls = getattr(module, name, None)
    if not (isinstance(cls, type) and issubclass(cls, nn.Module)):
        raise AvoidError(
            f"model.kind {kind!r}: {where} has no torch.nn.Module subclass {name}; "
            "see docs/custom-models.md for the interface"
        )
    return cls


def model_source(kind: str) -> dict | None:
    """What a checkpoint records of a model named by import path: the kind, the file and its sha256."""
    if ":" not in kind:
        return None
    cls = custom_model_class(kind)
    try:
        file = Path(inspect.getfile(cls))
    except (TypeError, OSError):
        return {"kind": kind, "file": None, "sha256": None}
    return {"kind": kind, "file": str(file), "sha256": sha256_file(file)}


def build_model(
    cfg: ModelConfig, clip_length: int, image_size: tuple[int, int], n_classes: int = 3, depth_bins: int = 0
) -> nn.Module:
    """The model that ``cfg.kind`` names (default: the paper's 3D-CNN), with a depth head of
    ``depth_bins`` outputs where that is > 0 (the 3D-CNN only)."""
    if ":" in cfg.kind:  # a user's class, by import path
        if cfg.heading_input or depth_bins:
            raise AvoidError(
                f"model.kind {cfg.kind!r}: the heading input and the depth head are built on the "
                "3D-CNN only; set model.heading_input=false and train.depth_weight=0"
            )
        model = custom_model_class(cfg.kind)(cfg, clip_length, tuple(image_size), n_classes)
        if not hasattr(model, "memory_format"):  # the layout its input comes in; the built-ins choose theirs
            model.memory_format = torch.contiguous_format
        return model
    if cfg.kind != "cnn3d" and (image_size[0] < 4 or image_size[1] < 4):
        raise AvoidError(
            f"model: two 2x2 pools need images of >= 4x4 pixels, got {image_size}; raise preprocess.image_size"
        )
    if cfg.heading_input and cfg.kind != "cnn3d":
        raise AvoidError(
            f"model.heading_input: the heading input is built on the 3D-CNN only, model.kind is {cfg.kind!r}; "
            "set model.kind=cnn3d or model.heading_input=false"
        )
    if depth_bins:
        if cfg.kind != "cnn3d":
            raise AvoidError(
                f"train.depth_weight: the depth head is built on the 3D-CNN only, model.kind is {cfg.kind!r}; "
                "set model.kind=cnn3d or train.depth_weight=0"
            )
        return Paper3DCNN(cfg, clip_length, tuple(image_size), n_classes, depth_bins)
    return MODEL_KINDS[cfg.kind](cfg, clip_length, tuple(image_size), n_classes)


def normalise(clips_uint8: torch.Tensor, mean: float, std: float) -> torch.Tensor:
    """uint8 (B, T, H, W) -> float (B, 1, T, H, W), standardised with the training split's statistics."""
    return ((clips_uint8.float() - mean) / std).unsqueeze(1)


def model_from_checkpoint(ck: dict) -> nn.Module:
    """The checkpoint's network with its weights, in eval mode (a depth head, where trained, comes back too)."""
    mcfg = from_dict(ModelConfig, ck["model_config"], "checkpoint model_config")
    data = ck["data"]
    model = build_model(
        mcfg, data["clip_length"], tuple(data["image_size"]), len(data["class_names"]), int(data.get("depth_bins", 0))
    )
    model.load_state_dict(ck["model_state"])
    model.eval()
    return model


class NetworkPolicy:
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


# -------------------------------------------------------------------- ensembles
ENSEMBLE_FORMAT = "avoid.ensemble"
ENSEMBLE_VERSION = 1


class EnsemblePolicy:
    """Several checkpoints flying as one: each tick every member scores the clip, the softmax
    probabilities are averaged, and the command is their argmax (a vote weighted by confidence).

    Ensemble file, format ``avoid.ensemble`` version 1 (JSON, written by ``write_ensemble``)::

        {"format": "avoid.ensemble", "version": 1,
         "members": [{"path": "a.pt", "sha256": "..."}, ...]}   # paths relative to the file

    Every member must see the same clips (clip length and image size); each member's bytes are
    checked against the sha256 listed."""

    def __init__(self, ensemble_path, device: str = "cpu"):
        path = Path(ensemble_path)
        spec = read_json(path, ENSEMBLE_FORMAT, ENSEMBLE_VERSION, "write it again with 'avoid ensemble'")
        members = spec.get("members")
        if not isinstance(members, list) or len(members) < 2:
            raise AvoidError(
                f"{path}: field 'members' must list at least two checkpoints; write it with 'avoid ensemble'"
            )
        self.members = []
        for i, m in enumerate(members):
            ck = path.parent / m["path"]
            if not ck.is_file() or sha256_file(ck) != m.get("sha256"):
                raise AvoidError(
                    f"{path}: members[{i}] ({ck}) is missing or not the file listed (sha256); "
                    "write the ensemble again with 'avoid ensemble'"
                )
            self.members.append(NetworkPolicy(ck, device))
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


POLICY_FORMAT, POLICY_VERSION = "avoid.policy", 1  # an exported policy's metadata (avoidcli/learn/export.py)
EXPORTED_SUFFIXES = (".onnx", ".ts")


class ExportedPolicy:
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
