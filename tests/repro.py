"""make repro: the tiny pipeline twice, compared artifact by artifact; then proof the check bites.

1. ``avoid pipeline --config configs/tiny.yaml`` into runs/repro/a with 1 record and eval
   worker, and into runs/repro/b with 2 (other folder, other worker count);
2. ``avoid manifest runs/repro/a --compare runs/repro/b``: every artifact must match (see
   avoidcli/repro.py for what is compared and what is left out);
3. one byte flipped in a copy of run b, in one artifact of each kind in turn (an episode, the
   clip frames, a checkpoint, the eval summary): the comparison must fail and name it.

Exits 1 on any failure, with the command's own message. Run from the repository root. Once it
passed, its wall time and the two pipelines' are in runs/repro/timing.json (format avoid.repro-timing,
tools/timings.py), which ``python -m tools results timings`` reads.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # tools/: the repository's, never installed

from tools import timings  # noqa: E402

ROOT = Path("runs/repro")
AVOID = [sys.executable, "-m", "avoidcli.cli"]
FLIPPED = [
    "bc/demos/episode_00001.npz",
    "noise/clips/frames.npy",
    "dagger1/train/checkpoint.pt",
    "bc/eval/trajectories.npz",
]


def avoid(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run([*AVOID, *args], capture_output=True, text=True)
    if check and r.returncode != 0:
        sys.exit(f"repro: 'avoid {' '.join(args)}' failed (exit {r.returncode}):\n{r.stdout[-2000:]}{r.stderr[-2000:]}")
    return r


def main() -> None:
    start = time.perf_counter()
    shutil.rmtree(ROOT, ignore_errors=True)
    rows = []
    for name, workers in (("a", 1), ("b", 2)):
        t0 = time.perf_counter()
        avoid(
            "pipeline",
            "--config",
            "configs/tiny.yaml",
            "--no-progress",
            "--set",
            f"run_dir={ROOT / name}",
            "--set",
            f"record.workers={workers}",
            "--set",
            f"eval.workers={workers}",
        )
        rows.append((name, workers, time.perf_counter() - t0))
        print(f"run {name}: tiny pipeline, {workers} record/eval worker(s), {rows[-1][2]:.0f} s", flush=True)
    same = avoid("manifest", str(ROOT / "a"), "--compare", str(ROOT / "b"), check=False)
    print((same.stdout + same.stderr).strip())
    if same.returncode != 0:
        sys.exit("repro: FAILED, the two runs differ (first difference above)")

    # The check must be able to fail: one flipped byte per artifact, each named
    flipped_run = ROOT / "b-flipped"
    shutil.copytree(ROOT / "b", flipped_run)
    for rel in FLIPPED:
        path = flipped_run / rel
        data = bytearray(path.read_bytes())
        at = len(data) * 3 // 4  # inside the payload (arrays, tensors), past the headers
        data[at] ^= 0x01
        path.write_bytes(bytes(data))
        r = avoid("manifest", str(ROOT / "a"), "--compare", str(flipped_run), check=False)
        message = (r.stdout + r.stderr).strip().splitlines()[-1] if (r.stdout + r.stderr).strip() else ""
        ok = r.returncode == 1 and f"the first: {rel}" in message
        print(f"flipped byte {at} of {rel}: {'caught' if ok else 'NOT CAUGHT'}: {message}")
        if not ok:
            sys.exit(f"repro: FAILED, a flipped byte in {rel} was not reported as the first difference")
        data[at] ^= 0x01
        path.write_bytes(bytes(data))
    shutil.rmtree(flipped_run)
    print(f"repro: passed ({same.stdout.strip()}; {len(FLIPPED)} flipped bytes caught and named)")
    pipelines = [{"name": name, "workers": workers, "seconds": s} for name, workers, s in rows]
    timings.write_record(timings.REPRO_TIMING, timings.repro_record(time.perf_counter() - start, pipelines))
    print(f"repro: {time.perf_counter() - start:.0f} s in all; {timings.REPRO_TIMING}")


if __name__ == "__main__":
    main()
