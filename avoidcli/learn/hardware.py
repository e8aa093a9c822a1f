"""Where and in what precision the network runs: device choice and autocast."""

from __future__ import annotations

import ctypes
import sys
from pathlib import Path

import torch

from avoidcli.errors import AvoidError


# ------------------------------------------------------------------- hardware
def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise AvoidError(f"device '{name}': CUDA is not available here; use --device cpu or auto")
    try:
        return torch.device(name)
    except RuntimeError:
        raise AvoidError(f"device '{name}' is not a torch device; use auto, cpu or cuda[:N]") from None


_BUFFERS_KEPT = False


def keep_freed_buffers() -> bool:
    """Have glibc's malloc keep freed large buffers in the process instead of handing their pages
    back to the kernel. A CPU training step allocates and frees the same activation buffers (8-17 MB
    at batch 64) every step; by default each comes back from mmap as fresh pages that fault in one
    by one when they are first written, which was about a quarter of the step (benchmarks/bench_train_step.py).
    Values are unchanged; the process keeps up to 128 MB of freed heap (bench_memory's training row
    stays within its bar). A no-op on other C libraries (macOS, musl), and once per process.
    Returns whether glibc took the settings."""
    global _BUFFERS_KEPT
    if _BUFFERS_KEPT or not sys.platform.startswith("linux"):
        return _BUFFERS_KEPT
    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3  # from glibc's malloc.h
    # buffers up to 32 MB come from the heap and stay there; larger ones (whole datasets) are still
    # mapped and given back when freed, so the process's peak memory does not grow with the data
    _BUFFERS_KEPT = bool(mallopt(m_mmap_threshold, 32 << 20) and mallopt(m_trim_threshold, 128 << 20))
    return _BUFFERS_KEPT


def cpu_has_native_bf16() -> bool:
    """AVX-512 BF16 or AMX: bfloat16 matmuls and convolutions run natively (oneDNN)."""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return any(f in flags for f in (" amx_bf16", " avx512_bf16"))


def autocast_dtype(precision: str, device: torch.device) -> torch.dtype | None:
    """The autocast dtype for ``precision`` on ``device``, or None for plain fp32."""
    if precision == "fp32":
        return None
    if device.type == "cuda":
        return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
    if precision == "bf16" or cpu_has_native_bf16():
        return torch.bfloat16
    return None  # 'auto' on a CPU without native bf16: fp32 is faster there
