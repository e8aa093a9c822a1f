"""Clips as tensors: deterministic training batches from the memory-mapped frames, and scoring a model on clips."""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from avoidcli import LEFT, RIGHT
from avoidcli.formats.clips import ClipData
from avoidcli.learn.models import normalise

# ----------------------------------------------------------------------- data
DEPTH_MIN_M = 0.05  # depth targets are log metres; nothing is seen nearer than the camera's near plane


class Batches:
    """Training batches, deterministic in (seed, step): see the module docstring."""

    def __init__(self, data: ClipData, *, seed: int, batch_size: int, flip: bool, photometric=None):
        self.data = data
        self.last_depth: torch.Tensor | None = None  # the depth targets of the last batch (clips with depth scans)
        self.last_heading: torch.Tensor | None = None  # the headings of the last batch (clips with headings)
        self.last_flow: torch.Tensor | None = None  # the flow targets of the last batch (clips with flow scans)
        self.last_weight: torch.Tensor | None = None  # the label weights of the last batch (None: all 1)
        self.seed = seed
        self.batch_size = batch_size
        self.flip = flip
        self.photometric = photometric if photometric is not None and photometric.prob > 0 else None
        self.train_ends = data.clips("train")
        self.steps_per_epoch = max(1, math.ceil(len(self.train_ends) / batch_size))
        # frames.npy stays memory-mapped: a batch gathers its clips from the map (as fast as from
        # RAM, measured), so memory does not grow with the dataset; the OS caches what is read
        self.frames = data.frames  # (F, h, w) uint8
        self.labels = data.labels  # (F,) uint8
        self._perm_epoch, self._perm = -1, None

    def clips(self, ends: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        x = np.asarray(self.frames[self.data.windows(ends)])  # (B, T, h, w): a copy, not a view of the map
        return torch.from_numpy(x), torch.from_numpy(self.labels[ends].astype(np.int64))

    def heading(self, ends: np.ndarray) -> torch.Tensor | None:
        """The heading (B,) radians of each clip's last frame, or None for clips without headings."""
        return torch.from_numpy(self.data.heading[ends].astype(np.float32)) if self.data.heading is not None else None

    def batch(self, step: int) -> tuple[torch.Tensor, torch.Tensor]:
        epoch, i = divmod(step, self.steps_per_epoch)
        if epoch != self._perm_epoch:
            rng = np.random.default_rng([self.seed, epoch])
            self._perm, self._perm_epoch = rng.permutation(self.train_ends), epoch
        ends = self._perm[i * self.batch_size : (i + 1) * self.batch_size]
        x, y = self.clips(ends)
        # the depth scan of each clip's last frame, as log metres: the auxiliary head's target
        depth = (
            torch.from_numpy(np.log(np.maximum(self.data.depth[ends].astype(np.float32), DEPTH_MIN_M)))
            if self.data.depth is not None
            else None
        )
        heading = self.heading(ends)
        # the flow scan of each clip's last frame, pixels a tick: the motion head's target
        flow = torch.from_numpy(self.data.flow[ends].astype(np.float32)) if self.data.flow is not None else None
        if self.flip:
            g = torch.Generator().manual_seed(int(np.random.default_rng([self.seed, step, 1]).integers(2**62)))
            flip = torch.rand(len(y), generator=g) < 0.5
            x = torch.where(flip[:, None, None, None], x.flip(-1), x)
            swapped = torch.where(y == LEFT, RIGHT, torch.where(y == RIGHT, LEFT, y))
            y = torch.where(flip, swapped, y)
            if depth is not None:  # a mirrored picture has its scan mirrored: bins right to left
                depth = torch.where(flip[:, None], depth.flip(-1), depth)
            if heading is not None:  # and its heading mirrored: left is right
                heading = torch.where(flip, -heading, heading)
            if flow is not None:  # its flow scan mirrored: bins right to left, and moving the other way
                flow = torch.where(flip[:, None], -flow.flip(-1), flow)
        self.last_depth, self.last_heading, self.last_flow = depth, heading, flow
        lw = self.data.label_weight
        self.last_weight = torch.from_numpy(lw[ends].astype(np.float32)) if lw is not None else None
        if self.photometric is not None:
            g = torch.Generator().manual_seed(int(np.random.default_rng([self.seed, step, 2]).integers(2**62)))
            x = photometric_augment(x, self.photometric, g)
        return x, y


def photometric_augment(x: torch.Tensor, cfg, g: torch.Generator) -> torch.Tensor:
    """``x`` (B, T, h, w) uint8 clips with brightness, contrast, gamma, noise and blur drawn per
    clip (``PhotometricConfig``), back as uint8: the model's normalisation stays the data's.
    Every draw is made for the whole batch, so the random stream does not depend on which clips
    are chosen; the arithmetic runs on the chosen clips only (the same values)."""
    b = x.shape[0]
    u = lambda lo, hi: lo + (hi - lo) * torch.rand(b, 1, 1, 1, generator=g)  # noqa: E731
    on = torch.rand(b, generator=g) < cfg.prob
    bright, contrast, gamma = u(-cfg.brightness, cfg.brightness), u(*cfg.contrast), u(*cfg.gamma)
    noise_std, blur = u(0.0, cfg.noise_std), torch.rand(b, generator=g) < cfg.blur_prob
    noise = torch.randn(x.shape, generator=g)
    if not on.any():
        return x
    v = x[on].float() / 255.0 + bright[on]
    mean = v.mean(dim=(1, 2, 3), keepdim=True)
    v = ((v - mean) * contrast[on] + mean).clamp(0.0, 1.0)
    v = v ** gamma[on]
    v = v * 255.0 + noise[on] * noise_std[on]
    blurred = blur[on]
    if blurred.any():
        h, w = x.shape[-2:]
        v[blurred] = F.avg_pool2d(v[blurred].reshape(-1, 1, h, w), 3, 1, 1, count_include_pad=False).reshape(
            v[blurred].shape
        )
    out = x.clone()
    out[on] = v.round().clamp(0, 255).to(torch.uint8)
    return out


# --------------------------------------------------------------------- eval
@torch.no_grad()
def evaluate_clips(
    model,
    batches: Batches,
    ends: np.ndarray,
    mean: float,
    std: float,
    device,
    amp_dtype,
    channels_last: bool,
    batch_size: int = 512,
) -> dict:
    """Loss, accuracy, predictions and confusion matrix over the clips ending at ``ends``."""
    model.eval()
    preds, losses = [], []
    for i in range(0, len(ends), batch_size):
        x, y = batches.clips(ends[i : i + batch_size])
        x = normalise(x.to(device), mean, std)
        if channels_last:
            x = x.contiguous(memory_format=torch.channels_last_3d)
        heading = batches.heading(ends[i : i + batch_size]) if getattr(model, "heading_input", False) else None
        with torch.autocast(device.type, dtype=amp_dtype or torch.float32, enabled=amp_dtype is not None):
            logits = (model(x, heading.to(device)) if heading is not None else model(x)).float()
        losses.append(F.cross_entropy(logits, y.to(device), reduction="sum").item())
        preds.append(logits.argmax(1).cpu())
    model.train()
    pred = torch.cat(preds).numpy() if preds else np.zeros(0, np.int64)
    true = batches.data.labels[ends].astype(np.int64)
    conf = np.zeros((3, 3), np.int64)
    np.add.at(conf, (true, pred), 1)
    n = max(len(ends), 1)
    return {
        "loss": sum(losses) / n,
        "acc": float((pred == true).mean()) if len(ends) else float("nan"),
        "confusion": conf.tolist(),
        "n": int(len(ends)),
    }
