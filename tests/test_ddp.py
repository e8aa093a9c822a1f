"""Data-parallel training with torchrun (2 CPU processes, gloo) against one process."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from avoidcli import clips, gen_world, record, train
from conftest import tiny_config

BIN = Path(sys.executable).parent
SETS = ["train.epochs=1", "train.batch_size=32", "train.threads=1", "train.precision=fp32",
        "train.class_weights=none", "train.eval_every=1000", "train.channels_last=false"]


def train_init(cfg):
    from avoidcli.models import Paper3DCNN

    torch.manual_seed(cfg.train.seed)
    return Paper3DCNN(cfg.model, 4, (16, 16)).state_dict()


@pytest.mark.skipif(shutil.which("torchrun", path=str(BIN)) is None, reason="torchrun not installed")
def test_torchrun_two_processes_match_one(tmp_path):
    cfg = tiny_config(tmp_path, *SETS)
    gen_world.run(cfg, tmp_path / "worlds", kinds=("train",), progress=False)
    record.run(cfg, tmp_path / "worlds", tmp_path / "demos", progress=False)
    clips.run(cfg, [tmp_path / "demos"], tmp_path / "clips", progress=False)
    train.run(cfg, tmp_path / "clips", tmp_path / "one", progress=False)

    sets = []
    for s in ["preprocess.clip_length=4", "preprocess.image_size=[16,16]", *SETS]:
        sets += ["--set", s]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [str(BIN / "torchrun"), "--standalone", "--nproc_per_node", "2", "--no-python", str(BIN / "avoid"),
           "train", "--clips", str(tmp_path / "clips"), "--out", str(tmp_path / "two"), "--no-progress", *sets]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]

    one = torch.load(tmp_path / "one" / "checkpoint.pt", weights_only=False)
    two = torch.load(tmp_path / "two" / "checkpoint.pt", weights_only=False)
    assert one["step"] == two["step"]
    a = torch.cat([v.flatten() for v in one["model_state"].values()])
    b = torch.cat([v.flatten() for v in two["model_state"].values()])
    start = torch.cat([v.flatten() for v in train_init(cfg).values()])
    # The same steps on the same global batches: equal up to float summation order, which
    # Adam can amplify on near-zero gradients. Both moved far from the initial weights, and
    # to nearly the same place.
    moved = (a - start).norm()
    print("relative gap", float((a - b).norm() / moved))
    assert (a - b).norm() < 0.05 * moved
    assert abs(one["metrics"]["test/acc"] - two["metrics"]["test/acc"]) <= 0.02
