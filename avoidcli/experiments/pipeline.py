"""`avoid pipeline`: the whole pipeline, every stage through files, ending with the eval table.

Writes into ``run_dir``::

    worlds/               gen-world: train arenas and unseen test corridors
    bc/                   plain behaviour cloning, as in the paper
      demos/ clips/ train/ eval/
    noise/                remedy 1: the same episodes recorded with noise injection (DART)
      demos/ clips/ train/ eval/
    dagger1/ dagger2/ ... remedy 2: DAgger rounds on top of the noise variant (avoidcli/stages/dagger.py)
    report.json           per variant: data sizes, offline accuracy, closed-loop success with
                          95% intervals on the unseen and canonical worlds; the baselines' rows;
                          code (git commit) and machine (cpu, cores, gpu, torch, python)
    report.md             the same as a table
    baselines/            the baselines' flights (always-straight, the scripted pilot), flown once
                          per world and reused by every variant's eval (baselines.cached_baseline)
    run-manifest.json     content hashes of every file above (avoidcli/experiments/manifest.py)

The network of the last variant is the run's result; its eval folder holds the trajectory
pictures, and its train folder the loss and accuracy curves.

With ``pipeline.labeller`` 'human' no demonstration is labelled after the fact: every variant's
demos come from the person's stand-in flying in real time, as keystroke files in ``<variant>/keys/``
that record replays (bc: its own flights; noise: the same with DART bursts while it flies; DAgger
rounds: it watches the network and takes over, HG-DAgger). Each such row carries ``attention``:
flights, minutes watched, ticks at the keys and in control, takeovers.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from avoidcli.config import Config, dump_config
from avoidcli.experiments import manifest
from avoidcli.formats.checkpoint import TRAIN_MANIFEST
from avoidcli.formats.eval_summary import EvalRun, EvalSummary
from avoidcli.formats.pipeline_report import REPORT_FORMAT, REPORT_VERSION, PipelineReport, VariantRow, write_report
from avoidcli.learn.hardware import machine_info
from avoidcli.render.markdown import percent, pipeline_report
from avoidcli.stages import dagger, eval_cluster, gen_world, preprocess, record, train
from avoidcli.util.fileio import check_free_disk, loads_json, write_text
from avoidcli.util.paths import (
    BASELINES_DIR,
    CHECKPOINT,
    CLIPS_DIR,
    DEMOS_DIR,
    EVAL_DIR,
    REPORT_MD,
    RESOLVED_CONFIG,
    SUMMARY,
    TRAIN_DIR,
    WORLDS_DIR,
)
from avoidcli.util.provenance import code_provenance
from avoidcli.util.stats import format_group


def variant_row(
    name: str, run: EvalRun, clips_meta: dict, elapsed_s: float, stages_s: dict | None = None
) -> VariantRow:
    summary = run.summary
    pol = summary["policies"]["network"]
    off = summary.get("offline") or {}
    # the precision the variant's network trained in (train.precision 'auto' resolved), from its train manifest
    manifest = Path(run.out).parent / TRAIN_DIR / TRAIN_MANIFEST
    compute = loads_json(manifest.read_text(), manifest).get("compute") or {} if manifest.is_file() else {}
    return {
        "variant": name,
        "train_clips": clips_meta["counts"]["train"]["clips"],
        "episodes": clips_meta["counts"]["train"]["episodes"] + clips_meta["counts"]["test"]["episodes"],
        "test_acc": off.get("test", {}).get("accuracy"),
        "train_acc": off.get("train", {}).get("accuracy"),
        **({"train_acc_sample": off["train"]["clips"]} if "sampled_from" in off.get("train", {}) else {}),
        "unseen": pol.get("unseen"),
        "canonical": pol.get("canonical"),
        "all": pol.get("all"),
        "elapsed_s": round(elapsed_s, 1),
        "stages_s": {k: round(v, 1) for k, v in (stages_s or {}).items()},
        "eval_dir": str(run.out),
        "precision": compute.get("precision"),
    }


def baseline_rows(summary: EvalSummary) -> list[VariantRow]:
    return [
        {
            "variant": f"baseline: {p}",
            "unseen": summary["policies"][p].get("unseen"),
            "canonical": summary["policies"][p].get("canonical"),
            "all": summary["policies"][p].get("all"),
        }
        for p in ("straight", "scripted")
        if p in summary["policies"]
    ]


def estimate_bytes(cfg: Config, worlds: Path) -> float:
    """About how much the whole run writes: every variant's episodes and clips (the rest is small)."""

    specs = record.episode_specs(cfg, worlds, None)
    per_episode = record.estimate_bytes(cfg, specs) / max(len(specs), 1)
    cam, (h, w) = cfg.sim.camera, cfg.preprocess.image_size
    frames_per_episode = per_episode / (cam.width * cam.height * 3 + 64)
    n, rounds, per_round = cfg.record.episodes, cfg.dagger.rounds if cfg.pipeline.dagger else 0, cfg.dagger.episodes
    recorded = 2 * n + rounds * per_round  # bc, noise, then each DAgger round's new episodes
    in_clips = 2 * n + sum(n + r * per_round for r in range(1, rounds + 1))  # DAgger aggregates
    return recorded * per_episode + in_clips * frames_per_episode * (h * w + 17)


def folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file()) if folder.is_dir() else 0


def run(cfg: Config, progress: bool = True, log=print, reuse_baselines: bool = True, cluster=None) -> PipelineReport:
    """The whole pipeline into ``cfg.run_dir``; ``reuse_baselines=False`` flies the baselines
    again in every variant's eval (the same bytes, slower: for measuring the reuse); with ``cluster``
    (a Ray cluster) every recording and eval as its tasks (the same files; training stays here)."""
    code = code_provenance()  # the code that runs: read now, not after a run during which the tree may change
    t_all = time.perf_counter()
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_text(run_dir / RESOLVED_CONFIG, dump_config(cfg))
    worlds = run_dir / WORLDS_DIR
    log(f"[1/4] gen-world -> {worlds}")
    t_gen = time.perf_counter()
    gen_world.run(cfg, worlds, progress=progress)
    gen_world_s = time.perf_counter() - t_gen
    check_free_disk(run_dir, estimate_bytes(cfg, worlds) - folder_bytes(run_dir), "this pipeline run")
    # The baselines do not depend on the network: each variant's eval reuses their flights
    p = _PipelineRun(run_dir, worlds, run_dir / BASELINES_DIR if reuse_baselines else None, progress, log, cluster)
    p.human = cfg.pipeline.labeller == "human"
    log("[2/4] plain behaviour cloning (bc)")
    bc = copy.deepcopy(cfg)
    bc.record.noise.burst_prob = 0.0
    ck, _ = p.variant("bc", bc)
    log("[3/4] remedy: noise injection while recording (noise)")
    nz = copy.deepcopy(cfg)
    nz.record.noise = copy.deepcopy(cfg.pipeline.noise)
    ck, noise_demos = p.variant("noise", nz)
    if cfg.pipeline.dagger and cfg.dagger.rounds > 0:
        log(f"[4/4] remedy: {cfg.dagger.rounds} DAgger rounds on top of the noise variant")
        p.round_start = time.perf_counter()
        dz = copy.deepcopy(nz)
        dz.dagger.labeller = "human" if p.human else cfg.dagger.labeller
        dagger.run(dz, worlds, [noise_demos], ck, run_dir, True, progress, p.on_round, p.baselines, cluster)
    first = p.summaries["bc"]
    rows = p.rows + baseline_rows(first)
    report: PipelineReport = {
        "format": REPORT_FORMAT,
        "version": REPORT_VERSION,
        "run_dir": str(run_dir),
        "code": code,
        "machine": machine_info(),
        "rows": rows,
        "worlds": first["worlds"],
        "elapsed_s": round(time.perf_counter() - t_all, 1),
        "gen_world_s": round(gen_world_s, 1),
        "final": rows[[r["variant"] for r in rows].index(p.chosen or list(p.summaries)[-1])],
        "final_chosen_by": "validation" if p.chosen else "last",
    }
    write_report(run_dir, report)
    write_text(run_dir / REPORT_MD, pipeline_report(with_start_validation(report)))
    manifest.write(run_dir)  # content hashes of every artifact: compare two runs with 'avoid manifest A --compare B'
    return report


@dataclass
class _PipelineRun:
    """A pipeline run as its variants finish: their report rows and eval summaries, and the variant
    chosen on the validation worlds (dagger.validation_worlds; None: the last one is final)."""

    run_dir: Path
    worlds: Path
    baselines: Path | None
    progress: bool
    log: Callable[[str], None]
    cluster: object = None  # a Ray cluster (util/cluster.py) for the recordings and evals, or None
    human: bool = False
    rows: list[dict] = field(default_factory=list)
    summaries: dict[str, dict] = field(default_factory=dict)
    chosen: str | None = None
    round_start: float = 0.0

    def variant(self, name: str, vcfg: Config, demos_dirs: list[Path] | None = None) -> tuple[Path, Path]:
        """Record (unless given demonstrations), preprocess, train and eval one variant; its checkpoint and demos."""
        t0, progress = time.perf_counter(), self.progress
        d = self.run_dir / name
        stages, attention = {}, None
        if demos_dirs is None:
            if self.human:  # the stand-in flies in real time (bursts included); record replays its files
                episodes, bursts = vcfg.record.episodes, vcfg.record.noise.burst_prob
                _, attention = dagger.human_demos(vcfg, self.worlds, d, episodes, noise_prob=bursts, progress=progress)
            else:
                record.run(vcfg, self.worlds, d / DEMOS_DIR, progress=progress, cluster=self.cluster)
            demos_dirs = [d / DEMOS_DIR]
            stages["record"] = time.perf_counter() - t0
        t = time.perf_counter()
        meta = preprocess.run(vcfg, demos_dirs, d / CLIPS_DIR, progress=progress)
        stages["preprocess"], t = time.perf_counter() - t, time.perf_counter()
        train.run(vcfg, d / CLIPS_DIR, d / TRAIN_DIR, progress=progress)
        stages["train"], t = time.perf_counter() - t, time.perf_counter()
        ck = d / TRAIN_DIR / CHECKPOINT
        clips, cache = d / CLIPS_DIR, self.baselines
        s = eval_cluster.run_eval(
            vcfg, ck, d / EVAL_DIR, self.cluster, clips_dir=clips, progress=progress, baseline_cache=cache
        )
        stages["eval"] = time.perf_counter() - t
        self.summaries[name] = s.summary
        self.rows.append(variant_row(name, s, meta, time.perf_counter() - t0, stages))
        if attention is not None:
            self.rows[-1]["attention"] = attention
        self.log(_one_line(self.rows[-1]))
        return ck, d / DEMOS_DIR

    def on_round(self, res: dict) -> None:
        """A DAgger round finished: its row (and the validation scores that choose the final variant)."""
        name = f"dagger{res['round']}"
        elapsed, self.round_start = time.perf_counter() - self.round_start, time.perf_counter()
        self.summaries[name] = res["eval"].summary
        self.rows.append(variant_row(name, res["eval"], res["clips"], elapsed, res.get("stages_s")))
        if "attention" in res:
            self.rows[-1]["attention"] = res["attention"]
        if "start_validation" in res:  # the noise variant is the rounds' starting network (dagger0)
            next(r for r in self.rows if r["variant"] == "noise")["validation"] = res["start_validation"]["group"]
        if "validation" in res:
            self.rows[-1]["validation"] = res["validation"]["group"]
            self.chosen = f"dagger{res['best_round']}" if res["best_round"] else "noise"
        self.log(_one_line(self.rows[-1]))


def _one_line(r: dict) -> str:
    acc = f"test acc {percent(r['test_acc'], 1)}" if r.get("test_acc") is not None else ""
    return f"  {r['variant']}: unseen {format_group(r['unseen'])}, canonical {format_group(r['canonical'])} {acc}"


def _start_validation(report: PipelineReport) -> dict | None:
    """The DAgger rounds' starting network's validation group, from its flights (dagger0/validation/summary.json),
    for reports written before the pipeline put it into the noise variant's row."""
    summary = Path(report["run_dir"]) / "dagger0" / dagger.VALIDATION_DIR / SUMMARY
    if not summary.is_file():
        return None
    return loads_json(summary.read_text(), summary)["policies"]["network"]["all"]


def with_start_validation(report: PipelineReport) -> PipelineReport:
    """``report`` with the noise variant's validation group where the final network was chosen on the
    validation worlds and the row lacks it (reports written before the pipeline put it there): what
    report.md and the pages show."""
    if not any("validation" in r for r in report["rows"]):
        return report
    rows = [dict(r) for r in report["rows"]]
    start = next((r for r in rows if r["variant"] == "noise" and "validation" not in r), None)
    if start is not None and (group := _start_validation(report)) is not None:
        start["validation"] = group
    return {**report, "rows": rows}
