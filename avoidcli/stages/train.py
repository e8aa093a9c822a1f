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
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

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
from avoidcli.learn.batches import Batches
from avoidcli.learn.hardware import autocast_dtype, keep_freed_buffers, numerics, precision_name
from avoidcli.learn.models import Conv3d, build_model, model_source
from avoidcli.learn.objective import class_weights, frame_statistics, lr_schedule, shard_dropout
from avoidcli.learn.ranks import Ranks, end_ranks, start_ranks, sum_over_ranks
from avoidcli.learn.train_log import TensorBoard, plot_curves, read_metrics
from avoidcli.learn.train_loop import TrainLoop
from avoidcli.util.fileio import remove_stale_temps, sha256_file, torch_bytes, write_bytes, write_json, write_text
from avoidcli.util.paths import CHECKPOINT, CLIP_META, CURVES, KEPT_DIR, METRICS, RESOLVED_CONFIG, TENSORBOARD_DIR

# ---------------------------------------------------------------------- plots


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
    cfg: Config, clips_dir: str | Path, out: str | Path, resume: bool = False, progress: bool = True, max_steps=None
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
    ranks = start_ranks(tc)
    amp_dtype = autocast_dtype(tc.precision, ranks.device)
    compute = numerics(ranks.device, precision_name(amp_dtype))  # train.precision 'auto' resolved, for the record
    torch.manual_seed(tc.seed)
    np.random.seed(tc.seed % 2**32)

    batches, mean, std, data_info, weights = _training_data(data, clips_dir, tc, ranks)

    # the model (its weights drawn from the seed), the optimiser, and where a resumed run stood
    core, model, opt, dropouts, step, metrics = _prepare_model(cfg, data, ranks, data_info, resume, out)
    total_steps = tc.epochs * batches.steps_per_epoch
    stop = min(total_steps, max_steps) if max_steps is not None else total_steps
    if ranks.is_writer:
        _prepare_output(out, cfg)

    # the loop: a step, and every eval_every steps a metrics line and a checkpoint
    resumed_from = step  # 0 for a fresh run; a resumed one takes only the steps after its checkpoint's
    if ranks.device.type == "cpu":  # from here on, each step's buffers reuse the last step's pages; the
        keep_freed_buffers()  # data's one-off arrays above were given back as they were freed
    loop = TrainLoop(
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
        flow_weight=tc.flow_weight,
        lr_at=lr_schedule(tc.lr, tc.lr_schedule, total_steps),
    )
    record = _Record(out, cfg, data_info, compute, metrics)
    step = _run_steps(loop, record, data, step, stop, total_steps, progress)
    if ranks.distributed:
        end_ranks()
        if not ranks.is_writer:
            return {"steps": step, "rank": ranks.rank, "resumed_from_step": resumed_from}
    _finish_output(out, out / CHECKPOINT, metrics, data_info, compute)
    return _final_line(metrics, step, total_steps, resumed_from, out, amp_dtype, ranks, compute, data_info)


def _training_data(data: ClipData, clips_dir, tc, ranks: Ranks):
    """The batches, the normalisation statistics and the class weights, from the training split only
    (none of them draws from torch's generator: the weights drawn next are the seed's)."""
    batches = Batches(data, seed=tc.seed, batch_size=tc.batch_size, flip=tc.flip_augment, photometric=tc.photometric)
    mean, std = frame_statistics(data.frames, np.unique(data.windows(data.clips("train"))))
    data_info = _data_info(
        data,
        clips_dir,
        mean,
        std,
        data.depth_bins if tc.depth_weight > 0 else 0,
        data.flow_bins if tc.flow_weight > 0 else 0,
    )
    weights = class_weights(data.labels[data.clips("train")], tc.class_weights)
    return batches, mean, std, data_info, weights.to(ranks.device) if weights is not None else None


def _final_line(metrics, step, total_steps, resumed_from, out: Path, amp_dtype, ranks, compute, data_info) -> dict:
    """What ``run`` returns: the last metrics line, the steps taken, and where and how it trained."""
    return {
        **(metrics[-1] if metrics else {}),
        "steps": step,
        "total_steps": total_steps,
        "resumed_from_step": resumed_from,
        "steps_run": step - resumed_from,
        "checkpoint": str(out / CHECKPOINT),
        "amp": precision_name(amp_dtype),
        "device": str(ranks.device),
        "compute": compute,
        "train_clips": data_info["train_clips"],
        "test_clips": data_info["test_clips"],
    }


def _prepare_model(cfg: Config, data: ClipData, ranks: Ranks, data_info: dict, resume: bool, out: Path):
    """The network (its weights drawn from the seed, or restored), its optimiser and dropouts, in the
    layout and precision it trains in, wrapped for data parallelism where it runs on several ranks;
    and the step and metric lines a resumed run starts from."""
    tc = cfg.train
    core, opt, dropouts = _model_and_optimiser(
        cfg, data, ranks, data_info.get("depth_bins", 0), data_info.get("flow_bins", 0)
    )
    step, metrics = _restore(core, opt, tc, resume, out / CHECKPOINT, out, data_info, cfg.model)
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
    return core, model, opt, dropouts, step, metrics


@dataclass
class _Record:
    """What a training run writes as it goes (the writer rank only): metric lines, checkpoints, TensorBoard."""

    out: Path
    cfg: Config
    data_info: dict
    compute: dict
    metrics: list


def _run_steps(loop, record: _Record, data: ClipData, step: int, stop: int, total_steps: int, progress: bool) -> int:
    """Steps from ``step`` to ``stop``; every ``eval_every`` steps (and at the end) a metrics line, a
    checkpoint and the TensorBoard scalars. Returns the step reached."""
    from tqdm import tqdm  # only long loops show progress

    tc, ranks, out = record.cfg.train, loop.ranks, record.out
    eval_every = tc.eval_every or max(1, total_steps // 5)
    test_all, test_ends = _test_clips(data, tc)
    bar = tqdm(total=stop, initial=step, desc="train", unit="step", disable=not progress or not ranks.is_writer)
    board = TensorBoard(out / TENSORBOARD_DIR) if tc.tensorboard and ranks.is_writer else None
    while step < stop:
        loop.step(step)
        step += 1
        bar.update()
        if step % eval_every == 0 or step == stop:
            if ranks.distributed:  # the running train metrics of the global batches, as one process logs them
                loop.run_loss, loop.run_correct, loop.run_n = sum_over_ranks(
                    loop.run_loss, loop.run_correct, loop.run_n
                )
            if ranks.is_writer:
                last = loop.evaluate(step, test_all if step == stop else test_ends)
                record.metrics.append(last)
                _log_and_save(
                    out,
                    out / CHECKPOINT,
                    loop.core,
                    loop.opt,
                    record.cfg,
                    record.data_info,
                    record.metrics,
                    step,
                    loop.batches.steps_per_epoch,
                    record.compute,
                )
                if board is not None:
                    board.log(last)
                bar.set_postfix(loss=f"{last['train/loss']:.3f}", test_acc=f"{last['test/acc']:.3f}")
            loop.reset_running()
    bar.close()
    if board is not None:
        board.close()
    return step


def _data_info(data: ClipData, clips_dir, mean: float, std: float, depth_bins: int = 0, flow_bins: int = 0) -> dict:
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
        **({"flow_bins": data.flow_bins} if flow_bins else {}),  # the motion head's (train.flow_weight)
    }


def _model_and_optimiser(cfg: Config, data: ClipData, ranks: Ranks, depth_bins: int, flow_bins: int = 0):
    tc = cfg.train
    if tc.flow_weight > 0 and data.flow is None:
        raise AvoidError(
            f"train.flow_weight={tc.flow_weight} needs flow targets, and {data.folder} has none; record with "
            "record.flow_scan=true and preprocess with preprocess.flow_bins=16 (say), or set train.flow_weight=0"
        )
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
    model = build_model(cfg.model, data.clip_length, data.image_size, depth_bins=depth_bins, flow_bins=flow_bins)
    model = model.to(ranks.device)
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
    for head, what in (("depth", "a depth head"), ("flow", "a motion head")):
        theirs, ours = ck["data"].get(f"{head}_bins", 0), data_info.get(f"{head}_bins", 0)
        if theirs != ours:
            raise AvoidError(
                f"{path}: checkpoint has {what} of {theirs} bins, this training {ours} (0: none); match "
                f"train.{head}_weight and preprocess.{head}_bins to the checkpoint's, or train a new one"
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
