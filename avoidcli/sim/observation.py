"""The one copy of what the network sees: grayscale, resize and clip assembly, used by preprocess,
record (a network flying) and eval alike."""

from __future__ import annotations

from collections import deque

import cv2
import numpy as np


# ------------------------------------------------------------ shared transforms
def to_model_frames(rgb: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """RGB frames (..., H, W, 3) uint8 -> grayscale (..., h, w) uint8 at ``image_size`` (h, w)."""
    h, w = image_size
    flat = np.ascontiguousarray(rgb.reshape(-1, *rgb.shape[-3:]))
    n, H, W, _ = flat.shape
    if n == 0:
        return np.zeros((*rgb.shape[:-3], h, w), np.uint8)
    # one cvtColor call for the whole stack: frames stacked as one tall image
    grey = cv2.cvtColor(flat.reshape(n * H, W, 3), cv2.COLOR_RGB2GRAY).reshape(n, H, W)
    if (H, W) == (h, w):
        out = grey
    elif H % h == 0 and W % w == 0:
        # an integer factor: INTER_AREA averages whole blocks that never straddle two frames,
        # so one resize of the tall stacked image equals a resize per frame (tested)
        out = cv2.resize(grey.reshape(n * H, W), (w, n * h), interpolation=cv2.INTER_AREA).reshape(n, h, w)
    else:
        out = np.stack([cv2.resize(g, (w, h), interpolation=cv2.INTER_AREA) for g in grey])
    return out.reshape(*rgb.shape[:-3], h, w)


class ClipBuffer:
    """The last T model frames of a live flight, assembled exactly as ``clip_windows`` does."""

    def __init__(self, clip_length: int, image_size: tuple[int, int]):
        self.clip_length = clip_length
        self.image_size = image_size
        self.frames: deque[np.ndarray] = deque(maxlen=clip_length)

    def reset(self) -> None:
        self.frames.clear()

    def push(self, rgb: np.ndarray) -> np.ndarray:
        """Add a camera frame; return the current clip (T, h, w) uint8."""
        f = to_model_frames(rgb, self.image_size)
        if not self.frames:
            self.frames.extend([f] * self.clip_length)
        else:
            self.frames.append(f)
        return np.stack(self.frames)
