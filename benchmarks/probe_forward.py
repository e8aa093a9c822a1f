"""Forward-pass cost per clip of the default 3D-CNN at batch 1 and 32, on 1 and 2 threads, in
each layout and precision: what batching can save in lockstep evaluation (the bound noted in
the README's benchmark section; not part of make bench).

Run: .venv/bin/python benchmarks/probe_forward.py
"""

from __future__ import annotations

import time

import torch

from avoidcli.config import Config
from avoidcli.learn.models import Paper3DCNN


def ms_per_clip(model, batch: int, bf16: bool, channels_last: bool, steps: int = 200) -> float:
    x = torch.randn(batch, 1, 8, 32, 32)
    fmt = torch.channels_last_3d if channels_last else torch.contiguous_format
    model = model.to(memory_format=fmt)
    x = x.contiguous(memory_format=fmt)
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        for _ in range(20):
            model(x)
        t = time.perf_counter()
        for _ in range(steps):
            model(x)
    return (time.perf_counter() - t) / steps / batch * 1e3


if __name__ == "__main__":
    model = Paper3DCNN(Config().model, 8, (32, 32)).eval()
    for threads in (1, 2):
        torch.set_num_threads(threads)
        for batch in (1, 32):
            cells = [
                f"{name} {ms_per_clip(model, batch, bf16, cl):.3f}"
                for name, bf16, cl in (
                    ("fp32", False, False),
                    ("fp32 cl", False, True),
                    ("bf16", True, False),
                    ("bf16 cl", True, True),
                )
            ]
            print(f"threads {threads}, batch {batch:2d}: " + ", ".join(cells) + " ms/clip")
