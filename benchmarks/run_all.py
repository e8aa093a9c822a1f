"""`make bench`: every benchmark, one table, and a JSON file whose path is the last line printed."""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_baselines  # noqa: E402
import bench_eval  # noqa: E402
import bench_memory  # noqa: E402
import bench_preprocess  # noqa: E402
import bench_record  # noqa: E402
import bench_render  # noqa: E402
import bench_train  # noqa: E402
import bench_train_step  # noqa: E402
from common import print_table, write_results  # noqa: E402

BENCHES = [bench_record, bench_render, bench_preprocess, bench_train, bench_train_step, bench_eval, bench_baselines, bench_memory]


def main() -> int:
    quick = "--quick" in sys.argv
    rows = []
    t0 = time.perf_counter()
    for b in BENCHES:
        rows += b.run(quick=quick)
    print_table(rows)
    out = Path("bench-results") / "bench.json"
    write_results(rows, out)
    print(f"benchmarks took {time.perf_counter() - t0:.0f} s")
    print(out.resolve())
    return 0


if __name__ == "__main__":
    sys.exit(main())
