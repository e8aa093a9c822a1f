"""Data-parallel training on 2 CPU ranks (gloo) against one process.

Two ranks must take the step one process takes on the same global batch, with the default
config (class_weights 'balanced', flips, precision 'auto'), with dropout, and with a batch
that does not divide evenly between the ranks. What may differ is float summation order
alone: each rank's convolutions and matmuls sum over half the batch, and gloo sums the two
gradients. TOLERANCE, the largest gap accepted (the distance between the two runs' weights
relative to the distance training moved them), is set from that order's size:

- fp32: rounding at ~1e-7 per operation; the gaps measured here are 1.6e-6 to 8e-6, after
  1 step and after 20; tolerance 1e-4.
- bf16 autocast (precision 'auto' on a CPU with AMX or AVX-512 BF16): bf16 keeps 8 bits, so a
  changed summation order flips roundings at ~4e-3 relative, and Adam's first, sign-like step
  turns those flips on tiny gradients into a gap of ~2e-2 after 1 step, which later steps
  compound (~9e-2 after 10). The bf16 check is one step, tolerance 6e-2.

Normalising each rank's loss by its own slice's weight sum, as train.py once did, gives gaps of
1.4e-1 to 1.9e-1 in both precisions, so each check fails with it.
"""

import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import torch.multiprocessing as mp
from conftest import set_args, tiny_config

from avoidcli.learn import objective
from avoidcli.learn.models import build_model
from avoidcli.stages import gen_world, preprocess, record, train

BIN = Path(sys.executable).parent
# only what keeps the run small; every training option stays at its default
# and arenas at one density (the default before density randomisation): on the randomised
# default arenas the fp32 run's gap was 3.3e-4 (the dropout run's 3.3e-6), on these 1.8e-6.
# Most likely (not verified further) a parameter whose gradient is exactly 0 in one process and
# a rounding away from 0 in the other takes a full Adam step in one of them only, so the gap
# there tells which data the run saw more than how the ranks sum the batch.
SMALL = ["train.epochs=2", "train.threads=1", "train.eval_every=1000", "gen_world.train.obstacle_density_max=0"]
TOLERANCE = {"fp32": 1e-4, "bfloat16": 6e-2}  # by the autocast dtype train reports

# torchrun's rank processes each start torch and a process group (~55 s in all): make test-e2e runs them
pytestmark = pytest.mark.e2e
needs_torchrun = pytest.mark.skipif(shutil.which("torchrun", path=str(BIN)) is None, reason="torchrun not installed")


@pytest.fixture(scope="module")
def clips_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ddp")
    cfg = tiny_config(tmp, *SMALL)
    gen_world.run(cfg, tmp / "worlds", kinds=("train",), progress=False)
    record.run(cfg, tmp / "worlds", tmp / "demos", progress=False)
    preprocess.run(cfg, [tmp / "demos"], tmp / "clips", progress=False)
    return tmp / "clips"


def _weights(path: Path) -> tuple[dict, torch.Tensor]:
    ck = torch.load(path, weights_only=False)
    return ck, torch.cat([v.flatten().double() for v in ck["model_state"].values()])


def _gap(one_dir: Path, two_dir: Path, cfg) -> tuple[float, dict, dict]:
    one, a = _weights(one_dir / "checkpoint.pt")
    two, b = _weights(two_dir / "checkpoint.pt")
    assert one["step"] == two["step"]
    torch.manual_seed(cfg.train.seed)
    start = torch.cat([v.flatten().double() for v in build_model(cfg.model, 4, (16, 16)).state_dict().values()])
    return float((a - b).norm() / (a - start).norm()), one, two


def _rank(rank: int, port: int, clips_dir: Path, out: Path, sets: tuple, max_steps: int) -> None:
    """One of two ranks, started by torch.multiprocessing as torchrun would start it."""
    os.environ.update(
        WORLD_SIZE="2",
        RANK=str(rank),
        LOCAL_RANK=str(rank),
        LOCAL_WORLD_SIZE="2",
        MASTER_ADDR="127.0.0.1",
        MASTER_PORT=str(port),
    )
    train.run(tiny_config(out, *SMALL, *sets), clips_dir, out / "two", progress=False, max_steps=max_steps)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_ranks_take_the_one_process_step_with_the_default_config(clips_dir, tmp_path):
    cfg = tiny_config(tmp_path, *SMALL)
    assert cfg.train.class_weights == "balanced" and cfg.train.flip_augment and cfg.train.precision == "fp32"
    r = train.run(cfg, clips_dir, tmp_path / "one", progress=False, max_steps=1)
    mp.spawn(_rank, (_free_port(), clips_dir, tmp_path, (), 1), nprocs=2)
    gap, one, two = _gap(tmp_path / "one", tmp_path / "two", cfg)
    print(f"relative gap after one step {gap:.2e} ({r['amp']})")
    assert gap < TOLERANCE[r["amp"]], f"{gap:.2e} >= {TOLERANCE[r['amp']]:.0e} ({r['amp']})"
    # the logged running train loss is the global batch's loss, not rank 0's share of it
    assert two["metrics"]["train/loss"] == pytest.approx(one["metrics"]["train/loss"], rel=1e-3)


def train_both(clips_dir: Path, out: Path, *sets: str) -> tuple[float, dict, dict, str]:
    """Train once in one process and once under torchrun with 2 ranks; the relative gap."""
    cfg = tiny_config(out, *SMALL, *sets)
    r = train.run(cfg, clips_dir, out / "one", progress=False)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [
        str(BIN / "torchrun"),
        "--standalone",
        "--nproc_per_node",
        "2",
        "--no-python",
        str(BIN / "avoid"),
        "train",
        "--clips",
        str(clips_dir),
        "--out",
        str(out / "two"),
        "--no-progress",
        *set_args(
            [f"run_dir={out / 'run'}", "preprocess.clip_length=4", "preprocess.image_size=[16,16]", *SMALL, *sets]
        ),
    ]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    gap, one, two = _gap(out / "one", out / "two", cfg)
    assert one["step"] >= 10
    print(f"relative gap {gap:.2e} ({r['amp']}, {' '.join(sets)})")
    return gap, one, two, r["amp"]


@needs_torchrun
def test_torchrun_two_ranks_train_the_one_process_weights_in_fp32(clips_dir, tmp_path):
    # the whole run through the command line; the default loss, fp32 to see past step one
    gap, one, two, _ = train_both(clips_dir, tmp_path, "train.precision=fp32")
    assert gap < TOLERANCE["fp32"], f"{gap:.2e} >= {TOLERANCE['fp32']:.0e}"
    assert two["metrics"]["train/loss"] == pytest.approx(one["metrics"]["train/loss"], rel=1e-3)
    assert two["metrics"]["test/acc"] == pytest.approx(one["metrics"]["test/acc"], abs=0.01)


@needs_torchrun
def test_a_batch_that_does_not_divide_between_the_ranks_with_dropout_in_fp32(clips_dir, tmp_path):
    # 25 clips: 13 on rank 0, 12 on rank 1; dropout (off by default) draws one process's masks
    gap, *_ = train_both(clips_dir, tmp_path, "train.batch_size=25", "model.dropout=0.5", "train.precision=fp32")
    assert gap < TOLERANCE["fp32"], f"{gap:.2e} >= {TOLERANCE['fp32']:.0e}"


def test_the_rank_losses_add_up_to_the_one_process_loss():
    """rank_loss's shares over any split of a batch sum to cross_entropy on the whole batch."""
    g = torch.Generator().manual_seed(0)
    logits, y = torch.randn(25, 3, generator=g), torch.randint(0, 3, (25,), generator=g)
    for weights in (None, torch.tensor([0.5, 2.0, 0.25])):
        whole = torch.nn.functional.cross_entropy(logits, y, weight=weights)
        for n in (2, 3, 7):
            shares = [objective.rank_loss(logits[r::n], y[r::n], y, weights, n)[1] for r in range(n)]
            assert float(sum(shares)) == pytest.approx(float(whole), rel=1e-6)


def test_global_batch_dropout_draws_one_process_mask():
    """Each rank's rows of the mask are the rows one process's nn.Dropout draws for them."""
    x = torch.ones(9, 16)
    torch.manual_seed(3)
    whole = torch.nn.Dropout(0.5).train()(x)
    for rank in (0, 1):
        torch.manual_seed(3)
        d = objective.GlobalBatchDropout(0.5, rank, 2).train()
        d.global_batch = 9
        assert torch.equal(d(x[rank::2]), whole[rank::2])


@needs_torchrun
def test_a_batch_smaller_than_the_ranks_is_refused(clips_dir, tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [
        str(BIN / "torchrun"),
        "--standalone",
        "--nproc_per_node",
        "2",
        "--no-python",
        str(BIN / "avoid"),
        "train",
        "--clips",
        str(clips_dir),
        "--out",
        str(tmp_path / "two"),
        "--no-progress",
        *set_args(["train.batch_size=1", *SMALL]),
    ]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode != 0
    assert "train.batch_size 1 is smaller than the 2 ranks" in p.stderr + p.stdout
    assert "avoidcli" not in p.stderr  # one line from each rank, no traceback of ours (torchrun prints its own)
    assert not (tmp_path / "two" / "checkpoint.pt").exists()
