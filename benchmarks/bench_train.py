"""Training throughput of `avoid train` against a plain fp32 PyTorch loop over the same model
and data, and the test accuracy each reaches after the same epochs."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from common import make_row
from fixtures import bench_config

from avoidcli.formats.clips import ClipData
from avoidcli.learn.batches import Batches, evaluate_clips
from avoidcli.learn.models import Paper3DCNN, normalise
from avoidcli.stages import gen_world, preprocess, record, train


def plain_loop(cfg, data: ClipData, epochs: int) -> tuple[float, float]:
    """The textbook loop: NCDHW fp32, no autocast, same batches, same seed."""
    torch.manual_seed(cfg.train.seed)
    model = Paper3DCNN(cfg.model, data.clip_length, data.image_size)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.train.lr)
    batches = Batches(data, seed=cfg.train.seed, batch_size=cfg.train.batch_size, flip=cfg.train.flip_augment)
    weights = train.class_weights(data.labels[data.clips("train")], cfg.train.class_weights)
    sample = np.asarray(data.frames[:20000], dtype=np.float64)
    mean, std = float(sample.mean()), float(sample.std() + 1e-6)
    n, t = 0, 0.0
    for step in range(epochs * batches.steps_per_epoch):
        t0 = time.perf_counter()  # wall time per step, data included, as train.run measures it
        x, y = batches.batch(step)
        loss = F.cross_entropy(model(normalise(x, mean, std)), y, weight=weights)
        opt.zero_grad()
        loss.backward()
        opt.step()
        t += time.perf_counter() - t0
        n += len(y)
    acc = evaluate_clips(model, batches, data.clips("test"), mean, std, torch.device("cpu"), None, False)["acc"]
    return n / t, acc


def run(quick: bool = False) -> list:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        epochs = 2 if quick else 3
        cfg = bench_config(
            tmp, f"record.episodes={12 if quick else 20}", f"train.epochs={epochs}", "train.eval_every=100000"
        )
        gen_world.run(cfg, tmp / "worlds", kinds=("train",), count=3, progress=False)
        record.run(cfg, tmp / "worlds", tmp / "demos", progress=False)
        preprocess.run(cfg, [tmp / "demos"], tmp / "clips", progress=False)
        data = ClipData(tmp / "clips")
        plain_cps, plain_acc = plain_loop(cfg, data, epochs)
        r = train.run(cfg, tmp / "clips", tmp / "train", progress=False)
        ours_cps, ours_acc = r["clips_per_s"], r["test/acc"]
    return [
        # the 2.5x bar was bf16 autocast against fp32 (issue 17, on AMX); in fp32 on both sides what is left is the
        # layout, the allocator, the pool order and the fused optimiser
        make_row(
            f"train, clips/s ({r['amp']}, channels-last; plain loop: fp32 NCDHW)",
            ours_cps,
            "plain fp32 PyTorch loop",
            plain_cps,
            "clips/s",
            ">= 2.5" if r["amp"] != "fp32" else ">= 1.2",
            "reference (another loop, not a limit); the limit is the step's convolutions' own rate, "
            "the row 'train step against its convolutions alone'",
        ),
        make_row(
            f"train, test accuracy after {epochs} epochs, %",
            100 * ours_acc,
            "plain fp32 loop",
            100 * plain_acc,
            "%",
            ">= 0.99",
            "the plain loop's accuracy: the same network and clips learn as well at best (one run's noise aside)",
            1.0,
        ),
    ]


if __name__ == "__main__":
    from common import print_table

    print_table(run())
