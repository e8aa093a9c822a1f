"""What made a file: the code's commit and the machine."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path


def code_version() -> str:
    """The git commit of this code (with '+changes' when the tree differs from it), or 'unknown'."""
    try:
        def git(*args):
            return subprocess.run(["git", *args], capture_output=True, text=True, check=True,
                                  cwd=Path(__file__).parent).stdout.strip()
        return git("rev-parse", "--short", "HEAD") + ("+changes" if git("status", "--porcelain", "--untracked-files=no") else "")
    except Exception:
        return "unknown"


def machine_info() -> dict:
    """What ran this: CPU model, cores, GPU (None without one), torch and Python versions."""

    import torch  # torch takes a second to import; modules that only sometimes need it keep it here

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    return {"cpu": cpu, "cores": os.cpu_count(), "gpu": gpu, "torch": torch.__version__,
            "python": platform.python_version()}


def describe_machine(m: dict | None) -> str:
    if not m:
        return "not recorded"
    gpu = f"GPU {m['gpu']}" if m.get("gpu") else "no GPU"
    return f"{m['cpu']}, {m['cores']} CPU cores, {gpu}, torch {m['torch']}"
