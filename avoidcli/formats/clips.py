"""Preprocess's output (avoid.clips): frames.npy, index.npz and meta.json, and the checked reader
ClipData that train, eval and the studies open."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from avoidcli.formats.header import read_stage_output
from avoidcli.util.fileio import check_file_hashes
from avoidcli.util.paths import CLIP_FRAMES, CLIP_INDEX, CLIP_META

CLIPS_FORMAT = "avoid.clips"


CLIPS_VERSION = 1  # written when the clips carry no extra per-frame arrays (the bytes of before)
CLIPS_VERSION_EXTRA = (
    2  # adds index.npz depth_scan (meta depth_bins), heading_rad (meta heading), flow_scan (meta flow_bins)
)


# ----------------------------------------------------------------- the dataset
class ClipData:
    """preprocess's output, opened for reading (frames memory-mapped)."""

    def __init__(self, folder: str | Path, verify: bool = True):
        folder = Path(folder)
        meta_path = folder / CLIP_META
        fix = f"run 'avoid preprocess --out {folder}' again"
        self.meta = read_stage_output(
            folder, CLIP_META, CLIPS_FORMAT, (CLIPS_VERSION, CLIPS_VERSION_EXTRA), "clips", "avoid preprocess", fix
        )
        if verify:  # one read of each file: cheap next to training on it
            check_file_hashes(folder, self.meta.get("files"), meta_path, fix)
        self.folder = folder
        self.frames = np.load(folder / CLIP_FRAMES, mmap_mode="r")
        with np.load(folder / CLIP_INDEX) as z:
            self.index = {k: z[k] for k in z.files}
        self.clip_length = int(self.meta["clip_length"])
        self.image_size = tuple(self.meta["image_size"])
        self.labels = self.index["labels"]
        # (F, depth_bins) float16 metres, the depth scan at each frame; None without preprocess.depth_bins
        self.depth = self.index.get("depth_scan")
        self.depth_bins = int(self.meta.get("depth_bins", 0))
        # (F, flow_bins) float16 pixels a tick, the flow scan at each frame; None without preprocess.flow_bins
        self.flow = self.index.get("flow_scan")
        self.flow_bins = int(self.meta.get("flow_bins", 0))
        # (F,) float32, the drone's heading at each frame (radians, 0 along the corridor, left positive);
        # None without preprocess.heading
        self.heading = self.index.get("heading_rad")
        # (F,) float32 loss weight of each frame's label (takeover files); None: every label weighs 1
        self.label_weight = self.index.get("label_weight")
        starts, lengths = self.index["episode_start"], self.index["episode_length"]
        self.frame_episode_start = np.repeat(starts, lengths)

    def clips(self, split: str) -> np.ndarray:
        return self.index[f"{split}_clips"]

    def windows(self, ends: np.ndarray) -> np.ndarray:
        return clip_windows(ends, self.frame_episode_start, self.clip_length)

    def batch(self, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clips (B, T, h, w) uint8 and labels (B,) for the clips ending at ``ends``."""
        return np.asarray(self.frames[self.windows(ends)]), self.labels[ends]


def clip_windows(ends: np.ndarray, frame_episode_start: np.ndarray, clip_length: int) -> np.ndarray:
    """Frame indices (C, T) of the clips ending at ``ends``, clamped at each episode's start."""
    ends = np.asarray(ends, dtype=np.int64)
    offsets = np.arange(-clip_length + 1, 1, dtype=np.int64)
    return np.maximum(ends[:, None] + offsets, frame_episode_start[ends][:, None])
