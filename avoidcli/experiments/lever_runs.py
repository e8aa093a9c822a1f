"""A lever's pipeline run on disk under its key: the one rule by which ``avoid ablation``'s levers and
``--search``'s trials reuse a finished run or make it again.

A run in ``cfg.run_dir`` is used when it finished (``report.json``) and its ``lever-key.json`` is the
lever's key now (``ablation_file.lever_key``: the resolved config and the pipeline's code). One made
under another key is moved aside to ``<run_dir>.replaced`` (the last such run kept for a look, never
read again) before the lever runs again, so a half-written new run never mixes with the old one's files.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Callable

from avoidcli.config import Config
from avoidcli.util import reuse
from avoidcli.util.fileio import write_json
from avoidcli.util.paths import REPORT_JSON

from . import pipeline
from .ablation_file import LEVER_KEY, lever_key


def why_not_usable(cfg: Config) -> str | None:
    """Why the run in ``cfg.run_dir`` cannot stand for the lever ``cfg`` is (None: it can)."""
    run_dir = Path(cfg.run_dir)
    if not (run_dir / REPORT_JSON).is_file():
        return "no finished run here"
    return reuse.mismatch(reuse.read_key(run_dir / LEVER_KEY), lever_key(cfg))


def ensure_run(cfg: Config, name: str, log: Callable[[str], None] = print, progress: bool = True, cluster=None) -> None:
    """The lever ``name``'s finished run in ``cfg.run_dir``: kept where usable, else (moved aside) made again."""
    run_dir = Path(cfg.run_dir)
    why = why_not_usable(cfg)
    if why is None:
        return
    if (run_dir / REPORT_JSON).is_file():
        aside = run_dir.with_name(run_dir.name + ".replaced")
        log(f"ablation: lever {name}: its run in {run_dir} does not match the lever now ({why}); moved to {aside}")
        shutil.rmtree(aside, ignore_errors=True)
        run_dir.rename(aside)
    log(f"ablation: lever {name}: pipeline into {run_dir}")
    pipeline.run(cfg, progress=progress, log=log, cluster=cluster)
    write_json(run_dir / LEVER_KEY, lever_key(cfg))
