"""Memory of preprocess and train: it must not grow with the dataset (frames are memory-mapped).

Each stage runs in its own process while a thread samples the process's anonymous resident
memory (``RssAnon`` in /proc/PID/status: what the process itself allocated; the pages of a
memory-mapped file are the kernel's cache, counted apart as ``RssFile``). The same stage runs
on a small dataset and on one 16 times larger (the small one's episodes, each listed 16 times
under new names: real episodes, so real work); the ratio of the two peaks is the figure.

    python benchmarks/bench_memory.py                              # as in make bench
    python benchmarks/bench_memory.py --demos runs/paper/bc/demos --config configs/paper.yaml
                                                                   # one dataset: its peaks in MB
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from common import make_row

STAGE = {
    "preprocess": "from avoidcli.stages import preprocess; "
    "preprocess.run(cfg, [sys.argv[1]], sys.argv[2], progress=False)",
    # one epoch's worth of steps at most: the data is all mapped, and memory would show its growth at once
    "train": "from avoidcli.stages import train; "
    "train.run(cfg, sys.argv[2], sys.argv[3], progress=False, max_steps=300)",
}


def _status_kb(pid: int, field: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    return 0


def peak_memory_mb(script: str, config: str | None, *args: str) -> tuple[float, float]:
    """Peak RssAnon and RssFile (MB) of ``script`` run with ``args`` in a fresh Python process."""
    code = (
        f"import sys; from avoidcli.config import load_config; cfg = load_config({config!r}, "
        "['train.threads=2', 'train.eval_every=100000', 'train.epochs=1']); " + script
    )
    proc = subprocess.Popen([sys.executable, "-c", code, *args])
    peaks = [0, 0]

    def sample():
        while proc.poll() is None:
            try:
                peaks[0] = max(peaks[0], _status_kb(proc.pid, "RssAnon"))
                peaks[1] = max(peaks[1], _status_kb(proc.pid, "RssFile"))
            except (OSError, ValueError):
                pass
            time.sleep(0.01)

    t = threading.Thread(target=sample)
    t.start()
    proc.wait()
    t.join()
    if proc.returncode != 0:
        raise SystemExit(f"bench_memory: the stage failed ({proc.returncode})")
    return peaks[0] / 1024, peaks[1] / 1024


def replicate(demos: Path, out: Path, times: int) -> int:
    """A demonstrations folder listing each episode of ``demos`` ``times`` times; returns frames."""
    m = json.loads((demos / "manifest.json").read_text())
    out.mkdir(parents=True)
    rows = []
    for _ in range(times):
        for e in m["episodes"]:
            name = f"episode_{len(rows):05d}.npz"
            (out / name).symlink_to((demos / e["file"]).resolve())
            rows.append({**e, "index": len(rows), "file": name})
    (out / "manifest.json").write_text(json.dumps({**m, "episodes": rows}))
    return sum(e["length"] for e in rows)


def measure(demos: Path, tmp: Path, config: str | None = None) -> dict:
    out = {}
    out["preprocess"] = peak_memory_mb(STAGE["preprocess"], config, str(demos), str(tmp / "clips"))
    out["train"] = peak_memory_mb(STAGE["train"], config, "", str(tmp / "clips"), str(tmp / "train"))
    shutil.rmtree(tmp / "clips")
    shutil.rmtree(tmp / "train")
    return out


def run(quick: bool = False) -> list:
    from fixtures import demos

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        demos(tmp, 4 if quick else 8)
        small_frames = replicate(tmp / "demos", tmp / "small", 1)
        big_frames = replicate(tmp / "demos", tmp / "big", 16)
        small, big = measure(tmp / "small", tmp), measure(tmp / "big", tmp)
    return [
        make_row(
            f"{stage}: peak own memory, {big_frames} frames against {small_frames} (MB)",
            big[stage][0],
            f"{small_frames} frames",
            small[stage][0],
            "MB",
            "<= 1.2",
            "the same peak for any data size: the frames are mapped, never all in memory",
            1.0,
        )
        for stage in ("preprocess", "train")
    ]


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    if "--demos" in sys.argv:
        demos = Path(sys.argv[sys.argv.index("--demos") + 1])
        frames = sum(e["length"] for e in json.loads((demos / "manifest.json").read_text())["episodes"])
        config = sys.argv[sys.argv.index("--config") + 1] if "--config" in sys.argv else None
        with tempfile.TemporaryDirectory() as tmp:
            peaks = measure(demos, Path(tmp), config)
        for stage, (anon, file) in peaks.items():
            print(
                f"{stage} ({config or 'built-in defaults'}): {frames} frames, peak own memory (RssAnon) {anon:.0f} MB, "
                f"peak mapped file pages (RssFile) {file:.0f} MB"
            )
    else:
        from common import print_table

        print_table(run(quick="--quick" in sys.argv))
