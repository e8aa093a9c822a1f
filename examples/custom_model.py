"""A network of your own for avoid, named by import path: ``--set model.kind=examples/custom_model.py:TinyClipNet``.

The interface (docs/custom-models.md):
- the constructor takes ``(cfg, clip_length, image_size, n_classes)``: ``cfg`` is the config's model
  section (``avoidcli.config.ModelConfig``: ``hidden``, ``channels``, ``dropout`` and the rest, for
  you to use or ignore), ``image_size`` is (height, width);
- ``forward(x)`` takes a float tensor (B, 1, T, H, W): B clips of T grey frames, oldest first,
  standardised with the training split's mean and standard deviation; it returns (B, n_classes)
  logits for the commands 0 left, 1 right, 2 straight;
- optionally a class attribute ``memory_format`` (``torch.channels_last_3d`` if that is faster for
  you; default ``torch.contiguous_format``).

Train, eval, DAgger and export rebuild it from the checkpoint, which records ``model.kind`` and
this file's sha256.
"""

from __future__ import annotations

import torch
import torch.nn as nn


class TinyClipNet(nn.Module):
    """Two 3D convolutions over the clip, a global average over time and space, then a linear layer."""

    def __init__(self, cfg, clip_length: int, image_size: tuple[int, int], n_classes: int = 3):
        super().__init__()
        width = cfg.channels[0]
        self.features = nn.Sequential(
            nn.Conv3d(1, width, kernel_size=3, padding=1),
            nn.ReLU(inplace=True),
            nn.MaxPool3d(2),
            nn.Conv3d(width, 2 * width, kernel_size=3, padding=1),
            nn.ReLU(inplace=True),
        )
        self.head = nn.Linear(2 * width, n_classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # a plain mean over time and space (ONNX exports it; adaptive 3D pooling it does not)
        return self.head(self.features(x).mean(dim=(2, 3, 4)))
