"""`avoid dagger`: rounds of DAgger (Ross, Gordon & Bagnell 2011), each stage through files.

Round ``r`` (1-based) writes::

    <out>/dagger<r>/
      demos/    record: the round-(r-1) network flies (the scripted pilot with chance
                beta * beta_decay^(r-1) per tick), the scripted pilot labels every frame
      clips/    preprocess: the base demonstrations and every round's demos so far, aggregated
      train/    train: warm-started from round r-1's checkpoint, dagger.epochs epochs
      eval/     eval (unless --no-eval): the same unseen worlds as every other variant

Episode seeds of round ``r`` are ``[record.seed + 1000 r, i]``: new starts every round.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

from avoidcli.config import Config
from avoidcli.errors import AvoidError
from avoidcli.stages import eval as evaluate
from avoidcli.stages import preprocess as clips
from avoidcli.stages import record, train
from avoidcli.util.paths import CHECKPOINT, CLIPS_DIR, DEMOS_DIR, EVAL_DIR, TRAIN_DIR


def round_config(cfg: Config, r: int, checkpoint: str) -> Config:
    c = copy.deepcopy(cfg)
    c.record.pilot = "network"
    c.record.checkpoint = str(checkpoint)
    c.record.beta = cfg.dagger.beta * cfg.dagger.beta_decay ** (r - 1)
    c.record.episodes = cfg.dagger.episodes
    c.record.seed = cfg.record.seed + 1000 * r
    c.train.epochs = cfg.dagger.epochs
    c.train.init_from = str(checkpoint)
    return c


def run(cfg: Config, worlds: str | Path, base_demos: list[str | Path], checkpoint: str | Path, out: str | Path,
        evaluate_rounds: bool = True, progress: bool = True, on_round=None, baseline_cache: str | Path | None = None) -> list[dict]:
    """Run ``cfg.dagger.rounds`` rounds from ``checkpoint``; return one summary per round."""

    if cfg.dagger.rounds < 1:
        raise AvoidError("dagger.rounds must be >= 1")
    out = Path(out)
    demos = [Path(d) for d in base_demos]
    results = []
    for r in range(1, cfg.dagger.rounds + 1):
        rc = round_config(cfg, r, str(checkpoint))
        d = out / f"dagger{r}"
        stages, t = {}, time.perf_counter()
        rec = record.run(rc, worlds, d / DEMOS_DIR, progress=progress)
        demos.append(d / DEMOS_DIR)
        stages["record"], t = time.perf_counter() - t, time.perf_counter()
        meta = clips.run(rc, demos, d / CLIPS_DIR, progress=progress)
        stages["preprocess"], t = time.perf_counter() - t, time.perf_counter()
        tr = train.run(rc, d / CLIPS_DIR, d / TRAIN_DIR, progress=progress)
        stages["train"], t = time.perf_counter() - t, time.perf_counter()
        checkpoint = d / TRAIN_DIR / CHECKPOINT
        ev = (evaluate.run(rc, checkpoint, d / EVAL_DIR, clips_dir=d / CLIPS_DIR, progress=progress, baseline_cache=baseline_cache)
              if evaluate_rounds else None)
        if evaluate_rounds:
            stages["eval"] = time.perf_counter() - t
        res = {"round": r, "beta": rc.record.beta, "record": rec, "clips": meta, "train": tr, "eval": ev,
               "checkpoint": str(checkpoint), "dir": str(d), "stages_s": stages}
        results.append(res)
        if on_round:
            on_round(res)
    return results
