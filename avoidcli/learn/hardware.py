"""Where and in what precision the network runs: device choice and autocast; and what decides a
network's bits on this machine (``numerics``, ``machine_info``), recorded beside every result."""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
import platform
import re
import sys
import tempfile
from pathlib import Path

import torch
import torch.nn.functional as F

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


@contextlib.contextmanager
def torch_threads(threads: int | None):
    """Run the block on ``threads`` torch CPU threads (None or 0: as it is), and put the process's
    count back after it: a stage that needs one thread for its arithmetic (a replay must compute
    what the flight computed) sets it for its own work, never for whoever called it."""
    before = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        if threads:
            torch.set_num_threads(before)


def buffers_kept() -> bool:
    """Whether this process has asked glibc to keep freed buffers (``keep_freed_buffers``)."""
    return _BUFFERS_KEPT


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


def cpu_bf16_training() -> bool:
    """Whether 'auto' trains in bf16 on this CPU: only where AMX runs it. With AVX-512 BF16 alone
    (AMD family 25 model 17, torch 2.13's oneDNN) the weight gradient of a 32-channel 3x3x3 conv3d in bf16
    came back non-finite in 6 of 20 calls, and training went NaN within 25 steps; capped at AVX2 it did not."""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return " amx_bf16" in flags


def autocast_dtype(precision: str, device: torch.device) -> torch.dtype | None:
    """The autocast dtype for ``precision`` on ``device``, or None for plain fp32."""
    if precision == "fp32":
        return None
    if device.type == "cuda":
        return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
    if precision == "bf16" or cpu_bf16_training():
        return torch.bfloat16
    return None  # 'auto' on a CPU without AMX: fp32 (cpu_bf16_training says why)


# ------------------------------------------------------------- what decided the bits
# The environment variables that cap the instruction set the CPU kernels use (oneDNN's convolutions,
# ATen's vectorised kernels) or pin MKL's code path: recorded when set, because they change results.
ISA_PINS = ("ONEDNN_MAX_CPU_ISA", "ATEN_CPU_CAPABILITY", "MKL_CBWR")
# the highest of these the CPU reports, in this order (from /proc/cpuinfo's flags)
_CPU_ISAS = (
    ("amx_bf16", "AMX"),
    ("avx512_bf16", "AVX512-BF16"),
    ("avx512f", "AVX512"),
    ("avx2", "AVX2"),
    ("sse4_1", "SSE4.1"),
)


@functools.lru_cache(maxsize=1)
def cpu_identity() -> dict:
    """The CPU by name and number: model name, vendor, family and model (a virtual machine may show
    only 'AMD EPYC'; the numbers still tell Zen 3 from Zen 4, Sapphire Rapids from Ice Lake), and
    the highest vector instruction set its flags report."""
    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            key = key.strip()
            if not key and fields:
                break  # the first processor's block is enough
            fields.setdefault(key, value.strip())
    except OSError:
        pass
    flags = set(fields.get("flags", "").split())
    isa = next((name for flag, name in _CPU_ISAS if flag in flags), platform.machine() or "unknown")
    ident = " ".join(f"{k} {fields[f]}" for k, f in (("family", "cpu family"), ("model", "model")) if f in fields)
    return {
        "model": fields.get("model name") or platform.processor() or platform.machine(),
        "id": f"{fields['vendor_id']} {ident}".strip() if "vendor_id" in fields else ident or None,
        "isa": isa,
    }


@functools.lru_cache(maxsize=1)
def onednn_isa() -> str:
    """The instruction set oneDNN's CPU kernels use in this process, as oneDNN itself reports it
    ('Intel AVX2', 'Intel AVX-512 with Intel AMX ...'): its verbose mode prints it, on the C side
    of standard output, which is caught here for one tiny convolution. 'unavailable' without oneDNN."""
    if not torch.backends.mkldnn.is_available():
        return "unavailable"
    fd = 1  # C's stdout, whatever Python's sys.stdout is now (pytest swaps it)
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with tempfile.TemporaryFile() as caught:
            os.dup2(caught.fileno(), fd)
            try:
                with torch.backends.mkldnn.verbose(torch.backends.mkldnn.VERBOSE_ON):
                    F.conv3d(torch.zeros(2, 1, 4, 4, 4), torch.zeros(2, 1, 3, 3, 3))
            finally:
                os.dup2(saved, fd)
            caught.seek(0)
            text = caught.read().decode(errors="replace")
    finally:
        os.close(saved)
    found = re.search(r"isa:([^\n]+)", text)
    # oneDNN prints its header once per process: after an earlier verbose run (ONEDNN_VERBOSE set) it is gone
    return found.group(1).strip() if found else "not reported (oneDNN's verbose header was printed earlier)"


def numerics(device: str | torch.device = "cpu", precision: str | None = None) -> dict:
    """What a network's numbers depend on besides its weights and inputs, for the record: the
    device, the precision it ran in, and on a CPU the processor, the instruction sets ATen and
    oneDNN chose for it, the intra-op thread count and any environment variable that pins them.
    Two machines with the same fields here gave the same bytes in our measurements; where any
    differs, the bytes may (README, 'Same seed, same bytes')."""
    kind = str(device).split(":")[0]
    out: dict = {"device": kind}
    if precision is not None:
        out["precision"] = precision
    if kind == "cuda":
        out["gpu"] = torch.cuda.get_device_name(torch.device(device).index or 0)
        return out
    cpu = cpu_identity()
    # 'cpu_model', not 'cpu': torch's pickler names each tensor's storage location with the interned string
    # 'cpu', and a key that is that same object is written as a back-reference, which a loaded copy is not
    # (re-saving a loaded checkpoint must give its bytes again)
    out.update(
        {
            "cpu_model": cpu["model"],
            "cpu_id": cpu["id"],
            "cpu_isa": cpu["isa"],
            "aten_isa": torch.backends.cpu.get_cpu_capability(),
            "onednn_isa": onednn_isa(),
            "threads": torch.get_num_threads(),
        }
    )
    pins = {k: os.environ[k] for k in ISA_PINS if os.environ.get(k)}
    if pins:
        out["pins"] = pins
    return out


def precision_name(amp_dtype: torch.dtype | None) -> str:
    """'fp32', 'bfloat16' or 'float16': the precision a network trained in (``autocast_dtype``'s choice)."""
    return str(amp_dtype).replace("torch.", "") if amp_dtype else "fp32"


def machine_info() -> dict:
    """What ran this, for a run's report: the CPU (``numerics``), its cores, the GPU (None without
    one), torch and Python."""
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    cpu = numerics("cpu")
    return {
        "cpu": cpu["cpu_model"],
        "cpu_id": cpu["cpu_id"],
        "cpu_isa": cpu["cpu_isa"],
        "cpu_capability": cpu["aten_isa"],
        "onednn_isa": cpu["onednn_isa"],
        "threads": cpu["threads"],
        **({"pins": cpu["pins"]} if "pins" in cpu else {}),
        "cores": os.cpu_count(),
        "gpu": gpu,
        "torch": torch.__version__,
        "python": platform.python_version(),
    }


def kernel_key(device: str) -> dict:
    """What a network's forward pass depends on besides its weights, for a reuse key: the device
    kind, and on a CPU the instruction sets ATen and oneDNN use (AVX2, AVX512, AMX ...)."""
    kind = str(device).split(":")[0]
    if kind != "cpu":
        return {"device": kind, "cpu_capability": None}
    return {"device": kind, "cpu_capability": torch.backends.cpu.get_cpu_capability(), "onednn_isa": onednn_isa()}
