"""The pipeline's report as a record: ``<run_dir>/report.json`` (format ``avoid.report`` v1), the only
module that writes or reads it (``avoid pipeline`` makes it: avoidcli/experiments/pipeline.py;
``report.md`` beside it is its markdown rendering, avoidcli/render/markdown.py)::

    format, version   avoid.report, 1
    run_dir           the run's folder
    code, machine     the commit that ran it (util.provenance) and the machine (learn.hardware.machine_info)
    rows              [VariantRow], one per variant (bc, noise, dagger1, ...), then one per baseline
                      ('baseline: straight', 'baseline: scripted': variant, unseen, canonical, all)
    worlds            the unseen and canonical worlds every variant flew (eval's summary's)
    elapsed_s         the whole pipeline's wall time; gen_world_s, gen-world's
    final             the row of the final network (chosen on the validation worlds, else the last)
    final_chosen_by   'validation' or 'last'
"""

from __future__ import annotations

from pathlib import Path
from typing import TypedDict

from avoidcli.formats.eval_summary import GroupStats
from avoidcli.formats.header import read_json
from avoidcli.util.fileio import write_json
from avoidcli.util.paths import REPORT_JSON

REPORT_FORMAT, REPORT_VERSION = "avoid.report", 1


class VariantRow(TypedDict, total=False):
    variant: str
    train_clips: int
    episodes: int
    test_acc: float | None
    train_acc: float | None
    train_acc_sample: int  # where the train accuracy is from a seeded sample (eval.offline_train_clips)
    unseen: GroupStats | None
    canonical: GroupStats | None
    all: GroupStats | None
    elapsed_s: float
    stages_s: dict[str, float]  # record, preprocess, train, eval: wall seconds
    eval_dir: str
    precision: str | None  # the precision the variant's network trained in (its train manifest)
    validation: GroupStats  # the variant on the validation worlds, where the final network was chosen on them
    attention: dict  # what the variant cost the person (human labeller)


class PipelineReport(TypedDict):
    format: str
    version: int
    run_dir: str
    code: dict
    machine: dict
    rows: list[VariantRow]
    worlds: list[dict]
    elapsed_s: float
    gen_world_s: float
    final: VariantRow
    final_chosen_by: str


def write_report(run_dir: Path, report: PipelineReport) -> None:
    write_json(Path(run_dir) / REPORT_JSON, report)


def load_report(run_dir: str | Path) -> PipelineReport:
    """A run folder's report.json, checked for format and version."""
    path = Path(run_dir) / REPORT_JSON
    return read_json(path, REPORT_FORMAT, REPORT_VERSION, f"run 'avoid pipeline --set run_dir={Path(run_dir)}' again")
