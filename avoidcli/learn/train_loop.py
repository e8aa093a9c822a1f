"""One training step on a global batch (autocast, the loss of this rank's share, the optimiser step
at the step's learning rate) and the evaluation of a metrics line: the loop ``avoid train`` runs."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from avoidcli.errors import AvoidError
from avoidcli.learn.batches import Batches, evaluate_clips
from avoidcli.learn.hardware import precision_name
from avoidcli.learn.models import normalise
from avoidcli.learn.objective import rank_loss
from avoidcli.learn.ranks import Ranks


def non_finite_loss(step: int, amp_dtype: torch.dtype | None) -> str:
    """The one-line error for a loss that became NaN or infinite at ``step``, with the likely fix."""
    if amp_dtype is not None:
        # seen with torch 2.13's oneDNN on AVX-512 without AMX (AMD family 25 model 17): a 32-channel conv3d's
        # weight gradient in bf16 comes back non-finite on some calls (hardware.cpu_bf16_training)
        fix = "rerun with --set train.precision=fp32 (a low-precision kernel or an overflow)"
    else:
        fix = "rerun with a lower train.lr (--set train.lr=...)"
    return f"train: the loss is not finite at step {step} ({precision_name(amp_dtype)}); {fix}"


@dataclass
class TrainLoop:
    """One training step at a time, with the running train loss and accuracy since the last line."""

    model: torch.nn.Module
    core: torch.nn.Module
    opt: torch.optim.Optimizer
    batches: Batches
    ranks: Ranks
    dropouts: list
    weights: torch.Tensor | None
    mean: float
    std: float
    amp_dtype: torch.dtype | None
    channels_last: bool
    depth_weight: float = 0.0
    flow_weight: float = 0.0
    lr_at: Callable[[int], float] | None = None  # the learning rate of each step (train.lr_schedule); None: Adam's own
    run_loss: float = 0.0
    run_depth_loss: float = 0.0
    run_flow_loss: float = 0.0
    run_correct: float = 0.0
    run_n: float = 0.0
    t_start: float = field(default_factory=time.perf_counter)
    t_last: float = field(default_factory=time.perf_counter)

    def _forward(self, inputs: tuple, with_depth: bool, with_flow: bool) -> tuple:
        """(logits, the depth head's prediction or None, the motion head's or None) of the batch."""
        if with_flow:  # the motion head too (and the depth head where it has one)
            return self.model(*inputs, with_depth=with_depth, with_flow=True)
        if with_depth:
            return (*self.model(*inputs, with_depth=True), None)
        return self.model(*inputs), None, None

    def _class_loss(self, logits, y, y_global, label_weight, lw_global) -> tuple[torch.Tensor, torch.Tensor]:
        """(this rank's loss to differentiate, its share of the global batch's loss) of the commands."""
        if self.ranks.distributed:
            lw = label_weight.to(self.ranks.device) if label_weight is not None else None
            return rank_loss(logits, y, y_global, self.weights, self.ranks.world_size, lw, lw_global)
        # one process: the global batch is the batch (label weights: takeover files' passed ticks)
        loss = (
            F.cross_entropy(logits.float(), y, weight=self.weights)
            if lw_global is None
            else rank_loss(logits, y, y, self.weights, 1, lw_global, lw_global)[1]
        )
        return loss, loss

    def step(self, step: int) -> None:
        ranks, device = self.ranks, self.ranks.device
        x, y = self.batches.batch(step)
        depth = self.batches.last_depth if self.depth_weight > 0 else None
        flow = self.batches.last_flow if self.flow_weight > 0 else None
        heading = self.batches.last_heading if getattr(self.core, "heading_input", False) else None
        label_weight = self.batches.last_weight
        lw_global = label_weight.to(device) if label_weight is not None else None
        if ranks.distributed:  # every rank drew the same global batch; each trains on its slice
            y_global = y.to(device)
            for d in self.dropouts:
                d.global_batch = len(y)
            x, y, depth, flow, heading, label_weight = (
                None if t is None else t[ranks.rank :: ranks.world_size]
                for t in (x, y, depth, flow, heading, label_weight)
            )
        x = normalise(x.to(device, non_blocking=True), self.mean, self.std)
        y = y.to(device, non_blocking=True)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last_3d)
        with torch.autocast(device.type, dtype=self.amp_dtype or torch.float32, enabled=self.amp_dtype is not None):
            inputs = (x,) if heading is None else (x, heading.to(device, non_blocking=True))
            logits, depth_pred, flow_pred = self._forward(inputs, depth is not None, flow is not None)
        loss, share = self._class_loss(logits, y, y_global if ranks.distributed else y, label_weight, lw_global)
        if depth_pred is not None:
            # the auxiliary target: smooth L1 on log metres, a mean over this process's clips and bins
            # (under DDP each rank's slice mean; DDP averages the ranks' gradients)
            depth_loss = F.smooth_l1_loss(depth_pred.float(), depth.to(device, non_blocking=True))
            loss = loss + self.depth_weight * depth_loss
            self.run_depth_loss += depth_loss.item() * len(y)
        if flow_pred is not None:  # smooth L1 on pixels a tick, the same mean
            flow_loss = F.smooth_l1_loss(flow_pred.float(), flow.to(device, non_blocking=True))
            loss = loss + self.flow_weight * flow_loss
            self.run_flow_loss += flow_loss.item() * len(y)
        value = share.item()
        if not math.isfinite(value):  # stop before the optimiser step: the last checkpoint's weights stay good
            raise AvoidError(non_finite_loss(step, self.amp_dtype))
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        if self.lr_at is not None:
            for group in self.opt.param_groups:
                group["lr"] = self.lr_at(step)
        self.opt.step()
        self.run_loss += value * (len(y_global) if ranks.distributed else len(y))
        self.run_correct += (logits.argmax(1) == y).sum().item()
        self.run_n += len(y)

    def evaluate(self, step: int, ends: np.ndarray) -> dict:
        """The metrics line at ``step``: the running train figures and the test clips ``ends``."""
        t_eval = time.perf_counter()
        # batches of 64 on a CPU, as eval's offline accuracy: the activations stay in cache, 1.7x the clips per
        # second of 512 (measured on the quick config's 3D-CNN); larger ones where a GPU has the memory
        test = evaluate_clips(
            self.core,
            self.batches,
            ends,
            self.mean,
            self.std,
            self.ranks.device,
            self.amp_dtype,
            self.channels_last,
            batch_size=64 if self.ranks.device.type == "cpu" else 512,
        )
        return {
            "step": step,
            "epoch": round(step / self.batches.steps_per_epoch, 3),
            "time_s": round(time.perf_counter() - self.t_start, 2),
            "clips_per_s": round(self.run_n / max(t_eval - self.t_last, 1e-9), 1),
            "train/loss": self.run_loss / max(self.run_n, 1),
            "train/acc": self.run_correct / max(self.run_n, 1),
            **({"train/depth_loss": self.run_depth_loss / max(self.run_n, 1)} if self.depth_weight > 0 else {}),
            **({"train/flow_loss": self.run_flow_loss / max(self.run_n, 1)} if self.flow_weight > 0 else {}),
            "test/loss": test["loss"],
            "test/acc": test["acc"],
        }

    def reset_running(self) -> None:
        self.run_loss = self.run_correct = self.run_n = self.run_depth_loss = self.run_flow_loss = 0.0
        self.t_last = time.perf_counter()
