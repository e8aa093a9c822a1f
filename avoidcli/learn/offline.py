"""Offline accuracy: a checkpoint's accuracy, loss and confusion on preprocess's splits, next to the
paper's (81% test, 96% train). A diagnostic: a network can score well here and crash in closed loop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from avoidcli import CLASS_NAMES
from avoidcli.formats.checkpoint import check_compatible, load_checkpoint
from avoidcli.formats.clips import ClipData
from avoidcli.learn.batches import Batches, evaluate_clips
from avoidcli.learn.hardware import resolve_device
from avoidcli.learn.models import model_from_checkpoint

PAPER_ACCURACY = {"train": 0.96, "test": 0.81}


def offline_accuracy(
    checkpoint_path, clips_dir, device: str, splits: tuple[str, ...] = ("test", "train"), train_sample: int = 0
) -> dict:
    """Accuracy, loss and confusion on preprocess's splits. ``train_sample`` > 0: the train split's figures
    from a seeded sample of that many of its clips (all when it holds fewer): the train split of DAgger's
    aggregated data grows to tens of thousands of clips, and its accuracy is a diagnostic; the test split
    is always whole."""

    ck = load_checkpoint(checkpoint_path)
    data = ClipData(clips_dir)
    check_compatible(ck, {"clip_length": data.clip_length, "image_size": list(data.image_size)}, Path(checkpoint_path))
    dev = resolve_device(device)
    model = model_from_checkpoint(ck)
    # in the network's own layout (channels-last 3D for the 3D-CNN): oneDNN's fast convolutions,
    # 1.9x the clips per second of the default layout, in fp32 as the network flies
    channels_last = model.memory_format is torch.channels_last_3d  # every model names its layout
    model = model.to(dev, memory_format=torch.channels_last_3d) if channels_last else model.to(dev)
    batches = Batches(data, seed=0, batch_size=256, flip=False)
    out = {}
    for split in splits:
        clips = data.clips(split)
        of = len(clips)
        if split == "train" and 0 < train_sample < of:  # a fixed seed: the same sample for the same clips
            clips = np.sort(np.random.default_rng([0, 26]).choice(clips, train_sample, replace=False))
        r = evaluate_clips(
            model,
            batches,
            clips,
            ck["data"]["norm_mean"],
            ck["data"]["norm_std"],
            dev,
            None,
            channels_last,
            batch_size=64,
        )  # 64: the fastest on CPU (cache-sized), measured
        out[split] = {
            "accuracy": r["acc"],
            "loss": r["loss"],
            "clips": r["n"],
            "confusion": r["confusion"],
            "paper_accuracy": PAPER_ACCURACY[split],
            **({"sampled_from": of} if r["n"] < of else {}),
        }
    out["clips_dir"] = str(clips_dir)
    out["class_names"] = list(CLASS_NAMES)
    return out
