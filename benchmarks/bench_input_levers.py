"""What each of issue 44's input levers costs, against the paper's network in the same run.

For each lever (frame differences, a strided 22-frame clip, both, 64x64 frames, the privileged flow
image beside each frame, a GRU over 22 frames) two figures beside
the paper's 3D-CNN on 8 frames of 32x32, each the same run's: the training step (forward, backward
and Adam at the quick config's batch of 64, channels-last, fp32) and the decisions per second of a
lockstep eval's batched forward pass (23 worlds at once, as make demo's eval flies them, no grad).
The network's own work only: the clips are random tensors of the lever's shape, so the rows say
what the network costs, not the data gather (a 22-frame clip gathers 2.75 times the bytes of an
8-frame one; benchmarks/bench_train.py times the whole of training). No target: a lever's cost is
a fact to weigh against what it buys on the validation seeds (docs/ablation-motion.md).

Run alone: .venv/bin/python benchmarks/bench_input_levers.py [--quick]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import make_row  # noqa: E402

# (label, model fields, clip length, image size)
PAPER = ("the paper's network (8 frames of 32x32)", {}, 8, (32, 32))
LEVERS = [
    ("frame differences at lags 2 and 4", {"motion_lags": (2, 4)}, 8, (32, 32)),
    ("a 22-frame clip read every third frame", {"frame_stride": 3}, 22, (32, 32)),
    ("both (differences at lags 1 and 3, then the stride)", {"frame_stride": 3, "motion_lags": (1, 3)}, 22, (32, 32)),
    ("64x64 frames", {}, 8, (64, 64)),
    # the diagnostic (sim.privileged_flow, never shipped): the flow image beside each frame
    ("the privileged flow beside each frame (32x64)", {}, 8, (32, 64)),
    # the recurrent lever: a 2D-CNN per frame, a GRU over 22 of them (model.kind cnn_gru)
    ("a GRU over 22 frames", {"kind": "cnn_gru"}, 22, (32, 32)),
]
EVAL_WORLDS = 23  # make demo's eval: 20 unseen and 3 canonical worlds, one batched forward pass a tick


def measure(fields: dict, clip_length: int, image_size: tuple[int, int], steps: int) -> tuple[float, float]:
    """(training steps per second, decisions per second) of the 3D-CNN with ``fields``."""
    import torch
    import torch.nn.functional as F

    from avoidcli.config import ModelConfig
    from avoidcli.learn.models import build_model

    torch.manual_seed(0)
    model = build_model(ModelConfig(**fields), clip_length, image_size)
    layout = torch.channels_last_3d if model.memory_format is torch.channels_last_3d else torch.contiguous_format
    model = model.to(memory_format=model.memory_format)  # each family's own layout, as training takes it
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    x = torch.randn(64, 1, clip_length, *image_size).contiguous(memory_format=layout)
    y = torch.randint(0, 3, (64,))
    warm = 10  # oneDNN picks and caches its kernels in the first steps
    for step in range(warm + steps):
        if step == warm:
            t = time.perf_counter()
        loss = F.cross_entropy(model(x), y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    train = steps / (time.perf_counter() - t)
    model.eval()
    ticks = torch.randn(EVAL_WORLDS, 1, clip_length, *image_size).contiguous(memory_format=layout)
    with torch.no_grad():
        for _ in range(warm):
            model(ticks)
        n = steps * 4
        t = time.perf_counter()
        for _ in range(n):
            model(ticks)
        decide = n * EVAL_WORLDS / (time.perf_counter() - t)
    return train, decide


def run(quick: bool = False) -> list:
    steps = 20 if quick else 60
    measure(*PAPER[1:], steps)  # the process's first network warms its allocator and thread pool: not a figure
    paper_train, paper_decide = measure(*PAPER[1:], steps)
    rows = []
    for label, fields, clip_length, image_size in LEVERS:
        train, decide = measure(fields, clip_length, image_size, steps)
        rows.append(make_row(f"input lever, training step: {label}", train, PAPER[0], paper_train, "steps/s", None))
        rows.append(
            make_row(
                f"input lever, eval decisions ({EVAL_WORLDS} worlds a forward pass): {label}",
                decide,
                PAPER[0],
                paper_decide,
                "decisions/s",
                None,
            )
        )
    return rows


if __name__ == "__main__":
    from common import print_table

    print_table(run(quick="--quick" in sys.argv))
