"""Where a training step's time goes: gather (the batch from the memory-mapped frames), normalise
and layout, forward, backward, optimiser; for the default 3D-CNN at the quick config's batch, in
fp32 and in bf16 autocast, eager and under torch.compile; with the model's FLOPs per clip and the
share of the CPU's bf16 peak a step reaches (issue 17; not part of make bench).

Run: .venv/bin/python benchmarks/probe_train_step.py [--steps 200] [--peak-gflops N]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fixtures import clip_data  # noqa: E402

from avoidcli.formats.clips import ClipData  # noqa: E402
from avoidcli.learn.batches import Batches  # noqa: E402
from avoidcli.learn.hardware import keep_freed_buffers  # noqa: E402
from avoidcli.learn.models import Paper3DCNN, normalise  # noqa: E402


def conv_macs(model: Paper3DCNN, t: int, h: int, w: int) -> int:
    """Multiply-accumulates of one clip's forward pass (convolutions and linear layers)."""
    macs, shape = 0, (t, h, w)
    for m in model.features:
        if isinstance(m, torch.nn.Conv3d):
            macs += m.out_channels * m.in_channels * 27 * shape[0] * shape[1] * shape[2]
        elif isinstance(m, torch.nn.MaxPool3d):
            shape = tuple(s // 2 for s in shape)
    for m in model.head:
        if isinstance(m, torch.nn.Linear):
            macs += m.in_features * m.out_features
    return macs


def profile(model, opt, batches: Batches, steps: int, bf16: bool, mean: float, std: float) -> dict:
    phases = dict.fromkeys(("gather", "normalise", "forward", "backward", "optimiser"), 0.0)
    for step in range(steps + 10):
        t0 = time.perf_counter()
        x, y = batches.batch(step)
        t1 = time.perf_counter()
        x = normalise(x, mean, std).contiguous(memory_format=torch.channels_last_3d)
        t2 = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            logits = model(x)
        loss = F.cross_entropy(logits.float(), y)
        t3 = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        t4 = time.perf_counter()
        opt.step()
        t5 = time.perf_counter()
        if step >= 10:  # the first steps warm up oneDNN's kernels (and compile)
            for k, a, b in (
                ("gather", t0, t1),
                ("normalise", t1, t2),
                ("forward", t2, t3),
                ("backward", t3, t4),
                ("optimiser", t4, t5),
            ):
                phases[k] += (b - a) * 1e3 / steps
    return phases


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument(
        "--peak-gflops",
        type=float,
        default=0.0,
        help="the CPU's bf16 peak for these threads (0: not stated, no share printed)",
    )
    ap.add_argument("--compile", action="store_true", help="also under torch.compile (inductor)")
    args = ap.parse_args()
    keep_freed_buffers()  # as train.run does on a CPU
    with tempfile.TemporaryDirectory() as tmp:
        cfg, clips_dir = clip_data(Path(tmp), 8)
        data = ClipData(clips_dir)
        variants = [
            ("fp32 eager", False, False, False),
            ("bf16 eager", True, False, False),
            ("bf16, conv1 fp32", True, False, True),
        ]  # train.first_conv_fp32
        if args.compile:
            variants += [("fp32 compiled", False, True, False), ("bf16 compiled", True, True, False)]
        base = Paper3DCNN(cfg.model, data.clip_length, data.image_size)
        macs = conv_macs(base, data.clip_length, *data.image_size)
        print(
            f"threads {torch.get_num_threads()}, batch {args.batch}; forward {macs / 1e6:.1f} M MACs per clip "
            f"({2 * macs / 1e6:.1f} MFLOP), a training step about 3x that: {6 * macs * args.batch / 1e9:.2f} GFLOP"
        )
        for name, bf16, compiled, first_fp32 in variants:
            torch.manual_seed(0)
            model = Paper3DCNN(cfg.model, data.clip_length, data.image_size).to(memory_format=torch.channels_last_3d)
            model.features[0].fp32_under_autocast = first_fp32
            opt = torch.optim.Adam(model.parameters(), lr=1e-3)
            run_model = torch.compile(model) if compiled else model
            batches = Batches(data, seed=0, batch_size=args.batch, flip=True)
            t = time.perf_counter()
            ph = profile(run_model, opt, batches, args.steps, bf16, 128.0, 50.0)
            total = sum(ph.values())
            gflops = 6 * macs * args.batch / (total / 1e3) / 1e9
            share = f", {100 * gflops / args.peak_gflops:.2f}% of peak" if args.peak_gflops else ""
            print(
                f"{name:16s} step {total:6.2f} ms ({args.batch / total * 1e3:7.0f} clips/s, {gflops:5.1f} "
                f"GFLOP/s{share}; "
                f"wall incl. warm-up {time.perf_counter() - t:5.1f} s): "
                + ", ".join(f"{k} {v:.2f}" for k, v in ph.items())
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
