"""The training step of `avoid train` against the step of issue 17's day, on the same clips.

Both run the default 3D-CNN at the quick config's batch (64) in bf16 autocast, channels-last,
on every core, the batches gathered from the memory-mapped clips as train.run gathers them;
ours with the built-in train config's first_conv_fp32.
The step of issue 17's day is rebuilt here: each ReLU before its 2x2x2 pool (the paper's
order, which the network has since swapped for the equal pool-then-ReLU) and glibc's default
allocator (before ``keep_freed_buffers``). An allocator setting lasts for a process's life, so
each side is timed in a fresh interpreter, twice, alternately; a side's figure is its faster run.

Run alone: .venv/bin/python benchmarks/bench_train_step.py
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from common import make_row  # noqa: E402


def relu_before_pool(model):
    """The network with each ReLU moved back before its pool, as on issue 17's day (same weights)."""
    import torch.nn as nn

    layers = list(model.features)
    for i in range(len(layers) - 2):
        if isinstance(layers[i + 1], nn.MaxPool3d) and isinstance(layers[i + 2], nn.ReLU):
            layers[i + 1], layers[i + 2] = layers[i + 2], layers[i + 1]
    model.features = nn.Sequential(*layers)
    return model


def time_steps(clips_dir: str, side: str, steps: int) -> float:
    """Milliseconds per training step (data gather to optimiser step) of ``side``: 'ours' or 'day'."""
    import torch
    import torch.nn.functional as F

    from avoidcli.config import Config
    from avoidcli.formats.clips import ClipData
    from avoidcli.learn.batches import Batches
    from avoidcli.learn.hardware import keep_freed_buffers
    from avoidcli.learn.models import Conv3d, Paper3DCNN, normalise

    if side == "ours":
        keep_freed_buffers()  # as train.run does on a CPU
    data = ClipData(clips_dir)
    torch.manual_seed(0)
    model = Paper3DCNN(Config().model, data.clip_length, data.image_size)
    if side == "day":
        model = relu_before_pool(model)
    elif Config().train.first_conv_fp32:  # as train.run sets it from the config's default
        next(m for m in model.modules() if isinstance(m, Conv3d)).fp32_under_autocast = True
    model = model.to(memory_format=torch.channels_last_3d)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    batches = Batches(data, 0, 64, True)
    warm = 15  # oneDNN picks and caches its kernels in the first steps
    for step in range(warm + steps):
        if step == warm:
            t = time.perf_counter()
        x, y = batches.batch(step)
        x = normalise(x, 128.0, 50.0).contiguous(memory_format=torch.channels_last_3d)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            loss = F.cross_entropy(model(x).float(), y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return (time.perf_counter() - t) / steps * 1e3


def run(quick: bool = False) -> list:
    from fixtures import clip_data

    steps = 100 if quick else 250
    with tempfile.TemporaryDirectory() as tmp:
        _, clips_dir = clip_data(Path(tmp), 8)
        ms: dict[str, list[float]] = {"day": [], "ours": []}
        for _ in range(2):
            for side in ("day", "ours"):
                out = subprocess.run([sys.executable, __file__, "--side", side, "--clips", str(clips_dir),
                                      "--steps", str(steps)], check=True, capture_output=True, text=True).stdout
                ms[side].append(json.loads(out.strip().splitlines()[-1])["ms"])
    day, ours = min(ms["day"]), min(ms["ours"])
    return [make_row("train step, steps/s (bf16, batch 64, channels-last; runs in ms: "
                     f"ours {', '.join(f'{m:.1f}' for m in ms['ours'])}, day {', '.join(f'{m:.1f}' for m in ms['day'])})",
                     1e3 / ours, "the step of issue 17's day (ReLU before pool, default allocator)", 1e3 / day,
                     "steps/s", ">= 2.0")]


if __name__ == "__main__":
    if "--side" in sys.argv:
        args = dict(zip(sys.argv[1::2], sys.argv[2::2]))
        print(json.dumps({"ms": time_steps(args["--clips"], args["--side"], int(args["--steps"]))}))
    else:
        from common import print_table

        print_table(run())
