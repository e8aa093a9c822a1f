"""The paper's 3D-CNN, and the policy that flies a checkpoint.

``Paper3DCNN`` follows Park & Oh: four 3x3x3 convolutions, two 2x2x2 max-pools, one
fully connected hidden layer and a softmax over the three commands (0 left, 1 right,
2 straight), initialised from a truncated normal. The paper does not give the widths,
the input size or where the pools sit; ours (``ModelConfig``) are chosen for a 2-core
CPU: each pool follows a convolution early (conv-pool-conv-pool-conv-conv), which keeps
the full-resolution work to one thin layer, and the default input is 8 frames of 32x32.

Input: uint8 clips (B, T, H, W) are normalised by the training split's mean and standard
deviation (kept in the checkpoint) into float (B, 1, T, H, W).
"""

from __future__ import annotations

import math
import numpy as np
import torch
import torch.nn as nn

from .config import ModelConfig
from .errors import AvoidError


class Paper3DCNN(nn.Module):
    def __init__(self, cfg: ModelConfig, clip_length: int, image_size: tuple[int, int], n_classes: int = 3):
        super().__init__()
        if clip_length < 4 or image_size[0] < 4 or image_size[1] < 4:
            raise AvoidError(f"model: two 2x2x2 pools need clips of >= 4 frames of >= 4x4 pixels, got "
                             f"{clip_length} x {image_size}; raise preprocess.clip_length or image_size")
        c1, c2, c3, c4 = cfg.channels
        self.features = nn.Sequential(
            nn.Conv3d(1, c1, 3, padding=1), nn.ReLU(inplace=True), nn.MaxPool3d(2),
            nn.Conv3d(c1, c2, 3, padding=1), nn.ReLU(inplace=True), nn.MaxPool3d(2),
            nn.Conv3d(c2, c3, 3, padding=1), nn.ReLU(inplace=True),
            nn.Conv3d(c3, c4, 3, padding=1), nn.ReLU(inplace=True),
        )
        t, h, w = clip_length // 4, image_size[0] // 4, image_size[1] // 4
        self.head = nn.Sequential(
            nn.Flatten(), nn.Linear(c4 * t * h * w, cfg.hidden), nn.ReLU(inplace=True),
            nn.Dropout(cfg.dropout), nn.Linear(cfg.hidden, n_classes),
        )
        for m in self.modules():
            if isinstance(m, (nn.Conv3d, nn.Linear)):
                fan_in = m.weight[0].numel()
                std = cfg.init_std or math.sqrt(2.0 / fan_in)
                nn.init.trunc_normal_(m.weight, std=std, a=-2 * std, b=2 * std)
                nn.init.zeros_(m.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits (B, 3) for normalised clips (B, 1, T, H, W); softmax gives the command probabilities."""
        return self.head(self.features(x))


def normalise(clips_uint8: torch.Tensor, mean: float, std: float) -> torch.Tensor:
    """uint8 (B, T, H, W) -> float (B, 1, T, H, W), standardised with the training split's statistics."""
    return ((clips_uint8.float() - mean) / std).unsqueeze(1)


# --------------------------------------------------------------------- checkpoints
CHECKPOINT_FORMAT = "avoid.checkpoint"
CHECKPOINT_VERSION = 1


def load_checkpoint(path, map_location="cpu") -> dict:
    """A checkpoint written by ``avoid train`` (format in avoidcli/train.py), checked."""
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise AvoidError(f"{path}: checkpoint not found; train one with 'avoid train' or pass --checkpoint PATH")
    try:
        ck = torch.load(path, map_location=map_location, weights_only=False)
    except Exception:
        raise AvoidError(f"{path}: not a readable checkpoint; train again with 'avoid train'") from None
    if not isinstance(ck, dict) or ck.get("format") != CHECKPOINT_FORMAT:
        raise AvoidError(f"{path}: not an avoid checkpoint (no format '{CHECKPOINT_FORMAT}')")
    if ck.get("version") != CHECKPOINT_VERSION:
        raise AvoidError(f"{path}: checkpoint version {ck.get('version')} is not {CHECKPOINT_VERSION}; train again")
    return ck


def model_from_checkpoint(ck: dict) -> Paper3DCNN:
    from .config import from_dict

    mcfg = from_dict(ModelConfig, ck["model_config"], "checkpoint model_config")
    data = ck["data"]
    model = Paper3DCNN(mcfg, data["clip_length"], tuple(data["image_size"]), len(data["class_names"]))
    model.load_state_dict(ck["model_state"])
    model.eval()
    return model


class NetworkPolicy:
    """A checkpoint as a policy over clips: everything it needs comes from the checkpoint.

    ``act(clips)`` takes uint8 clips (B, T, H, W), assembled by ``clips.ClipBuffer`` exactly
    as in training, and returns the argmax command of each (B,).
    """

    def __init__(self, checkpoint_path, device: str = "cpu", threads: int | None = None):
        if threads:
            torch.set_num_threads(threads)
        self.path = str(checkpoint_path)
        ck = load_checkpoint(checkpoint_path)
        self.device = torch.device(device)
        # Channels-last 3D: oneDNN's fastest convolution layout on CPU, about 1.8x at the
        # batch sizes of lockstep evaluation and the same at batch 1 (benchmarks/bench_eval.py).
        self.model = model_from_checkpoint(ck).to(self.device, memory_format=torch.channels_last_3d)
        data = ck["data"]
        self.clip_length = int(data["clip_length"])
        self.image_size = tuple(int(v) for v in data["image_size"])
        self.mean, self.std = float(data["norm_mean"]), float(data["norm_std"])
        self.checkpoint = ck

    @torch.inference_mode()
    def act(self, clips: np.ndarray) -> np.ndarray:
        x = normalise(torch.from_numpy(np.ascontiguousarray(clips)).to(self.device), self.mean, self.std)
        x = x.contiguous(memory_format=torch.channels_last_3d)
        return self.model(x).argmax(dim=1).cpu().numpy().astype(np.int64)
