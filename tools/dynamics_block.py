"""docs/dynamics.md's block ``dynamics``: the quadrotor's measured response (``avoid dynamics``), every
figure read from the run's response.json, its picture copied beside the docs."""

from __future__ import annotations

from pathlib import Path

from avoidcli.errors import AvoidError
from avoidcli.formats.header import check_header
from avoidcli.sim import response
from avoidcli.util.fileio import loads_json, write_bytes
from avoidcli.util.provenance import describe_code
from tools.docblocks import describe_machine, dirty_note, provenance_line

BLOCK = "dynamics"
PICTURE = "images/quadrotor_response.png"  # beside the docs page the block goes into


def dynamics_block(run_dir: Path, target: Path) -> str:
    """The block, between its markers; the run's response.png copied to ``PICTURE`` beside ``target``."""
    path = run_dir / "response.json"
    if not path.is_file():
        raise AvoidError(f"{path}: not found; run avoid dynamics --out {run_dir} first")
    result = check_header(
        loads_json(path.read_text(), path), response.FORMAT, response.VERSION, path, "run avoid dynamics again"
    )
    picture = run_dir / "response.png"
    if not picture.is_file():
        raise AvoidError(f"{picture}: not found; run avoid dynamics --out {run_dir} again")
    write_bytes(target.parent / PICTURE, picture.read_bytes())
    note = dirty_note(result["code"])
    lines = [
        f"<!-- {BLOCK}:begin -->",
        provenance_line(result["code"]),
        f"Measured by `avoid dynamics --out {run_dir}` at {describe_code(result['code'])} on "
        f"{describe_machine(result.get('machine'), threads=False)} (the default "
        "`sim.quadrotor`; the manoeuvres in `avoidcli/sim/response.py`):" + (f" {note}" if note else ""),
        "",
        "| manoeuvre | figure | value |",
        "|---|---|---|",
        *(f"| {a} | {b} | {c} |" for a, b, c in response.rows(result)),
        "",
        f"![the heading step, the paper's commands and a gusting crosswind]({PICTURE})",
        f"<!-- {BLOCK}:end -->",
    ]
    return "\n".join(lines) + "\n"
