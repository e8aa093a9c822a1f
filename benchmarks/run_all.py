"""`make bench`: every benchmark, one table, and a JSON file whose path is the last line printed."""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_baselines  # noqa: E402
import bench_device  # noqa: E402
import bench_eval  # noqa: E402
import bench_input_levers  # noqa: E402
import bench_memory  # noqa: E402
import bench_preprocess  # noqa: E402
import bench_ray  # noqa: E402
import bench_record  # noqa: E402
import bench_render  # noqa: E402
import bench_train  # noqa: E402
import bench_train_step  # noqa: E402
from common import describe, machine, print_table, row_line, write_results  # noqa: E402

BENCHES = [
    bench_record,
    bench_render,
    bench_preprocess,
    bench_train,
    bench_train_step,
    bench_input_levers,
    bench_eval,
    bench_baselines,
    bench_memory,
    bench_ray,
    bench_device,
]


def main() -> int:
    quick = "--quick" in sys.argv
    rows = []
    t0 = time.perf_counter()
    where = describe(machine())
    print(f"benchmarks on {where}{' (--quick sizes)' if quick else ''}; each row as it finishes:", flush=True)
    for b in BENCHES:
        t = time.perf_counter()
        got = b.run(quick=quick)
        print(f"{b.__name__} ({time.perf_counter() - t:.0f} s):", flush=True)
        for r in got:
            print(row_line(r), flush=True)
        rows += got
    print_table(rows, where)
    out = Path("bench-results") / "bench.json"
    elapsed = time.perf_counter() - t0
    write_results(rows, out, elapsed)
    print(f"benchmarks took {elapsed:.0f} s")
    print(out.resolve())
    return 0


if __name__ == "__main__":
    sys.exit(main())
