"""`avoid train`: fit the paper's 3D-CNN to preprocess's clips.

Writes into the output folder::

    <out>/
      checkpoint.pt    format avoid.checkpoint v1 (torch.save of a dict):
                         format, version, model_state, weights_sha256 (weights_digest of
                         model_state: checked on load where no training manifest is beside the
                         file; older checkpoints lack it), optimizer_state, model_config,
                         config (the whole resolved config), step, epoch, metrics (the last line, without its timings),
                         data: clip_length, image_size [h, w], class_names, norm_mean, norm_std,
                               clips_dir, clips_meta_sha256, train_clips, test_clips, and depth_bins
                               where the network has a depth head (train.depth_weight)
      checkpoints/     with train.keep_checkpoints: step_NNNNNNN.pt, a copy of checkpoint.pt at
                       every evaluation (same format)
      metrics.jsonl    one JSON line every train.eval_every steps and at the end:
                         step, epoch, time_s, clips_per_s, train/loss, train/acc (running, over the
                         steps since the last line; train/depth_loss with a depth head),
                         test/loss, test/acc (a seeded subset of
                         train.eval_clips test clips; the whole test split on the last line)
      curves.png       training and test loss and accuracy against step (like the paper's Figure 4)
      tensorboard/     with train.tensorboard: the same lines as TensorBoard scalars (loss/train,
                       loss/test, acc/train, acc/test, perf/clips_per_s, perf/time_s, progress/epoch);
                       ``tensorboard --logdir runs/`` shows every run's
      config.yaml      the resolved config
      manifest.json    format avoid.train v1, written when the run finishes: files {name: sha256}
                       of the above; loading checkpoint.pt checks it (a swapped file is refused)

Determinism: the batch of step ``s`` is drawn from a permutation seeded by
``[train.seed, epoch]`` and its flips from a generator seeded by ``[train.seed, s]``, so a
run resumed from its checkpoint takes exactly the steps an uninterrupted run takes; with
the same data, seed and CPU thread count the weights are the same.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from avoidcli import CLASS_NAMES
from avoidcli.config import Config, ModelConfig, dump_config, from_dict, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.checkpoint import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    TRAIN_MANIFEST,
    TRAIN_MANIFEST_FORMAT,
    TRAIN_MANIFEST_VERSION,
    check_compatible,
    load_checkpoint,
    weights_digest,
)
from avoidcli.formats.clips import ClipData
from avoidcli.learn.batches import Batches, evaluate_clips
from avoidcli.learn.hardware import autocast_dtype, keep_freed_buffers, numerics, precision_name, resolve_device
from avoidcli.learn.models import Conv3d, build_model, model_source, normalise
from avoidcli.util.fileio import (
    atomic_path,
    loads_json,
    remove_stale_temps,
    sha256_file,
    torch_bytes,
    write_bytes,
    write_json,
    write_text,
)
from avoidcli.util.paths import CHECKPOINT, CLIP_META, CURVES, KEPT_DIR, METRICS, RESOLVED_CONFIG, TENSORBOARD_DIR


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


# ---------------------------------------------------------------------- plots
def plot_curves(metrics: list[dict], path: Path, title: str = "") -> None:
    import matplotlib  # matplotlib is slow to import, and only plotting needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # matplotlib is slow to import, and only plotting needs it

    steps = [m["step"] for m in metrics]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    a.plot(steps, [m["train/loss"] for m in metrics], color="tab:blue", label="train")
    a.plot(steps, [m["test/loss"] for m in metrics], color="tab:red", label="test")
    a.set_xlabel("step")
    a.set_ylabel("cross-entropy loss")
    a.set_title("imitation loss")
    a.legend()
    b.plot(steps, [m["train/acc"] for m in metrics], color="tab:blue", label="train")
    b.plot(steps, [m["test/acc"] for m in metrics], color="tab:red", label="test")
    b.axhline(0.96, color="tab:blue", ls=":", lw=1, label="paper train 96%")
    b.axhline(0.81, color="tab:red", ls=":", lw=1, label="paper test 81%")
    b.set_xlabel("step")
    b.set_ylabel("clip accuracy")
    b.set_ylim(0, 1)
    b.set_title("accuracy")
    b.legend(fontsize=7, loc="lower right")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


# ------------------------------------------------------------------------ run
def _save_checkpoint(
    path: Path, model, opt, cfg: Config, data_info: dict, step: int, epoch: int, metrics: dict, compute: dict
) -> None:
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    ck = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "model_state": state,
        "weights_sha256": weights_digest(state),
        "optimizer_state": opt.state_dict(),
        "model_config": to_dict(cfg.model),
        "config": to_dict(cfg),
        # a model named by import path: its file and sha256, so the checkpoint says what code it needs
        **({"model_source": src} if (src := model_source(cfg.model.kind)) else {}),
        "data": data_info,
        "step": step,
        "epoch": epoch,
        "metrics": metrics,
        # where and in what precision it trained (hardware.numerics): the weights' bits depend on it
        "compute": compute,
    }
    write_bytes(path, torch_bytes(ck))


def run(
    cfg: Config,
    clips_dir: str | Path,
    out: str | Path,
    resume: bool = False,
    progress: bool = True,
    max_steps: int | None = None,
) -> dict:
    """Train on ``clips_dir`` into ``out``; return the final metrics line.

    ``max_steps`` stops early (for tests of resuming); the schedule stays that of the full run.
    The steps read top to bottom; their order is what makes a run reproducible (the seeds are
    set before the weights are drawn, the batch order follows from the step alone).
    """
    tc = cfg.train
    out = Path(out)
    data = ClipData(clips_dir)
    if len(data.clips("train")) == 0:
        raise AvoidError(f"{clips_dir}: the train split holds no clips; record more episodes")
    ranks = _start_ranks(tc)
    amp_dtype = autocast_dtype(tc.precision, ranks.device)
    compute = numerics(ranks.device, precision_name(amp_dtype))  # train.precision 'auto' resolved, for the record
    torch.manual_seed(tc.seed)
    np.random.seed(tc.seed % 2**32)

    # data and normalisation statistics, from the training split only
    batches = Batches(data, seed=tc.seed, batch_size=tc.batch_size, flip=tc.flip_augment, photometric=tc.photometric)
    mean, std = frame_statistics(data.frames, np.unique(data.windows(data.clips("train"))))
    data_info = _data_info(data, clips_dir, mean, std, data.depth_bins if tc.depth_weight > 0 else 0)

    # the model (its weights drawn from the seed), the optimiser, and where a resumed run stood
    core, opt, dropouts = _model_and_optimiser(cfg, data, ranks, data_info.get("depth_bins", 0))
    ck_path = out / CHECKPOINT
    step, metrics = _restore(core, opt, tc, resume, ck_path, out, data_info, cfg.model)
    if tc.channels_last:
        core = core.to(memory_format=core.memory_format)
    if tc.first_conv_fp32:
        first = next((m for m in core.modules() if isinstance(m, Conv3d)), None)
        if first is not None:  # the 3D-CNN's; the other model kinds train as they are
            first.fp32_under_autocast = True
    model = core  # what the step runs; ``core`` is the module whose weights are saved and evaluated
    if ranks.distributed:
        from torch.nn.parallel import DistributedDataParallel  # DDP runs only

        model = DistributedDataParallel(core, device_ids=[ranks.device.index] if ranks.device.type == "cuda" else None)
    weights = class_weights(data.labels[data.clips("train")], tc.class_weights)
    weights = weights.to(ranks.device) if weights is not None else None

    total_steps = tc.epochs * batches.steps_per_epoch
    stop = min(total_steps, max_steps) if max_steps is not None else total_steps
    eval_every = tc.eval_every or max(1, total_steps // 5)
    test_all, test_ends = _test_clips(data, tc)
    if ranks.is_writer:
        _prepare_output(out, cfg)

    # the loop: a step, and every eval_every steps a metrics line and a checkpoint
    resumed_from = step  # 0 for a fresh run; a resumed one takes only the steps after its checkpoint's
    if ranks.device.type == "cpu":  # from here on, each step's buffers reuse the last step's pages; the
        keep_freed_buffers()  # data's one-off arrays above were given back as they were freed
    loop = _Loop(
        model=model,
        core=core,
        opt=opt,
        batches=batches,
        ranks=ranks,
        dropouts=dropouts,
        weights=weights,
        mean=mean,
        std=std,
        amp_dtype=amp_dtype,
        channels_last=tc.channels_last,
        depth_weight=tc.depth_weight,
        lr_at=lr_schedule(tc.lr, tc.lr_schedule, total_steps),
    )
    last = metrics[-1] if metrics else {}
    from tqdm import tqdm  # only long loops show progress

    bar = tqdm(total=stop, initial=step, desc="train", unit="step", disable=not progress or not ranks.is_writer)
    board = TensorBoard(out / TENSORBOARD_DIR) if tc.tensorboard and ranks.is_writer else None
    while step < stop:
        loop.step(step)
        step += 1
        bar.update()
        if step % eval_every == 0 or step == stop:
            if ranks.distributed:  # the running train metrics of the global batches, as one process logs them
                loop.run_loss, loop.run_correct, loop.run_n = _sum_over_ranks(
                    loop.run_loss, loop.run_correct, loop.run_n
                )
            if ranks.is_writer:
                last = loop.evaluate(step, test_all if step == stop else test_ends)
                metrics.append(last)
                _log_and_save(out, ck_path, core, opt, cfg, data_info, metrics, step, batches.steps_per_epoch, compute)
                if board is not None:
                    board.log(last)
                bar.set_postfix(loss=f"{last['train/loss']:.3f}", test_acc=f"{last['test/acc']:.3f}")
            loop.reset_running()
    bar.close()
    if board is not None:
        board.close()
    if ranks.distributed:
        import torch.distributed as dist  # only data-parallel runs need it

        dist.barrier()
        dist.destroy_process_group()
        if not ranks.is_writer:
            return {"steps": step, "rank": ranks.rank, "resumed_from_step": resumed_from}
    _finish_output(out, ck_path, metrics, data_info, compute)
    return {
        **last,
        "steps": step,
        "total_steps": total_steps,
        "resumed_from_step": resumed_from,
        "steps_run": step - resumed_from,
        "checkpoint": str(ck_path),
        "amp": precision_name(amp_dtype),
        "device": str(ranks.device),
        "compute": compute,
        "train_clips": data_info["train_clips"],
        "test_clips": data_info["test_clips"],
    }


@dataclass
class _Ranks:
    world_size: int
    rank: int
    device: torch.device

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_writer(self) -> bool:  # rank 0 writes the files
        return self.rank == 0


def _start_ranks(tc) -> _Ranks:
    """This process's rank and device; under torchrun, the process group.

    Data-parallel under torchrun (torch.distributed, DDP): every rank draws the same global
    batch and trains on its slice rank::N. Each rank's loss is normalised by the global
    batch's weight sum (rank_loss) and its dropout masks are the global batch's rows
    (GlobalBatchDropout), so the averaged gradient is the one-process gradient for every
    loss option and any batch size >= N, and N ranks take the steps one process takes up to
    float summation order (tests/test_ddp.py states the tolerance)."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    ranks = _Ranks(world_size, int(os.environ.get("RANK", "0")), resolve_device(tc.device))
    if ranks.distributed:
        import torch.distributed as dist  # only data-parallel runs need it

        if ranks.device.type == "cuda":
            ranks.device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")) % torch.cuda.device_count())
        if not dist.is_initialized():
            dist.init_process_group("nccl" if ranks.device.type == "cuda" else "gloo")
        if not tc.threads:  # ranks on one machine share its cores
            torch.set_num_threads(max(1, (os.cpu_count() or 1) // int(os.environ.get("LOCAL_WORLD_SIZE", world_size))))
    if tc.threads:
        torch.set_num_threads(tc.threads)
    return ranks


def _data_info(data: ClipData, clips_dir, mean: float, std: float, depth_bins: int = 0) -> dict:
    """What the checkpoint records of its data: enough to rebuild the policy's input exactly."""
    return {
        "clip_length": data.clip_length,
        "image_size": list(data.image_size),
        "class_names": list(CLASS_NAMES),
        "norm_mean": mean,
        "norm_std": std,
        "clips_dir": str(clips_dir),
        "clips_meta_sha256": sha256_file(Path(clips_dir) / CLIP_META),
        "train_clips": int(len(data.clips("train"))),
        "test_clips": int(len(data.clips("test"))),
        # the depth head's outputs (train.depth_weight); absent where there is none, as in checkpoints of before
        **({"depth_bins": data.depth_bins} if depth_bins else {}),
    }


def _model_and_optimiser(cfg: Config, data: ClipData, ranks: _Ranks, depth_bins: int):
    tc = cfg.train
    if tc.depth_weight > 0 and data.depth is None:
        raise AvoidError(
            f"train.depth_weight={tc.depth_weight} needs depth targets, and {data.folder} has none; "
            "preprocess with preprocess.depth_bins=16 (say), or set train.depth_weight=0"
        )
    if cfg.model.heading_input and data.heading is None:
        raise AvoidError(
            f"model.heading_input needs each frame's heading, and {data.folder} has none; "
            "preprocess with preprocess.heading=true, or set model.heading_input=false"
        )
    model = build_model(cfg.model, data.clip_length, data.image_size, depth_bins=depth_bins).to(ranks.device)
    dropouts = []
    if ranks.distributed:
        if tc.batch_size < ranks.world_size:
            raise AvoidError(
                f"train.batch_size {tc.batch_size} is smaller than the {ranks.world_size} ranks: every rank "
                f"needs clips of each batch; set train.batch_size >= {ranks.world_size} or start fewer ranks"
            )
        dropouts = shard_dropout(model, ranks.rank, ranks.world_size)
    # The fused kernel updates all parameters in one pass: about 2.5x faster than the per-tensor
    # loop on CPU (a few % of a step) and the same algorithm; CPU and CUDA both have it.
    fused = ranks.device.type in ("cpu", "cuda")
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay, fused=fused or None)
    return model, opt, dropouts


def _restore(
    model, opt, tc, resume: bool, ck_path: Path, out: Path, data_info: dict, model_cfg: ModelConfig
) -> tuple[int, list[dict]]:
    """The step and metrics a resumed run goes on from (its checkpoint's), or a warm start's weights."""
    if resume and ck_path.is_file():
        ck = load_checkpoint(ck_path)
        check_compatible(ck, data_info, ck_path)
        _check_depth_head(ck, data_info, ck_path)
        model.load_state_dict(ck["model_state"])
        opt.load_state_dict(ck["optimizer_state"])
        step = int(ck["step"])
        return step, read_metrics(out / METRICS, step) if (out / METRICS).is_file() else []
    if tc.init_from:
        ck = load_checkpoint(tc.init_from)
        check_compatible(ck, data_info, Path(tc.init_from))
        _check_depth_head(ck, data_info, Path(tc.init_from))
        theirs = from_dict(ModelConfig, ck["model_config"], f"{tc.init_from}: model_config")
        if theirs != model_cfg:  # other widths, family or inputs: its weights do not fit this network
            raise AvoidError(
                f"{tc.init_from}: a network of another shape ({to_dict(theirs)}) than model ({to_dict(model_cfg)}); "
                "warm-start from a checkpoint of the same model section, or set train.init_from=''"
            )
        model.load_state_dict(ck["model_state"])
    return 0, []


def _check_depth_head(ck: dict, data_info: dict, path: Path) -> None:
    """Training on from a checkpoint needs its depth head (or its lack) to be this training's:
    the weights must fit. Flying and scoring never read the head, so only training checks it."""
    theirs, ours = ck["data"].get("depth_bins", 0), data_info.get("depth_bins", 0)
    if theirs != ours:
        raise AvoidError(
            f"{path}: checkpoint has a depth head of {theirs} bins, this training {ours} (0: none); "
            "match train.depth_weight and preprocess.depth_bins to the checkpoint's, or train a new one"
        )


def _test_clips(data: ClipData, tc) -> tuple[np.ndarray, np.ndarray]:
    """The whole test split, and the seeded subset evaluations during training use (the curves
    need a trend, not every clip; the last evaluation, which goes into the checkpoint, uses all)."""
    test_all = data.clips("test")
    if len(test_all) > tc.eval_clips > 0:
        return test_all, np.sort(np.random.default_rng([tc.seed, 3]).choice(test_all, tc.eval_clips, replace=False))
    return test_all, test_all


def _prepare_output(out: Path, cfg: Config) -> None:
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(out)  # a checkpoint a killed run was writing; the last whole one stays
    # the manifest describes a finished run: gone while this one writes, rewritten at its end
    (out / TRAIN_MANIFEST).unlink(missing_ok=True)
    write_text(out / RESOLVED_CONFIG, dump_config(cfg))


def lr_schedule(lr: float, kind: str, total_steps: int) -> Callable[[int], float] | None:
    """The learning rate of step ``k`` (0-based) of a run of ``total_steps``: None for 'constant' (Adam keeps
    train.lr), and for 'cosine' half a cosine from lr down to zero at the last step. A function of the step
    alone, so a resumed run and a DAgger round (each its own run) follow it exactly."""
    if kind == "constant":
        return None
    return lambda k: lr * 0.5 * (1.0 + math.cos(math.pi * k / max(total_steps, 1)))


@dataclass
class _Loop:
    """One training step at a time, with the running train loss and accuracy since the last line."""

    model: torch.nn.Module
    core: torch.nn.Module
    opt: torch.optim.Optimizer
    batches: Batches
    ranks: _Ranks
    dropouts: list
    weights: torch.Tensor | None
    mean: float
    std: float
    amp_dtype: torch.dtype | None
    channels_last: bool
    depth_weight: float = 0.0
    lr_at: Callable[[int], float] | None = None  # the learning rate of each step (train.lr_schedule); None: Adam's own
    run_loss: float = 0.0
    run_depth_loss: float = 0.0
    run_correct: float = 0.0
    run_n: float = 0.0
    t_start: float = field(default_factory=time.perf_counter)
    t_last: float = field(default_factory=time.perf_counter)

    def step(self, step: int) -> None:
        ranks, device = self.ranks, self.ranks.device
        x, y = self.batches.batch(step)
        depth = self.batches.last_depth if self.depth_weight > 0 else None
        heading = self.batches.last_heading if getattr(self.core, "heading_input", False) else None
        label_weight = self.batches.last_weight
        lw_global = label_weight.to(device) if label_weight is not None else None
        if ranks.distributed:  # every rank drew the same global batch; each trains on its slice
            y_global = y.to(device)
            for d in self.dropouts:
                d.global_batch = len(y)
            x, y = x[ranks.rank :: ranks.world_size], y[ranks.rank :: ranks.world_size]
            if depth is not None:
                depth = depth[ranks.rank :: ranks.world_size]
            if heading is not None:
                heading = heading[ranks.rank :: ranks.world_size]
            if label_weight is not None:
                label_weight = label_weight[ranks.rank :: ranks.world_size]
        x = normalise(x.to(device, non_blocking=True), self.mean, self.std)
        y = y.to(device, non_blocking=True)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last_3d)
        with torch.autocast(device.type, dtype=self.amp_dtype or torch.float32, enabled=self.amp_dtype is not None):
            inputs = (x,) if heading is None else (x, heading.to(device, non_blocking=True))
            logits, depth_pred = (
                self.model(*inputs, with_depth=True) if depth is not None else (self.model(*inputs), None)
            )
        if ranks.distributed:
            loss, share = rank_loss(
                logits,
                y,
                y_global,
                self.weights,
                ranks.world_size,
                label_weight.to(device) if label_weight is not None else None,
                lw_global,
            )
        else:
            # one process: the global batch is the batch (label weights: takeover files' passed ticks)
            loss = share = (
                F.cross_entropy(logits.float(), y, weight=self.weights)
                if lw_global is None
                else rank_loss(logits, y, y, self.weights, 1, lw_global, lw_global)[1]
            )
        if depth_pred is not None:
            # the auxiliary target: smooth L1 on log metres, a mean over this process's clips and bins
            # (under DDP each rank's slice mean; DDP averages the ranks' gradients)
            depth_loss = F.smooth_l1_loss(depth_pred.float(), depth.to(device, non_blocking=True))
            loss = loss + self.depth_weight * depth_loss
            self.run_depth_loss += depth_loss.item() * len(y)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        if self.lr_at is not None:
            for group in self.opt.param_groups:
                group["lr"] = self.lr_at(step)
        self.opt.step()
        self.run_loss += share.item() * (len(y_global) if ranks.distributed else len(y))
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
            "test/loss": test["loss"],
            "test/acc": test["acc"],
        }

    def reset_running(self) -> None:
        self.run_loss = self.run_correct = self.run_n = self.run_depth_loss = 0.0
        self.t_last = time.perf_counter()


def _log_and_save(
    out: Path,
    ck_path: Path,
    core,
    opt,
    cfg: Config,
    data_info: dict,
    metrics: list[dict],
    step: int,
    steps_per_epoch: int,
    compute: dict,
) -> None:
    """Append the metrics line, then save the checkpoint (and keep a copy with train.keep_checkpoints)."""
    last = metrics[-1]
    with open(out / METRICS, "a" if (out / METRICS).is_file() and len(metrics) > 1 else "w") as f:
        f.write(json.dumps(last) + "\n")
    # the checkpoint keeps what the seed reproduces; wall-clock timings stay in metrics.jsonl
    timeless = {k: v for k, v in last.items() if k not in ("time_s", "clips_per_s")}
    _save_checkpoint(ck_path, core, opt, cfg, data_info, step, step // steps_per_epoch, timeless, compute)
    if cfg.train.keep_checkpoints:  # for studies of offline accuracy against closed-loop success
        (out / KEPT_DIR).mkdir(exist_ok=True)
        write_bytes(out / KEPT_DIR / f"step_{step:07d}.pt", ck_path.read_bytes())


# metrics.jsonl's keys as TensorBoard tags, namespaced as the field's tools (SB3, LeRobot) namespace theirs
TENSORBOARD_TAGS = {
    "train/loss": "loss/train",
    "test/loss": "loss/test",
    "train/depth_loss": "loss/depth_train",
    "train/acc": "acc/train",
    "test/acc": "acc/test",
    "clips_per_s": "perf/clips_per_s",
    "time_s": "perf/time_s",
    "epoch": "progress/epoch",
}


class TensorBoard:
    """train.tensorboard: every metrics line also as TensorBoard scalars at its step, in ``<out>/tensorboard/``.
    The event files carry wall-clock times, so they are not part of the run's reproducible bytes (the
    manifest leaves them out); metrics.jsonl stays the record."""

    def __init__(self, folder: Path):
        try:
            from torch.utils.tensorboard import SummaryWriter  # the optional extra avoidcli[tensorboard]
        except ImportError as e:
            raise AvoidError(
                f"train.tensorboard: needs the tensorboard package ({e}); pip install "
                "'avoidcli[tensorboard]' or set train.tensorboard=false"
            ) from None
        self.writer = SummaryWriter(log_dir=str(folder))

    def log(self, line: dict) -> None:
        for key, tag in TENSORBOARD_TAGS.items():
            if line.get(key) is not None:
                self.writer.add_scalar(tag, float(line[key]), int(line["step"]))
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()


def _finish_output(out: Path, ck_path: Path, metrics: list[dict], data_info: dict, compute: dict) -> None:
    """metrics.jsonl whole (it was appended line by line), the curves, and the manifest last."""
    write_text(out / METRICS, "".join(json.dumps(m) + "\n" for m in metrics))
    if metrics:
        plot_curves(
            metrics,
            out / CURVES,
            f"{out.parent.name}/{out.name}  ({data_info['train_clips']} train / {data_info['test_clips']} test clips)",
        )
    write_json(
        out / TRAIN_MANIFEST,
        {
            "format": TRAIN_MANIFEST_FORMAT,
            "version": TRAIN_MANIFEST_VERSION,
            "compute": compute,
            "files": {
                p.name: sha256_file(p)
                for p in (ck_path, out / METRICS, out / CURVES, out / RESOLVED_CONFIG)
                if p.is_file()
            },
        },
    )


def _sum_over_ranks(*values: float) -> list[float]:
    import torch.distributed as dist  # torch takes a second to import; modules that only sometimes need it keep it here

    t = torch.tensor(values, dtype=torch.float64)
    if dist.get_backend() == "nccl":
        t = t.cuda()
    dist.all_reduce(t)
    return t.cpu().tolist()


def read_metrics(path: Path, up_to_step: int) -> list[dict]:
    """metrics.jsonl's lines up to a checkpoint's step. The file is appended line by line, so a
    run killed mid-write may leave its last line torn: that one line is dropped (its step is
    redone), a torn line anywhere else is an error."""
    lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    metrics = []
    for i, ln in enumerate(lines):
        try:
            metrics.append(loads_json(ln, path))
        except ValueError:
            if i == len(lines) - 1:
                break
            raise AvoidError(
                f"{path}: line {i + 1} is not JSON; delete the file and train again without --resume"
            ) from None
    return [m for m in metrics if isinstance(m, dict) and m.get("step", 0) <= up_to_step]
