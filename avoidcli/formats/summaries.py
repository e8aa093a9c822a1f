"""The baselines' stored flights (avoid.baseline-flight) and study results (avoid.study): their
formats. Eval's summary, the suite report, crash forensics and the pipeline report are records of
their own: formats/eval_summary.py, suite_report.py, forensics.py, pipeline_report.py."""

from __future__ import annotations

BASELINE_FORMAT, BASELINE_VERSION = "avoid.baseline-flight", 1


STUDY_FORMAT, STUDY_VERSION = "avoid.study", 1
