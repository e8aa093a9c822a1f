"""`avoid study`: the measurements of docs/RESULTS.md beyond the pipeline's report.

Each study reads a finished ``avoid pipeline`` run folder and writes::

    <run_dir>/studies/<name>/
      study.json    format avoid.study v1: name, run_dir, the commit and machine that ran it (a file
                    written before the machine was kept has none), checkpoint(s) and their sha256,
                    the config section used, and one row per point measured (below)
      study.png     the plot of those rows
      ...           the eval / preprocess / train folders each point wrote, kept for inspection

Studies (every closed-loop point flies freshly generated unseen test worlds, never a world
of the pipeline's own folder):

- ``density``     success against obstacle density, for the network, the scripted pilot and
                  always-straight; rows: density, policy, worlds, successes, success_rate, ci95
- ``appearance``  success on obstacles that look unlike training (other grey levels, sizes,
                  boxes only, cylinders only); rows: variant, overrides, policy, ...
- ``checkpoints`` for every checkpoint that train.keep_checkpoints kept in one variant's run,
                  offline test accuracy against closed-loop success; rows: step, test_acc, ...
- ``split``       the same demonstrations and training budget, split by episode (ours) and
                  by clip (leaky); rows: split, train_acc, test_acc, and the share of test clips
                  that overlap a training clip in all but one frame
- ``models``      every model.kind trained from scratch with the same budget (study.model_epochs)
                  on the bc variant's clips and on the final variant's (aggregated remedy) clips;
                  rows: kind, data, test_acc, closed-loop success
- ``data``        the 3D-CNN trained on the first N minutes of demonstrations (re-recorded with
                  the bc variant's config: the same first episodes), the training config of bc;
                  rows: minutes, frames, test_acc, closed-loop success
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from avoidcli.config import Config, dump_config, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.clips import ClipData
from avoidcli.formats.header import read_json
from avoidcli.formats.pipeline_report import REPORT_FORMAT, REPORT_VERSION
from avoidcli.formats.summaries import STUDY_FORMAT, STUDY_VERSION
from avoidcli.learn.hardware import machine_info
from avoidcli.learn.offline import offline_accuracy
from avoidcli.stages import eval as evaluate
from avoidcli.stages import gen_world, preprocess, record, train
from avoidcli.util.fileio import atomic_path, sha256_file, write_json, write_text
from avoidcli.util.paths import (
    CHECKPOINT,
    CLIPS_DIR,
    DEMOS_DIR,
    EVAL_DIR,
    REPORT_JSON,
    STUDIES_DIR,
    STUDY_JSON,
    STUDY_PNG,
    TRAIN_DIR,
    WORLDS_DIR,
)
from avoidcli.util.provenance import code_provenance

STUDIES = ("density", "appearance", "checkpoints", "split", "models", "data")

#: Appearance variants: gen_world.test overrides that change what obstacles look like.
APPEARANCE = {
    "as in training": {},
    "light obstacles (grey 0.55-0.75)": {"obstacle_grey": [0.55, 0.75]},
    "large obstacles (x1.6)": {"cylinder_radius_m": [0.5, 1.0], "box_side_m": [1.0, 1.9]},
    "boxes only": {"box_fraction": 1.0},
    "cylinders only": {"box_fraction": 0.0},
}


def pipeline_final(run_dir: Path) -> tuple[dict, Path]:
    """A finished pipeline run's report.json and its final variant's checkpoint."""

    report = read_json(
        run_dir / REPORT_JSON, REPORT_FORMAT, REPORT_VERSION, f"run 'avoid pipeline --set run_dir={run_dir}' first"
    )
    ck = Path(report["final"]["eval_dir"]).parent / TRAIN_DIR / CHECKPOINT
    if not ck.is_file():
        raise AvoidError(f"{ck}: the final variant's checkpoint is missing; rerun the pipeline")
    return report, ck


def final_checkpoint(run_dir: Path) -> tuple[str, Path]:
    """The pipeline's final variant and its checkpoint, from report.json."""
    report, ck = pipeline_final(run_dir)
    return report["final"]["variant"], ck


def _fresh_worlds(cfg: Config, out: Path, count: int, seed: int, test_overrides: dict | None = None) -> Path:

    c = copy.deepcopy(cfg)
    for k, v in (test_overrides or {}).items():
        setattr(c.gen_world.test, k, tuple(v) if isinstance(v, list) else v)
    gen_world.run(c, out, kinds=("test",), count=count, seed=seed, progress=False)
    return out


def _fly(cfg: Config, checkpoint: Path, worlds: Path, out: Path, baselines: bool, progress: bool) -> dict:
    return evaluate.fly_worlds(cfg, checkpoint, worlds, out, baselines=baselines, progress=progress)


def _rows(summary: dict, **key) -> list[dict]:
    rows = []
    for policy, groups in summary["policies"].items():
        g = groups["all"]
        rows.append(
            {
                **key,
                "policy": policy,
                "worlds": g["worlds"],
                "successes": g["successes"],
                "success_rate": g["success_rate"],
                "ci95": g["ci95"],
                "mean_progress_frac": g["mean_progress_frac"],
                "mean_min_clearance_m": g["mean_min_clearance_m"],
            }
        )
    return rows


def run(cfg: Config, name: str, run_dir: str | Path, progress: bool = True, log=print) -> dict:
    if name not in STUDIES:
        raise AvoidError(f"unknown study '{name}'; choose one of: {', '.join(STUDIES)}")
    run_dir = Path(run_dir)
    out = run_dir / STUDIES_DIR / name
    out.mkdir(parents=True, exist_ok=True)
    sc = cfg.study

    result = {
        "format": STUDY_FORMAT,
        "version": STUDY_VERSION,
        "name": name,
        "run_dir": str(run_dir),
        "code": code_provenance(),
        "machine": machine_info(),
        "study_config": to_dict(sc),
    }
    if name in ("density", "appearance"):
        variant, ck = final_checkpoint(run_dir)
        result["checkpoint"] = {"variant": variant, "path": str(ck), "sha256": sha256_file(ck)}
        rows = []
        points = (
            [(f"{d:g}", {"obstacle_density": d}) for d in sc.densities]
            if name == "density"
            else list(APPEARANCE.items())
        )
        for i, (label, overrides) in enumerate(points):
            log(f"  {name}: {label}")
            worlds = _fresh_worlds(cfg, out / f"point{i}" / WORLDS_DIR, sc.worlds_per_point, sc.seed + i, overrides)
            s = _fly(cfg, ck, worlds, out / f"point{i}" / EVAL_DIR, True, progress)
            key = (
                {"density": overrides["obstacle_density"]}
                if name == "density"
                else {"variant": label, "overrides": overrides}
            )
            rows += _rows(s, **key)
        result["rows"] = rows
    elif name == "checkpoints":
        result["rows"] = _checkpoints(cfg, run_dir, out, progress, log)
    elif name == "models":
        result["rows"] = _models(cfg, run_dir, out, progress, log)
    elif name == "data":
        result["rows"] = _data(cfg, run_dir, out, progress, log)
    else:
        result["rows"] = _split(cfg, run_dir, out, progress, log)
    write_json(out / STUDY_JSON, result)
    write_text(out / "config.yaml", dump_config(cfg))
    plot_study(result, out / STUDY_PNG)
    return result


def _checkpoints(cfg: Config, run_dir: Path, out: Path, progress: bool, log) -> list[dict]:
    variant = cfg.study.checkpoints_variant
    kept = sorted((run_dir / variant / TRAIN_DIR / "checkpoints").glob("step_*.pt"))
    if not kept:
        raise AvoidError(
            f"{run_dir / variant / 'train' / 'checkpoints'}: no kept checkpoints; "
            f"run the pipeline with train.keep_checkpoints=true"
        )
    worlds = _fresh_worlds(cfg, out / WORLDS_DIR, cfg.study.worlds_per_point, cfg.study.seed)
    rows = []
    for ck in kept:
        log(f"  checkpoints: {ck.name}")
        score = _score(cfg, ck, run_dir / variant / CLIPS_DIR, worlds, out / ck.stem, progress)
        rows.append({"checkpoint": ck.name, "step": int(ck.stem.split("_")[1]), "sha256": sha256_file(ck), **score})
    return rows


def _split(cfg: Config, run_dir: Path, out: Path, progress: bool, log) -> list[dict]:
    """Train on the bc variant's demonstrations split by clip, with bc's own config and budget."""

    bc = run_dir / "bc"
    if not (bc / DEMOS_DIR).is_dir():
        raise AvoidError(f"{bc / 'demos'}: not found; the split study needs a pipeline run's bc variant")
    rows = []
    for split in ("episode", "clip"):
        c = copy.deepcopy(cfg)
        c.preprocess.split = split
        if split == "episode":  # the pipeline already made it: reuse its clips and checkpoint
            clips_dir, ck = bc / CLIPS_DIR, bc / TRAIN_DIR / CHECKPOINT
        else:
            log("  split: preprocess and train with the split by clip")
            clips_dir, ck = out / "clips_by_clip", out / "train_by_clip" / CHECKPOINT
            preprocess.run(c, [bc / DEMOS_DIR], clips_dir, progress=progress)
            train.run(c, clips_dir, ck.parent, progress=progress)
        off = offline_accuracy(ck, clips_dir, cfg.eval.device)
        data = ClipData(clips_dir)
        rows.append(
            {
                "split": split,
                "train_acc": off["train"]["accuracy"],
                "test_acc": off["test"]["accuracy"],
                "train_clips": off["train"]["clips"],
                "test_clips": off["test"]["clips"],
                "test_overlapping_train": overlap_share(data),
                "checkpoint": str(ck),
            }
        )
    return rows


def _score(c: Config, ck: Path, clips_dir: Path, worlds: Path, out: Path, progress: bool) -> dict:
    """A checkpoint's offline test accuracy and its closed-loop success on ``worlds`` (flown into ``out``)."""

    off = offline_accuracy(ck, clips_dir, c.eval.device, splits=("test",))
    g = _fly(c, ck, worlds, out, False, progress)["policies"]["network"]["all"]
    return {
        "test_acc": off["test"]["accuracy"],
        "worlds": g["worlds"],
        "successes": g["successes"],
        "success_rate": g["success_rate"],
        "ci95": g["ci95"],
    }


def _train_and_fly(c: Config, clips_dir: Path, out: Path, worlds: Path, progress: bool) -> dict:

    train.run(c, clips_dir, out / TRAIN_DIR, progress=progress)
    ck = out / TRAIN_DIR / CHECKPOINT
    return {**_score(c, ck, clips_dir, worlds, out / EVAL_DIR, progress), "checkpoint": str(ck)}


def _models(cfg: Config, run_dir: Path, out: Path, progress: bool, log) -> list[dict]:
    final, _ = final_checkpoint(run_dir)
    worlds = _fresh_worlds(cfg, out / WORLDS_DIR, cfg.study.worlds_per_point, cfg.study.seed)
    rows = []
    for data_name, clips_dir in (("bc", run_dir / "bc" / CLIPS_DIR), (final, run_dir / final / CLIPS_DIR)):
        for kind in cfg.study.model_kinds:
            log(f"  models: {kind} on {data_name}'s clips")
            c = copy.deepcopy(cfg)
            c.model.kind, c.train.epochs, c.train.init_from, c.train.keep_checkpoints = (
                kind,
                cfg.study.model_epochs,
                "",
                False,
            )
            rows.append(
                {
                    "kind": kind,
                    "data": data_name,
                    "epochs": c.train.epochs,
                    **_train_and_fly(c, clips_dir, out / data_name / kind, worlds, progress),
                }
            )
    return rows


def _data(cfg: Config, run_dir: Path, out: Path, progress: bool, log) -> list[dict]:

    worlds = _fresh_worlds(cfg, out / WORLDS_DIR, cfg.study.worlds_per_point, cfg.study.seed)

    bc_meta = ClipData(run_dir / "bc" / CLIPS_DIR).meta
    per_episode = bc_meta["frames"] / len(bc_meta["episodes"])
    rows = []
    for minutes in cfg.study.data_minutes:
        c = copy.deepcopy(cfg)
        c.record.noise.burst_prob = 0.0  # the bc variant's recording
        c.record.episodes = max(2, int(round(minutes * 60 * cfg.sim.control_hz / per_episode)))
        c.train.keep_checkpoints = False
        d = out / f"min{minutes:g}"
        log(f"  data: {minutes:g} min ({c.record.episodes} episodes)")
        record.run(c, run_dir / WORLDS_DIR, d / DEMOS_DIR, progress=progress)
        meta = preprocess.run(c, [d / DEMOS_DIR], d / CLIPS_DIR, progress=progress)
        rows.append(
            {
                "minutes": minutes,
                "episodes": c.record.episodes,
                "frames": meta["frames"],
                **_train_and_fly(c, d / CLIPS_DIR, d, worlds, progress),
            }
        )
    return rows


def overlap_share(data) -> float:
    """Share of test clips whose neighbour clip (ending one frame earlier or later in the same
    episode, so sharing all frames but one) is a training clip: what a split leaks."""
    train = np.zeros(len(data.labels), bool)
    train[data.clips("train")] = True
    ends = data.clips("test")
    if not len(ends):
        return 0.0
    starts = np.repeat(data.index["episode_start"], data.index["episode_length"])
    last = starts + np.repeat(data.index["episode_length"], data.index["episode_length"]) - 1
    before = (ends - 1 >= starts[ends]) & train[np.maximum(ends - 1, 0)]
    after = (ends + 1 <= last[ends]) & train[np.minimum(ends + 1, len(train) - 1)]
    return float(np.mean(before | after))


COLOURS = {"network": "tab:blue", "scripted": "tab:green", "straight": "tab:red"}


def plot_study(result: dict, path: Path) -> None:
    """study.png: each study drawn by its own function (PLOTS), on one figure."""
    import matplotlib  # matplotlib is slow to import, and only plotting needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # matplotlib is slow to import, and only plotting needs it

    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=110)
    PLOTS[result["name"]](ax, result["rows"])
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def _plot_policies(ax, rows: list[dict], key: str) -> None:
    """Success with its interval per point (a density, or an appearance variant), one line per policy."""
    keys = sorted({r[key] for r in rows}) if key == "density" else list(dict.fromkeys(r[key] for r in rows))
    xs = np.array(keys) if key == "density" else np.arange(len(keys))
    for p in ("network", "scripted", "straight"):
        pr = [next(r for r in rows if r["policy"] == p and r[key] == k) for k in keys]
        y = np.array([r["success_rate"] for r in pr])
        err = np.array([[y[i] - r["ci95"][0], r["ci95"][1] - y[i]] for i, r in enumerate(pr)]).T
        ax.errorbar(xs, 100 * y, yerr=100 * err, marker="o", capsize=3, label=p, color=COLOURS[p])
    if key == "density":
        ax.set_xlabel("obstacle density (obstacles per 100 m² of the obstacle zone)")
    else:
        ax.set_xticks(xs, keys, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("unseen worlds crossed, % (95% CI)")
    ax.legend()


def _plot_checkpoints(ax, rows: list[dict]) -> None:
    x = [100 * r["test_acc"] for r in rows]
    y = [100 * r["success_rate"] for r in rows]
    ax.plot(x, y, "o-", color="tab:blue")
    for r, xi, yi in zip(rows, x, y):
        ax.annotate(str(r["step"]), (xi, yi), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("offline test accuracy, % (episode split)")
    ax.set_ylabel("unseen worlds crossed, %")
    ax.set_title("each checkpoint of one run (labels: training step)", fontsize=9)


def _plot_models(ax, rows: list[dict]) -> None:
    kinds = list(dict.fromkeys(r["kind"] for r in rows))
    datas = list(dict.fromkeys(r["data"] for r in rows))
    w = 0.8 / max(1, len(datas))
    for j, dname in enumerate(datas):
        ys = [100 * next(r["success_rate"] for r in rows if r["kind"] == k and r["data"] == dname) for k in kinds]
        accs = [100 * next(r["test_acc"] for r in rows if r["kind"] == k and r["data"] == dname) for k in kinds]
        bars = ax.bar(np.arange(len(kinds)) + (j - (len(datas) - 1) / 2) * w, ys, w, label=f"trained on {dname}'s data")
        for b, a in zip(bars, accs):
            ax.annotate(
                f"{a:.0f}%",
                (b.get_x() + b.get_width() / 2, b.get_height()),
                ha="center",
                fontsize=7,
                xytext=(0, 2),
                textcoords="offset points",
            )
    ax.set_xticks(range(len(kinds)), kinds)
    ax.set_ylabel("unseen worlds crossed, % (labels: offline test acc)")
    ax.set_ylim(0, 110)
    ax.legend(fontsize=8)


def _plot_data(ax, rows: list[dict]) -> None:
    x = [r["minutes"] for r in rows]
    ax.errorbar(
        x,
        [100 * r["success_rate"] for r in rows],
        yerr=100 * np.array([[r["success_rate"] - r["ci95"][0], r["ci95"][1] - r["success_rate"]] for r in rows]).T,
        marker="o",
        capsize=3,
        label="unseen worlds crossed",
    )
    ax.plot(x, [100 * r["test_acc"] for r in rows], "s--", label="offline test accuracy")
    ax.set_xscale("log")
    ax.set_xticks(x, [f"{v:g}" for v in x])
    ax.set_xlabel("minutes of demonstrations")
    ax.set_ylabel("%")
    ax.legend(fontsize=8)


def _plot_split(ax, rows: list[dict]) -> None:
    names = [r["split"] for r in rows]
    w = 0.35
    ax.bar(np.arange(2) - w / 2, [100 * r["train_acc"] for r in rows], w, label="train")
    ax.bar(np.arange(2) + w / 2, [100 * r["test_acc"] for r in rows], w, label="test")
    ax.set_xticks(range(2), [f"split by {n}" for n in names])
    ax.set_ylabel("offline accuracy, %")
    ax.set_ylim(0, 100)
    ax.legend()


PLOTS = {
    "density": lambda ax, rows: _plot_policies(ax, rows, "density"),
    "appearance": lambda ax, rows: _plot_policies(ax, rows, "variant"),
    "checkpoints": _plot_checkpoints,
    "models": _plot_models,
    "data": _plot_data,
    "split": _plot_split,
}
