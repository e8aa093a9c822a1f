"""Where and in what precision the network runs: device choice and autocast."""

from __future__ import annotations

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
