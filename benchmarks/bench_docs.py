"""`make bench-docs`: the README's benchmark table (between its bench markers) from the JSON file
`make bench` wrote, nothing typed by hand.

Run: .venv/bin/python benchmarks/bench_docs.py [bench-results/bench.json] [README.md]
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parent.parent))  # tools/: the repository's, never installed

from common import baseline_text, bound_text, describe, target_share, value_text  # noqa: E402

from avoidcli.util.provenance import describe_code, dirty_docs_refusal  # noqa: E402
from tools.blocks import write_block  # noqa: E402
from tools.docblocks import dirty_note, provenance_line  # noqa: E402


def table(data: dict) -> str:
    m = data["machine"]
    code = m.get("code", m.get("commit"))  # bench.json before provenance kept a string 'commit'
    note = dirty_note(code)
    # bench.json files before the instruction sets were recorded name the processor only
    where = describe(m) if m.get("onednn_isa") else f"{m['cpus']} CPUs, {m['processor'] or m['platform']}"
    lines = [
        provenance_line(code),
        f"One run of `make bench` ({describe_code(code)}; on {where}):",
        *([note] if note else []),
        "",
        "| figure | value | baseline (same run) | ratio | bound | target |",
        "|---|---|---|---|---|---|",
    ]
    for r in data["rows"]:
        met = {True: "", False: " (not met)", None: ""}[r["passed"]]
        ratio = "-" if r["ratio"] is None else f"{r['ratio']:.2f}"
        fraction = target_share(r["target"], r.get("bound_ratio"))
        share = "" if fraction is None else f" ({fraction:.2f} of the bound)"  # the target as a fraction of it
        value = value_text(r) + (f" ({r['note']})" if r.get("note") and r["value"] is None else "")
        lines.append(
            f"| {r['figure']} | {value} | {r['baseline_name']}: {baseline_text(r)} | "
            f"{ratio} | {bound_text(r)} | {(r['target'] or '') + share + met} |"
        )
    return "\n".join(lines) + "\n"


def main() -> int:
    src = Path(sys.argv[1] if len(sys.argv) > 1 else "bench-results/bench.json")
    target = Path(sys.argv[2] if len(sys.argv) > 2 else "README.md")
    refusal = dirty_docs_refusal(target, bool(os.environ.get("ALLOW_DIRTY")))
    if refusal:
        print(f"bench-docs: {refusal}", file=sys.stderr)
        return 1
    write_block(target, "<!-- bench:begin -->\n" + table(json.loads(src.read_text())) + "<!-- bench:end -->\n", "bench")
    print(f"wrote the bench block of {target} from {src}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
