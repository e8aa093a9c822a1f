"""`avoid dagger`: rounds of DAgger (Ross, Gordon & Bagnell 2011), each stage through files.

Round ``r`` (1-based) writes::

    <out>/dagger<r>/
      demos/    record: the round-(r-1) network flies (the scripted pilot with chance
                beta * beta_decay^(r-1) per tick), the scripted pilot labels every frame
      clips/    preprocess: the base demonstrations and every round's demos so far, aggregated
      train/    train: warm-started from round r-1's checkpoint, dagger.epochs epochs
      eval/     eval (unless --no-eval): the same unseen worlds as every other variant

Episode seeds of round ``r`` are ``[record.seed + 1000 r, i]``: new starts every round.

With ``dagger.labeller`` 'human' (HG-DAgger, Kelly et al. 2019) the round's demos come from the
person's stand-in instead: it watches the round's network fly ``dagger.episodes`` flights of the
train worlds and takes over when a crash is near; ``<out>/dagger<r>/keys/`` holds its keystroke
files (avoid-keys 3), which record replays into ``demos/``. Only the takeover ticks are labels
(preprocess.passed_weight can add the ticks it let pass). With ``dagger.person`` a person flies
the round's flights at the keyboard instead, in ``avoid fly``'s front end. The round's summary gains
``attention``: flights, minutes watched, ticks at the keys and in control, takeovers.

With ``dagger.validation_worlds`` > 0, gen-world makes that many validation corridors from
``dagger.validation_seed`` into ``<out>/validation_worlds/``, the starting network and every
round fly them (``<out>/dagger<r>/validation/``, an eval folder without baselines), and the
best by validation success (then mean progress, then the later round) is the result:
choosing never looks at the test worlds. ``dagger.patience`` rounds without a better
validation score end the rounds early.

With ``dagger.members`` M >= 2 (EnsembleDAgger, Menda, Driggs-Campbell & Kochenderfer 2019), each
round also trains M - 1 more networks on its clips (``train.seed + k``, each warm-started from its
own member of the round before) into ``dagger<r>/train-m<k>/`` and writes ``dagger<r>/ensemble.json``
(avoid.ensemble v1, member 0 the round's own network); round r + 1 flies that ensemble, and the
scripted pilot flies each tick where the members disagree by more than ``dagger.gate_std``
(record.gate_std) as well as with chance beta. Round 1 flies the start's single network.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

from avoidcli.config import Config
from avoidcli.errors import AvoidError
from avoidcli.formats.eval_summary import EvalSummary
from avoidcli.formats.world import load_worlds
from avoidcli.human import fly
from avoidcli.learn.policies import write_ensemble
from avoidcli.stages import eval as evaluate
from avoidcli.stages import eval_cluster, gen_world, preprocess, record, train
from avoidcli.util.paths import CHECKPOINT, CLIPS_DIR, DEMOS_DIR, EVAL_DIR, TRAIN_DIR

VALIDATION_DIR = "validation"  # dagger<r>/validation/: the round's flights on the validation worlds
VALIDATION_WORLDS_DIR = "validation_worlds"
ENSEMBLE = "ensemble.json"  # dagger<r>/ensemble.json: the round's members as one (dagger.members >= 2)


def validation_score(summary: EvalSummary) -> tuple[float, float]:
    """What rounds are ranked by: validation success rate, then mean progress."""
    net = summary["policies"]["network"]["all"]
    return (net["success_rate"], net["mean_progress_frac"])


def fly_validation(cfg: Config, checkpoint, worlds: Path, out: Path, progress: bool, cluster=None) -> EvalSummary:
    """``checkpoint`` on the validation worlds alone (``eval.fly_worlds``; on ``cluster``, as its tasks)."""
    vcfg = evaluate.only_these_worlds(cfg, baselines=False)
    run = eval_cluster.run_eval(vcfg, checkpoint, out, cluster, world_sources=[str(worlds)], progress=progress)
    return run.summary


KEYS_DIR = "keys"  # dagger<r>/keys/: the stand-in's keystroke files (labeller human)


def train_worlds(worlds, cfg: Config) -> list[Path]:
    """The world files a round's stand-in flies: those of record.world_kind in ``worlds``, by name."""
    kind = None if cfg.record.world_kind == "any" else cfg.record.world_kind
    return [Path(worlds) / f"{w.name}.yaml" for w in load_worlds(worlds, kind=kind)]


def human_demos(
    cfg: Config,
    worlds,
    out: Path,
    episodes: int,
    checkpoint: str = "",
    noise_prob: float = 0.0,
    person: str = "",
    progress: bool = True,
    on_episode=None,
) -> tuple[dict, dict]:
    """Demonstrations flown in real time: the stand-in (or ``person``) flies ``episodes`` flights
    of the train worlds, seeded by record.seed, each saved in ``out/keys/`` (with ``checkpoint`` the
    network flies and they take over; with ``noise_prob`` DART bursts), then record replays the
    files into ``out/demos/``. Returns record's summary and the flights' attention cost."""
    flown = fly.fly_stand_in(
        cfg,
        train_worlds(worlds, cfg),
        out / KEYS_DIR,
        episodes,
        cfg.record.seed,
        checkpoint=checkpoint,
        noise_prob=noise_prob,
        person=person,
        progress=progress,
        start_jitter=(cfg.pipeline.start_jitter_y_m, cfg.pipeline.start_jitter_heading_deg),
    )
    demos = record.run(
        cfg, worlds, out / DEMOS_DIR, keys_files=flown["files"], progress=progress, on_episode=on_episode
    )
    return demos, flown["attention"]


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


def run(
    cfg: Config,
    worlds: str | Path,
    base_demos: list[str | Path],
    checkpoint: str | Path,
    out: str | Path,
    evaluate_rounds: bool = True,
    progress: bool = True,
    on_round=None,
    baseline_cache: str | Path | None = None,
    cluster=None,
    on_episode=None,
) -> list[dict]:
    """Run ``cfg.dagger.rounds`` rounds from ``checkpoint`` (each round's recording and evals as tasks
    on ``cluster``, a Ray cluster, where given: the same files; each episode file to ``on_episode``
    once written, as record hands them); return one summary per round."""
    if cfg.dagger.rounds < 1:
        raise AvoidError("dagger.rounds must be >= 1")
    out, demos, results, dc = Path(out), [Path(d) for d in base_demos], [], cfg.dagger
    best = None  # (score, round) of the best network so far by validation; round 0 = the starting network
    if dc.validation_worlds:
        val_worlds = validation_worlds(cfg, out / VALIDATION_WORLDS_DIR)
        start = fly_validation(cfg, checkpoint, val_worlds, out / "dagger0" / VALIDATION_DIR, progress, cluster)
        best = (validation_score(start), 0)
    members = [checkpoint] * dc.members  # EnsembleDAgger: each member's last checkpoint (round 0: the start's)
    for r in range(1, cfg.dagger.rounds + 1):
        round_cfg = round_config(cfg, r, str(checkpoint))
        d = out / f"dagger{r}"
        if r > 1 and dc.members > 1:  # the round before's members fly as one, the teacher where they disagree
            round_cfg.record.checkpoint, round_cfg.record.gate_std = str(out / f"dagger{r - 1}" / ENSEMBLE), dc.gate_std
        res = _round(
            round_cfg, r, worlds, demos, checkpoint, d, evaluate_rounds, progress, baseline_cache, cluster, on_episode
        )
        checkpoint = d / TRAIN_DIR / CHECKPOINT
        if dc.members > 1:
            members = _train_members(round_cfg, members, d, progress)
            res["ensemble"] = str(d / ENSEMBLE)
        if best is not None and r == 1:  # the starting network's score, for the report's row of it
            res["start_validation"] = _validation_entry(best[0], start)
        if best is not None:
            t = time.perf_counter()
            val = fly_validation(round_cfg, checkpoint, val_worlds, d / VALIDATION_DIR, progress, cluster)
            res["stages_s"]["validation"] = time.perf_counter() - t
            score = validation_score(val)
            res["validation"] = _validation_entry(score, val)
            if score >= best[0]:  # ties go to the later round: more data, the same validation score
                best = (score, r)
            res["best_round"] = best[1]
        results.append(res)
        if on_round:
            on_round(res)
        if best is not None and dc.patience and r - best[1] >= dc.patience:
            break
    return results


def validation_worlds(cfg: Config, folder: Path) -> Path:
    """The rounds' validation corridors (``dagger.validation_worlds`` of them, their own seed), made in ``folder``."""
    dc = cfg.dagger
    gen_world.run(
        cfg,
        folder,
        kinds=("test",),
        count=dc.validation_worlds,
        seed=dc.validation_seed,
        prefix="validation",
        progress=False,
    )
    return folder


def _round(
    round_cfg: Config,
    r: int,
    worlds,
    demos: list[Path],
    checkpoint,
    d: Path,
    evaluate_rounds: bool,
    progress: bool,
    baseline_cache,
    cluster=None,
    on_episode=None,
) -> dict:
    """Round ``r``: record with the network flying (or the person's stand-in taking over), preprocess
    every demonstration so far (``demos`` grows by this round's), train warm-started, and eval."""
    dc = round_cfg.dagger
    stages, t = {}, time.perf_counter()
    attention = None
    if dc.labeller == "human":  # the stand-in flies with the network, its takeovers the labels
        rec, attention = human_demos(
            round_cfg, worlds, d, dc.episodes, str(checkpoint), 0.0, dc.person, progress, on_episode
        )
    else:
        rec = record.run(round_cfg, worlds, d / DEMOS_DIR, progress=progress, cluster=cluster, on_episode=on_episode)
    demos.append(d / DEMOS_DIR)
    stages["record"], t = time.perf_counter() - t, time.perf_counter()
    meta = preprocess.run(round_cfg, demos, d / CLIPS_DIR, progress=progress)
    stages["preprocess"], t = time.perf_counter() - t, time.perf_counter()
    tr = train.run(round_cfg, d / CLIPS_DIR, d / TRAIN_DIR, progress=progress)
    stages["train"], t = time.perf_counter() - t, time.perf_counter()
    checkpoint = d / TRAIN_DIR / CHECKPOINT
    ev = None
    if evaluate_rounds:
        ev = eval_cluster.run_eval(
            round_cfg,
            checkpoint,
            d / EVAL_DIR,
            cluster,
            clips_dir=d / CLIPS_DIR,
            progress=progress,
            baseline_cache=baseline_cache,
        )
        stages["eval"] = time.perf_counter() - t
    return {
        "round": r,
        "beta": round_cfg.record.beta,
        "record": rec,
        "clips": meta,
        "train": tr,
        "eval": ev,
        "checkpoint": str(checkpoint),
        "dir": str(d),
        "stages_s": stages,
        **({"attention": attention} if attention is not None else {}),
    }


def _train_members(round_cfg: Config, members: list, d: Path, progress: bool) -> list[Path]:
    """EnsembleDAgger's other members of round ``d``: member k trained on the round's clips with
    train.seed + k, warm-started from its own checkpoint of the round before, into train-m<k>/;
    then the round's ensemble file of all of them (member 0: the round's own network)."""
    trained = [d / TRAIN_DIR / CHECKPOINT]
    for k in range(1, len(members)):
        mcfg = copy.deepcopy(round_cfg)
        mcfg.train.seed, mcfg.train.init_from = round_cfg.train.seed + k, str(members[k])
        train.run(mcfg, d / CLIPS_DIR, d / f"{TRAIN_DIR}-m{k}", progress=progress)
        trained.append(d / f"{TRAIN_DIR}-m{k}" / CHECKPOINT)
    write_ensemble(trained, d / ENSEMBLE)
    return trained


def _validation_entry(score: tuple[float, float], summary: EvalSummary) -> dict:
    return {"success_rate": score[0], "mean_progress_frac": score[1], "group": summary["policies"]["network"]["all"]}
