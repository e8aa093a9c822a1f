"""The training step of `avoid train` against the step of issue 17's day, on the same clips.

Both run the default 3D-CNN at the quick config's batch (64), channels-last, on every core, the
batches gathered from the memory-mapped clips as train.run gathers them, in the precision the
built-in train.precision resolves to on this machine (fp32; bf16 autocast only where it is asked
for and the CPU has it natively: bfloat16 emulated on AVX2 is 10-15x slower), with its first_conv_fp32.
The step of issue 17's day is rebuilt here: each ReLU before its 2x2x2 pool (the paper's
order, which the network has since swapped for the equal pool-then-ReLU) and glibc's default
allocator (before ``keep_freed_buffers``). An allocator setting lasts for a process's life, so
each side is timed in a fresh interpreter, twice, alternately; a side's figure is its faster run.

Two rows: the processor's own instruction set, and the instruction set limited to AVX2
(ONEDNN_MAX_CPU_ISA=AVX2, ATEN_CPU_CAPABILITY=avx2: the kernels an AVX2-only processor such as
AMD Zen 3 gets, at this processor's clock). On an AVX2-only machine the two are the same kernels.

A third row sets the step against its bound: the step's own four convolutions, forward and
backward, at the shapes, layout and threads they run at in the step, timed alone on the same
inputs (``time_convs``; the first convolution's backward computes the weights' gradient only,
as in the step). A step is that plus the pools, ReLUs, the head, the loss, the gather and the
optimiser, so its rate can only approach the convolutions' own.

Run alone: .venv/bin/python benchmarks/bench_train_step.py [--quick]
"""

from __future__ import annotations

import json
import os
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


def time_steps(clips_dir: str, side: str, steps: int) -> dict:
    """Milliseconds per training step (data gather to optimiser step) of ``side`` ('ours' or 'day'),
    with the precision it ran in and the instruction set oneDNN used."""
    import torch
    import torch.nn.functional as F

    from avoidcli.config import Config
    from avoidcli.formats.clips import ClipData
    from avoidcli.learn.batches import Batches
    from avoidcli.learn.hardware import autocast_dtype, keep_freed_buffers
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
    batches = Batches(data, seed=0, batch_size=64, flip=True)
    amp = autocast_dtype(Config().train.precision, torch.device("cpu"))
    warm = 15  # oneDNN picks and caches its kernels in the first steps
    for step in range(warm + steps):
        if step == warm:
            t = time.perf_counter()
        x, y = batches.batch(step)
        x = normalise(x, 128.0, 50.0).contiguous(memory_format=torch.channels_last_3d)
        with torch.autocast("cpu", dtype=amp or torch.float32, enabled=amp is not None):
            loss = F.cross_entropy(model(x).float(), y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    from avoidcli.learn.hardware import numerics, precision_name

    n = numerics("cpu", precision_name(amp))
    return {"ms": (time.perf_counter() - t) / steps * 1e3, "precision": n["precision"], "isa": n["onednn_isa"]}


def time_convs(clips_dir: str, steps: int) -> dict:
    """Milliseconds per step of the step's convolutions alone: each of the network's Conv3d at the
    input shape it sees in the step (found by hooks on one real batch), forward then backward."""
    import torch

    from avoidcli.config import Config
    from avoidcli.formats.clips import ClipData
    from avoidcli.learn.batches import Batches
    from avoidcli.learn.hardware import keep_freed_buffers
    from avoidcli.learn.models import Conv3d, Paper3DCNN, normalise

    keep_freed_buffers()
    data = ClipData(clips_dir)
    torch.manual_seed(0)
    model = Paper3DCNN(Config().model, data.clip_length, data.image_size).to(memory_format=torch.channels_last_3d)
    convs = [m for m in model.modules() if isinstance(m, Conv3d)]
    shapes = {}

    def keep_shape(module, args, output) -> None:  # a hook that returns something replaces the output
        shapes.setdefault(module, tuple(args[0].shape))

    hooks = [c.register_forward_hook(keep_shape) for c in convs]
    x, _ = Batches(data, seed=0, batch_size=64, flip=True).batch(0)
    model(normalise(x, 128.0, 50.0).contiguous(memory_format=torch.channels_last_3d))
    for h in hooks:
        h.remove()
    inputs = []
    for k, c in enumerate(convs):
        inp = torch.randn(shapes[c]).contiguous(memory_format=torch.channels_last_3d)
        inputs.append(inp.requires_grad_(k > 0))  # the clip itself needs no gradient, as in the step
    warm = 15
    for step in range(warm + steps):
        if step == warm:
            t = time.perf_counter()
        for c, inp in zip(convs, inputs):
            out = c(inp)
            out.backward(torch.ones_like(out))
    return {"ms": (time.perf_counter() - t) / steps * 1e3}


# the environment that limits the kernels to AVX2 (oneDNN's convolutions, ATen's vectorised loops)
AVX2_ONLY = {"ONEDNN_MAX_CPU_ISA": "AVX2", "ATEN_CPU_CAPABILITY": "avx2"}


def run_side(side: str, clips_dir, steps: int, env: dict | None = None) -> dict:
    """One side's timing in a fresh interpreter (an allocator setting lasts for a process's life)."""
    out = subprocess.run(
        [sys.executable, __file__, "--side", side, "--clips", str(clips_dir), "--steps", str(steps)],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def run(quick: bool = False) -> list:
    from fixtures import clip_data

    steps = 60 if quick else 150
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        _, clips_dir = clip_data(Path(tmp), 8)
        for label, env in (("native instruction set", {}), ("instruction set limited to AVX2", AVX2_ONLY)):
            ms: dict[str, list[float]] = {"day": [], "ours": []}
            for _ in range(2):
                for side in ("day", "ours"):
                    got = run_side(side, clips_dir, steps, env)
                    ms[side].append(got["ms"])
            day, ours = min(ms["day"]), min(ms["ours"])
            if not env:  # the native step: the convolutions' row below sets it against its bound
                native_ours = ours
            # the bar: 2x was set for bf16 on AMX (issue 17); an fp32 step keeps the pool-order and allocator gains only
            rows.append(
                make_row(
                    f"train step, steps/s ({got['precision']}, batch 64, channels-last; {label}: oneDNN "
                    f"{got['isa']}; runs in ms: ours {', '.join(f'{m:.1f}' for m in ms['ours'])}, "
                    f"day {', '.join(f'{m:.1f}' for m in ms['day'])})",
                    1e3 / ours,
                    "the step of issue 17's day (ReLU before pool, default allocator)",
                    1e3 / day,
                    "steps/s",
                    ">= 2.0" if got["precision"] != "fp32" else ">= 1.1",
                    "reference (an older step, not a limit); the limit is the next row's: its convolutions alone",
                )
            )
        # the bound: the same step's convolutions alone, on the native instruction set (alternated with a step run)
        conv_ms, step_ms = [], [native_ours]
        for _ in range(2):
            for side in ("convs", "ours"):
                (conv_ms if side == "convs" else step_ms).append(run_side(side, clips_dir, steps)["ms"])
        rows.append(
            make_row(
                f"train step against its convolutions alone, steps/s (fp32, batch 64; runs in ms: step "
                f"{', '.join(f'{m:.1f}' for m in step_ms)}, convolutions {', '.join(f'{m:.1f}' for m in conv_ms)})",
                1e3 / min(step_ms),
                "the step's four convolutions alone, forward and backward",
                1e3 / min(conv_ms),
                "steps/s",
                ">= 0.7",
                "its convolutions' own rate: a step is those plus everything else",
                1.0,
            )
        )
    return rows


if __name__ == "__main__":
    if "--side" in sys.argv:
        args = dict(zip(sys.argv[1::2], sys.argv[2::2]))
        if args["--side"] == "convs":
            print(json.dumps(time_convs(args["--clips"], int(args["--steps"]))))
        else:
            print(json.dumps(time_steps(args["--clips"], args["--side"], int(args["--steps"]))))
    else:
        from common import print_table

        print_table(run(quick="--quick" in sys.argv))
