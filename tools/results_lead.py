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

from avoidcli.util.paths import REPORT_JSON, STUDIES_DIR, STUDY_JSON, SUITE_JSON
from tools.blocks import paper_table_block, report_block, suite_block, suites_summary
from tools.docblocks import DEFAULT_MODEL
from tools.run_view import RunView, load_run_file
from tools.timings import row_inputs_comment

# each part after the paper scale's: its heading, the command that makes its run, the file that run leaves,
# the files besides the code its numbers depend on (docs-check reads them from the page's row-inputs line,
# each from its own run's commit), and its table from the run's folder
PARTS = (
    (
        "The paper against avoid, at the quick scale",
        "make demo",
        Path("runs/quick") / REPORT_JSON,  # the Makefile's RUN_DIR
        ("configs/quick.yaml", "configs/demo.yaml"),
        lambda run: paper_table_block(run, "quick-scale"),
    ),
    (
        "Both suites' leaderboards: every shipped checkpoint",
        "make suite-models",
        Path("runs/suite/models-test") / SUITE_JSON,  # MODELS_SUITE
        ("suites", "models", ":(exclude)models/README.md"),
        lambda run: suites_summary(run, "leaderboards"),
    ),
    (
        "The human path",
        "make human",
        Path("runs/human") / REPORT_JSON,  # HUMAN_DIR
        ("configs/human.yaml", "avoidcli/formats/keys.py"),
        lambda run: report_block(run, "human-path"),
    ),
    (
        "The realism and dynamics families: the default checkpoint",
        "make realism",
        Path("runs/suite/harder-test") / SUITE_JSON,  # REALISM_SUITE
        ("suites", "configs/quick.yaml", DEFAULT_MODEL),
        lambda run: suite_block(run, "families"),
    ),
)

# what a study's numbers depend on besides the code every block depends on
STUDY_INPUTS = ("avoidcli/experiments/studies.py", "configs/paper.yaml")


def lead_row_inputs(paper_run: Path | None = None) -> str:
    """The page's row-inputs line: the commit of each lead part's run on this disk, and that part's inputs;
    with ``paper_run``, also each of its studies' (their code and config) and its suite's (the suites): they
    run after the pipeline, each at a commit of its own."""
    parts = [(file, inputs) for _, _, file, inputs, _ in PARTS]
    if paper_run is not None:
        parts += [(p, STUDY_INPUTS) for p in sorted((paper_run / STUDIES_DIR).glob(f"*/{STUDY_JSON}"))]
        parts.append((paper_run / "suite-test" / SUITE_JSON, ("suites",)))
    # DEFAULT_MODEL stays as it is: docs-check resolves it from the checked repository's Makefile
    runs = [((load_run_file(file) or {}).get("code"), inputs) for file, inputs in parts if file.is_file()]
    return row_inputs_comment(runs)


def _part(d: RunView, heading: str, made_by: str, file: Path, table) -> None:
    """One part: its table from the run that left ``file``, or the command that makes that run."""
    d.add(f"### {heading}\n")
    if not file.is_file():
        d.add(f"Not run on this disk: `{made_by}` makes it, then `make paper-docs` writes this page again.\n")
        return
    d.add(f"From `{made_by}`:\n")
    # a block's lines without its markers and provenance line: this page is one block of its own
    d.lines.extend(line for line in table(file.parent).splitlines() if not line.startswith("<!-- "))
    d.add("")


def section_lead(d: RunView) -> None:
    """The page's first section: the paper beside avoid at both scales, the leaderboards, the human path,
    the realism and dynamics families."""
    d.add("## At a glance\n")
    d.add(
        "Each part below is read from its own run's files, which name the commit and the processor that made "
        "them; the numbered sections after it are the paper-scale run's alone.\n"
    )
    paper = "The paper against avoid, at the paper's scale"
    _part(d, paper, "make paper", d.run_dir / REPORT_JSON, lambda run: paper_table_block(run, "paper-scale"))
    for heading, made_by, file, _, table in PARTS:
        _part(d, heading, made_by, file, table)
