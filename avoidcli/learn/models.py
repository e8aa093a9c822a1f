"""The paper's 3D-CNN and the model families it is compared with (the policies that fly a checkpoint
are in avoidcli/learn/policies.py).

``Paper3DCNN`` follows Park & Oh: four 3x3x3 convolutions, two 2x2x2 max-pools, one
fully connected hidden layer and a softmax over the three commands (0 left, 1 right,
2 straight), initialised from a truncated normal. The paper does not give the widths,
the input size or where the pools sit; ours (``ModelConfig``) are chosen for a 2-core
CPU: each pool follows a convolution early (conv-pool-conv-pool-conv-conv), which keeps
the full-resolution work to one thin layer, and the default input is 8 frames of 32x32.

``model.kind`` picks the family (``MODEL_KINDS``, the one registry, in avoidcli/config/schema.py):
``cnn3d`` (the paper's, the default), ``mlp_frame`` and ``cnn2d_frame`` (the last frame only),
``cnn2d_stack`` (the T frames as channels) and ``cnn_gru`` (a 2D-CNN per frame, then a GRU);
docs/RESULTS.md compares them.

Input: uint8 clips (B, T, H, W) are normalised by the training split's mean and standard
deviation (kept in the checkpoint) into float (B, 1, T, H, W).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import inspect
import math
import sys
from pathlib import Path

import torch
import torch.nn as nn

from avoidcli.config import MODEL_KINDS, ModelConfig, from_dict
from avoidcli.errors import AvoidError
from avoidcli.util.fileio import sha256_file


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


def motion_channels(x: torch.Tensor, lags: tuple[int, ...]) -> torch.Tensor:
    """Normalised clips (B, 1, T, H, W) with, per lag L, a channel of each frame minus the frame L
    before it (B, 1 + len(lags), T, H, W); a frame with fewer than L before it in the clip is taken
    against the clip's first frame, as a clip at a flight's start repeats its first frame. No lags:
    ``x`` itself, untouched."""
    if not lags:
        return x
    t = x.shape[2]
    channels = [x]
    for lag in lags:
        earlier = x[:, :, [max(i - lag, 0) for i in range(t)]]
        channels.append(x - earlier)
    return torch.cat(channels, dim=1).contiguous(memory_format=torch.channels_last_3d)


class Paper3DCNN(nn.Module):
    """With ``depth_bins`` > 0 an auxiliary linear head reads the hidden layer and predicts the
    depth scan of the clip's last frame (log metres per bin; train.depth_weight): the features
    the commands are read from must then carry the geometry, not only the shades. Flying uses
    the commands alone; ``forward(x, with_depth=True)`` also returns the prediction.

    With ``cfg.heading_input`` the hidden layer also reads the drone's heading (radians, one
    number per clip, that of its last frame) beside the flattened features: ``forward(x, heading)``."""

    def __init__(
        self,
        cfg: ModelConfig,
        clip_length: int,
        image_size: tuple[int, int],
        n_classes: int = 3,
        depth_bins: int = 0,
        flow_bins: int = 0,
    ):
        super().__init__()
        # the frames it reads: every frame_stride-th, ending at the clip's last (the newest)
        self.frames_read = tuple(range(clip_length - 1, -1, -cfg.frame_stride))[::-1]
        if len(self.frames_read) < 4 or image_size[0] < 4 or image_size[1] < 4:
            raise AvoidError(
                f"model: two 2x2x2 pools need clips of >= 4 frames of >= 4x4 pixels, got "
                f"{len(self.frames_read)} frames (clips of {clip_length}, model.frame_stride {cfg.frame_stride}) x "
                f"{image_size}; raise preprocess.clip_length or image_size, or lower model.frame_stride"
            )
        c1, c2, c3, c4 = cfg.channels
        self.motion_lags = tuple(cfg.motion_lags)
        if any(lag >= clip_length for lag in self.motion_lags):
            raise AvoidError(
                f"model.motion_lags {list(self.motion_lags)}: a lag must be shorter than the clip "
                f"({clip_length} frames); lower the lag or raise preprocess.clip_length"
            )
        # Each pool comes before its ReLU: max and ReLU commute, values and gradients alike (ties
        # included), so the network is the paper's conv-ReLU-pool, but the ReLU and its backward pass
        # touch an eighth of the activations (a tenth off a CPU training step; benchmarks/bench_train_step.py).
        self.features = nn.Sequential(
            Conv3d(1 + len(self.motion_lags), c1, 3, padding=1),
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
        t, h, w = len(self.frames_read) // 4, image_size[0] // 4, image_size[1] // 4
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
        # made (and drawn) last, so that the rest draws the same weights from the same seed as without
        # them; the depth head before the motion head
        self.depth_head, self.flow_head = (_aux_head(cfg, bins) for bins in (depth_bins, flow_bins))

    memory_format = torch.channels_last_3d  # its fastest layout on CPU (oneDNN)

    def forward(
        self, x: torch.Tensor, heading: torch.Tensor | None = None, with_depth: bool = False, with_flow: bool = False
    ):
        """Logits (B, 3) for normalised clips (B, 1, T, H, W); softmax gives the command probabilities.
        ``heading`` (B,) radians, for a network with heading_input; ``with_depth``: (logits, predicted
        log-depth scan (B, depth_bins)); ``with_flow``: (logits, the depth prediction or None, predicted
        flow scan (B, flow_bins), pixels a tick)."""
        x = motion_channels(x, self.motion_lags)  # at the full frame rate, before the stride
        if len(self.frames_read) != x.shape[2]:
            x = x[:, :, list(self.frames_read)].contiguous(memory_format=torch.channels_last_3d)
        flat = self.head[0](self.features(x))
        if self.heading_input:
            if heading is None:
                raise AvoidError("this network reads the drone's heading (model.heading_input): pass it with the clips")
            flat = torch.cat([flat, heading.to(flat.dtype).reshape(-1, 1)], dim=1)
        hidden = self.head[1:4](flat)  # linear, ReLU, dropout: the layer both heads read
        logits = self.head[4](hidden)
        depth = self.depth_head(hidden) if with_depth else None
        if with_flow:
            return logits, depth, self.flow_head(hidden)
        return (logits, depth) if with_depth else logits


# --------------------------------------------------------------------- the other families
# For the comparison the journal version of the paper made (docs/RESULTS.md): the same input
# (B, 1, T, H, W), the same widths (ModelConfig.channels, hidden), the same initialisation and
# head; only how time is seen differs. Selected by model.kind.
def _aux_head(cfg: ModelConfig, bins: int) -> nn.Linear | None:
    """An auxiliary linear head of ``bins`` outputs on the hidden layer (None for 0), initialised as the rest."""
    if not bins:
        return None
    head = nn.Linear(cfg.hidden, bins)
    _init(head, cfg)
    return head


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


class Stacked2DCNN(Frame2DCNN):
    """The 2D-CNN on all T frames as channels (``model.kind: cnn2d_stack``)."""

    def __init__(self, cfg: ModelConfig, clip_length: int, image_size: tuple[int, int], n_classes: int = 3):
        super().__init__(cfg, clip_length, image_size, n_classes, stacked=True)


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
    cfg: ModelConfig,
    clip_length: int,
    image_size: tuple[int, int],
    n_classes: int = 3,
    depth_bins: int = 0,
    flow_bins: int = 0,
) -> nn.Module:
    """The model that ``cfg.kind`` names (default: the paper's 3D-CNN), with a depth head of
    ``depth_bins`` outputs and a motion head of ``flow_bins`` where those are > 0 (the 3D-CNN only)."""
    # what only the 3D-CNN is built with: each field set away from its default, and how to unset it
    only_3d = [
        (field, unset)
        for field, unset, on in (
            ("model.heading_input", "model.heading_input=false", cfg.heading_input),
            ("train.depth_weight", "train.depth_weight=0", depth_bins),
            ("train.flow_weight", "train.flow_weight=0", flow_bins),
            ("model.motion_lags", "model.motion_lags=[]", cfg.motion_lags),
            ("model.frame_stride", "model.frame_stride=1", cfg.frame_stride != 1),
        )
        if on
    ]
    if only_3d and cfg.kind != "cnn3d":
        raise AvoidError(
            f"{', '.join(f for f, _ in only_3d)}: built on the 3D-CNN only, model.kind is {cfg.kind!r}; "
            f"set model.kind=cnn3d, or {' and '.join(u for _, u in only_3d)}"
        )
    if ":" in cfg.kind:  # a user's class, by import path
        model = custom_model_class(cfg.kind)(cfg, clip_length, tuple(image_size), n_classes)
        if not hasattr(model, "memory_format"):  # the layout its input comes in; the built-ins choose theirs
            model.memory_format = torch.contiguous_format
        return model
    if cfg.kind != "cnn3d" and (image_size[0] < 4 or image_size[1] < 4):
        raise AvoidError(
            f"model: two 2x2 pools need images of >= 4x4 pixels, got {image_size}; raise preprocess.image_size"
        )
    if depth_bins or flow_bins:
        return Paper3DCNN(cfg, clip_length, tuple(image_size), n_classes, depth_bins, flow_bins)
    return custom_model_class(MODEL_KINDS[cfg.kind])(cfg, clip_length, tuple(image_size), n_classes)


def normalise(clips_uint8: torch.Tensor, mean: float, std: float) -> torch.Tensor:
    """uint8 (B, T, H, W) -> float (B, 1, T, H, W), standardised with the training split's statistics."""
    return ((clips_uint8.float() - mean) / std).unsqueeze(1)


def model_from_checkpoint(ck: dict) -> nn.Module:
    """The checkpoint's network with its weights, in eval mode (a depth head, where trained, comes back too)."""
    mcfg = from_dict(ModelConfig, ck["model_config"], "checkpoint model_config")
    data = ck["data"]
    model = build_model(
        mcfg,
        data["clip_length"],
        tuple(data["image_size"]),
        len(data["class_names"]),
        int(data.get("depth_bins", 0)),
        int(data.get("flow_bins", 0)),
    )
    model.load_state_dict(ck["model_state"])
    model.eval()
    return model


# -------------------------------------------------------------------- ensembles


POLICY_FORMAT, POLICY_VERSION = "avoid.policy", 1  # an exported policy's metadata (avoidcli/learn/export.py)
EXPORTED_SUFFIXES = (".onnx", ".ts")
