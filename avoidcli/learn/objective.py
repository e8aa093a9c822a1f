"""What training minimises and normalises by: class weights, the loss of one rank's share of a
global batch, dropout drawn for the global batch, the frames' mean and spread, and the learning-rate
schedule."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from avoidcli import CLASS_NAMES
from avoidcli.errors import AvoidError


def class_weights(labels: np.ndarray, mode: str) -> torch.Tensor | None:
    if mode == "none":
        return None
    counts = np.bincount(labels, minlength=len(CLASS_NAMES)).astype(np.float64)
    w = np.where(counts > 0, counts.sum() / np.maximum(counts, 1) / len(CLASS_NAMES), 0.0)
    return torch.tensor(w, dtype=torch.float32)


class GlobalBatchDropout(torch.nn.Module):
    """Dropout for one rank of data-parallel training that draws the mask one process would.

    One process draws a (B, ...) Bernoulli mask for its whole batch from the default
    generator; a rank that drew a mask for its own slice alone would draw other numbers.
    This module draws the mask for the global batch (``global_batch`` rows, set before each
    step; every rank's generator is in the same state) and keeps this rank's rows
    ``rank::world_size``, the rows its slice holds. On the CPU the values are those
    ``nn.Dropout`` gives one process (the same ``bernoulli_`` on the same shape); CUDA's fused
    dropout kernel draws differently, so there the masks match one process's in distribution.
    """

    def __init__(self, p: float, rank: int, world_size: int):
        super().__init__()
        self.p, self.rank, self.world_size = p, rank, world_size
        self.global_batch = 0

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0 or self.global_batch == 0:
            return x
        if self.p == 1:
            return x * torch.zeros_like(x)
        noise = torch.empty((self.global_batch, *x.shape[1:]), dtype=x.dtype, device=x.device)
        noise.bernoulli_(1 - self.p).div_(1 - self.p)
        return x * noise[self.rank :: self.world_size]


def shard_dropout(model: torch.nn.Module, rank: int, world_size: int) -> list[GlobalBatchDropout]:
    """Replace every ``nn.Dropout`` of ``model`` by a ``GlobalBatchDropout`` (no parameters: the
    state dict is unchanged); returns them, so the loop can set each step's global batch size."""
    swapped = []
    for parent in list(model.modules()):
        for name, child in list(parent.named_children()):
            if type(child) is torch.nn.Dropout:
                new = GlobalBatchDropout(child.p, rank, world_size)
                setattr(parent, name, new)
                swapped.append(new)
    return swapped


def rank_loss(
    logits: torch.Tensor,
    y: torch.Tensor,
    y_global: torch.Tensor,
    weights: torch.Tensor | None,
    world_size: int,
    label_weight: torch.Tensor | None = None,
    label_weight_global: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """This rank's loss, scaled so that DDP's mean of the ranks' gradients is the gradient of
    the one-process loss on the global batch; and this rank's share of that loss.

    The one-process loss is ``sum_i w[y_i] ce_i / sum_i w[y_i]`` over the global batch (``w``
    = 1 without class weights). Each rank sums its own slice's terms and divides by the
    *global* batch's weight sum, which every rank knows (all draw the same global batch),
    so the shares add up to the one-process loss for every loss option and every split of
    the batch, even or not; DDP divides the summed gradients by ``world_size``, which the
    scale undoes. Normalising by the slice's own weight sum would weigh the ranks' clips
    unequally whenever their class mixes differ. Label weights (``label_weight``, and the global
    batch's) multiply each clip's terms, in the sum and in the normaliser alike."""
    if label_weight is not None:
        cw = weights[y_global] if weights is not None else torch.ones_like(label_weight_global)
        total = (cw * label_weight_global).sum()
        terms = F.cross_entropy(logits.float(), y, weight=weights, reduction="none") * label_weight
        share = terms.sum() / total
        return share * world_size, share
    total = weights[y_global].sum() if weights is not None else torch.tensor(float(len(y_global)), device=logits.device)
    share = F.cross_entropy(logits.float(), y, weight=weights, reduction="sum") / total
    return share * world_size, share


def frame_statistics(frames: np.ndarray, indices: np.ndarray, chunk: int = 4096) -> tuple[float, float]:
    """Mean and standard deviation (+1e-6) of the pixels of ``frames[indices]`` (uint8), exactly:
    integer sums over chunks of the memory-mapped frames, so memory stays flat however many
    frames there are, and the result does not depend on the chunking."""
    counts = np.zeros(256, np.int64)  # a histogram of grey levels: the sums follow from it exactly
    for i in range(0, len(indices), chunk):
        counts += np.bincount(np.asarray(frames[indices[i : i + chunk]]).ravel(), minlength=256)
    levels = np.arange(256, dtype=np.int64)
    total, squares = int((counts * levels).sum()), int((counts * levels * levels).sum())
    n = len(indices) * int(np.prod(frames.shape[1:]))
    if n == 0:
        raise AvoidError(
            "train: the training split holds no frames; record more episodes or lower preprocess.test_fraction"
        )
    variance = (n * squares - total * total) / (n * n)  # exact in integers, then one rounding
    return total / n, math.sqrt(variance) + 1e-6


def lr_schedule(lr: float, kind: str, total_steps: int) -> Callable[[int], float] | None:
    """The learning rate of step ``k`` (0-based) of a run of ``total_steps``: None for 'constant' (Adam keeps
    train.lr), and for 'cosine' half a cosine from lr down to zero at the last step. A function of the step
    alone, so a resumed run and a DAgger round (each its own run) follow it exactly."""
    if kind == "constant":
        return None
    return lambda k: lr * 0.5 * (1.0 + math.cos(math.pi * k / max(total_steps, 1)))
