"""docs/RESULTS.md's lead: what a reader wants first, each part read from its own run's files.

- the paper against avoid at the paper's scale (the run the page is about) and at the quick scale
  (make demo's run), each table naming the commit and processor of its run;
- both suites' leaderboards: every shipped checkpoint on both suites' test seeds (make suite-models);
- the human path (make human): the paper's recipe and its remedies flown by the person's stand-in;
- the realism and dynamics families: the default checkpoint on every family of both suites (make realism).

A part whose run is not on this disk says which command makes it; nothing stands in for it. The blocks
these parts mirror (the README's paper table and suites block, models/README.md, docs/realism.md) stay
where they are: this page reads the same files, it copies no block.
"""

from __future__ import annotations

from pathlib import Path

from avoidcli.util.paths import REPORT_JSON, SUITE_JSON
from tools.blocks import paper_table_block, report_block, suite_block, suites_summary
from tools.docs_check import DEFAULT_MODEL, default_model
from tools.run_view import RunView, load_run_file
from tools.timings import row_inputs_comment

QUICK_RUN = Path("runs/quick")  # make demo (the Makefile's RUN_DIR)
HUMAN_RUN = Path("runs/human")  # make human (HUMAN_DIR)
MODELS_SUITE = Path("runs/suite/models-test")  # make suite-models
REALISM_SUITE = Path("runs/suite/harder-test")  # make realism


# each part's run, and the files besides the code its numbers depend on (docs-check reads them from the page's
# row-inputs line, each from its own run's commit)
PARTS = (
    (QUICK_RUN / REPORT_JSON, ("configs/quick.yaml", "configs/demo.yaml")),
    (MODELS_SUITE / SUITE_JSON, ("suites", "models", ":(exclude)models/README.md")),
    (HUMAN_RUN / REPORT_JSON, ("configs/human.yaml", "avoidcli/formats/keys.py")),
    (REALISM_SUITE / SUITE_JSON, ("suites", "configs/quick.yaml", DEFAULT_MODEL)),
)


def lead_row_inputs() -> str:
    """The page's row-inputs line: the commit of each lead part's run on this disk, and that part's inputs."""
    model = default_model(Path("."))  # make realism flies the default checkpoint alone
    runs = [
        ((load_run_file(path) or {}).get("code"), tuple(model if x == DEFAULT_MODEL else x for x in inputs))
        for path, inputs in PARTS
        if path.is_file()
    ]
    return row_inputs_comment(runs)


def _inner(block: str) -> list[str]:
    """A block's lines without its markers and provenance line: this page is one block of its own."""
    return [line for line in block.splitlines() if not line.startswith("<!-- ")]


def _part(d: RunView, heading: str, made_by: str, have: bool, lines) -> None:
    d.add(f"### {heading}\n")
    if not have:
        d.add(f"Not run on this disk: `{made_by}` makes it, then `make paper-docs` writes this page again.\n")
        return
    d.add(f"From `{made_by}`:\n")
    d.lines.extend(lines())
    d.add("")


def section_lead(d: RunView) -> None:
    """The page's first section: the paper beside avoid at both scales, the leaderboards, the human path,
    the realism and dynamics families."""
    d.add("## At a glance\n")
    d.add(
        "Each part below is read from its own run's files, which name the commit and the processor that made "
        "them; the numbered sections after it are the paper-scale run's alone.\n"
    )
    _part(
        d,
        "The paper against avoid, at the paper's scale",
        "make paper",
        (d.run_dir / REPORT_JSON).is_file(),
        lambda: _inner(paper_table_block(d.run_dir, "paper-scale")),
    )
    _part(
        d,
        "The paper against avoid, at the quick scale",
        "make demo",
        (QUICK_RUN / REPORT_JSON).is_file(),
        lambda: _inner(paper_table_block(QUICK_RUN, "quick-scale")),
    )
    _part(
        d,
        "Both suites' leaderboards: every shipped checkpoint",
        "make suite-models",
        (MODELS_SUITE / SUITE_JSON).is_file(),
        lambda: _inner(suites_summary(MODELS_SUITE, "leaderboards")),
    )
    _part(
        d,
        "The human path",
        "make human",
        (HUMAN_RUN / REPORT_JSON).is_file(),
        lambda: _inner(report_block(HUMAN_RUN, "human-path")),
    )
    _part(
        d,
        "The realism and dynamics families: the default checkpoint",
        "make realism",
        (REALISM_SUITE / SUITE_JSON).is_file(),
        lambda: _inner(suite_block(REALISM_SUITE, "families")),
    )
