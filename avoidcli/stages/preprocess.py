"""`avoid preprocess`: grayscale, resize, clips of T frames, and a 7:3 split by episode.

The functions that turn camera frames into model input (``to_model_frames``) and
frames into clips (``clip_windows``, ``ClipBuffer``) are the only copies of that logic:
training reads what they wrote, and closed-loop evaluation calls them on live frames,
so the network sees in flight exactly what it saw in training.

Writes into the output folder::

    <out>/
      frames.npy    uint8 (F, h, w)   every frame of every kept episode, grayscale and resized,
                                      episodes one after another; stored once
      index.npz     (format below)    clips are windows into frames.npy, never copies
      meta.json     format avoid.clips v1 (v2 with depth or heading arrays): clip_length,
                    image_size [h, w], class_names,
                    counts per split and class, the episodes (source folder and file, world,
                    outcome, split, first frame, length), the sources' manifest hashes, config,
                    files {name: sha256} of frames.npy, index.npz and config.yaml (checked
                    whenever the clips are opened); written last
      config.yaml   the resolved config

``index.npz``::

    episode_start   int64 (E,)   index in frames.npy of each episode's first frame
    episode_length  int64 (E,)   frames per episode
    episode_split   uint8 (E,)   0 train, 1 test (whole episodes: no episode on both sides;
                                 each demonstrations folder split 7:3 on its own); 2 with
                                 preprocess.split=clip, where clips are split one by one
    labels          uint8 (F,)   the command at each frame (0 left, 1 right, 2 straight)
    train_clips     int64 (Ct,)  the last frame of each training clip
    test_clips      int64 (Cv,)  the last frame of each test clip
    depth_scan      float16 (F, D)  with preprocess.depth_bins = D only (then meta.json is version 2
                                 and holds depth_bins): each frame's depth scan in metres (the
                                 episode's depth_scan_m, columns min-pooled into D bins, left to right)
    heading_rad     float32 (F,)    with preprocess.heading only (meta.json version 2, heading: true):
                                 the drone's heading at each frame, from the episode's poses
    flow_scan       float16 (F, B)  with preprocess.flow_bins = B only (meta.json version 2, flow_bins):
                                 each frame's flow scan in pixels a tick (the episode's flow_scan_px,
                                 each of B bins of columns the flow of its nearest surface)
    label_weight    float32 (F,)    where some frame's label is not the labeller's (takeover files'
                                 network ticks), or preprocess.switch_weight is not 1 (meta.json
                                 version 2, label_weights: true): 1, or preprocess.passed_weight for
                                 those frames, times switch_weight for frames within
                                 switch_window_ticks of a change of label; a frame of weight 0 ends
                                 no clip (it is only history), the others weigh their clip's loss

Clip ``e`` is frames ``e-T+1 .. e`` of its episode, labelled with ``labels[e]``; where
that reaches before the episode's first frame, the first frame is repeated (a drone
that has just started has seen nothing earlier), so every frame ends one clip.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from avoidcli import CLASS_NAMES
from avoidcli.config import Config, dump_config, to_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.clips import CLIPS_FORMAT, CLIPS_VERSION, CLIPS_VERSION_EXTRA
from avoidcli.formats.episode import load_episode, read_manifest
from avoidcli.sim.observation import to_model_frames
from avoidcli.util.fileio import (
    atomic_path,
    check_free_disk,
    file_hashes,
    save_npz,
    sha256_file,
    write_json,
    write_text,
)
from avoidcli.util.paths import CLIP_FRAMES, CLIP_INDEX, CLIP_META, MANIFEST, RESOLVED_CONFIG


# ------------------------------------------------------------------------- run
def shift_labels(labels: np.ndarray, lag_ticks: int) -> np.ndarray:
    """Frame t takes the label of frame t + lag_ticks (the command a person gave, late, for what
    frame t showed); the last lag_ticks frames keep the episode's final command."""
    if lag_ticks <= 0 or len(labels) == 0:
        return labels
    idx = np.minimum(np.arange(len(labels)) + lag_ticks, len(labels) - 1)
    return labels[idx]


def split_episodes(n: int, test_fraction: float, seed: int, source_index: int = 0) -> np.ndarray:
    """0 train / 1 test per episode of one demonstrations folder: a permutation seeded by
    ``[seed, source_index]``, ``round(n * test_fraction)`` to test (at least one on each side
    when there are two or more episodes and the fraction is > 0). Each folder is split on its
    own, so aggregating another folder (DAgger) never moves an episode across the split."""
    n_test = int(round(n * test_fraction))
    if test_fraction > 0 and n >= 2:
        n_test = min(max(n_test, 1), n - 1)
    split = np.zeros(n, np.uint8)
    perm = np.random.default_rng([seed, source_index]).permutation(n)
    split[perm[:n_test]] = 1
    return split


def run(cfg: Config, demo_dirs: list[str | Path], out: str | Path, progress: bool = True) -> dict:
    """Preprocess the episodes of ``demo_dirs`` (aggregated, in order) into ``out``."""
    pp = cfg.preprocess
    out = Path(out)
    if not demo_dirs:
        raise AvoidError("preprocess: no demonstrations given; pass --demos DIR (repeatable)")
    h, w = pp.image_size
    if cfg.sim.privileged_flow and w != 2 * h:  # the flow image lies beside each frame: twice as wide
        raise AvoidError(
            f"preprocess: preprocess.image_size is [{h}, {w}], but sim.privileged_flow puts the flow beside "
            f"each frame, twice as wide; use --set preprocess.image_size=[{h},{2 * h}]"
        )
    episodes, sources = _gather_episodes(demo_dirs)
    kept, excluded = _usable_episodes(episodes, pp, demo_dirs)
    # the 7:3 split by episode, drawn per source folder (aggregating more folders keeps each one's split)
    split = np.zeros(len(kept), np.uint8)
    for k in range(len(demo_dirs)):
        mine = [i for i, e in enumerate(kept) if e["source_index"] == k]
        split[mine] = split_episodes(len(mine), pp.test_fraction, pp.seed, k)
    lengths = np.array([e["length"] for e in kept], np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    total = int(lengths.sum())
    lag_ticks = int(round(pp.label_lag_ms / 1000.0 * cfg.sim.control_hz))
    labels, depth, heading, labelled, flow = _write_frames(out, kept, starts, lengths, pp, lag_ticks, progress)
    if pp.split == "clip":  # every clip on its own: the leaky split, for comparison only
        frame_split = (np.random.default_rng([pp.seed, 7]).random(total) < pp.test_fraction).astype(np.uint8)
        split = np.full(len(kept), 2, np.uint8)  # 2: the episode's clips are on both sides
    else:
        frame_split = np.repeat(split, lengths)
    index, extra = _clip_index(pp, starts, lengths, split, labels, frame_split, labelled, depth, heading, flow)
    save_npz(out / CLIP_INDEX, {k: v for k, v in index.items() if k != "frame_split"})
    meta = {
        "format": CLIPS_FORMAT,
        "version": CLIPS_VERSION_EXTRA if extra else CLIPS_VERSION,
        **extra,
        "clip_length": pp.clip_length,
        "image_size": list(pp.image_size),
        "class_names": list(CLASS_NAMES),
        "frames": total,
        "counts": _split_counts(labels, index["frame_split"], starts, lengths),
        "excluded_crashed": len(excluded),
        "sources": sources,
        "split": pp.split,
        "label_lag_ticks": lag_ticks,
        "pilots": _pilot_balance(kept, starts, lengths, labels),
        "episodes": [_episode_entry(e, sp, s, n) for e, sp, s, n in zip(kept, split, starts, lengths)],
        "config": to_dict(pp),
    }
    write_text(out / RESOLVED_CONFIG, dump_config(cfg))
    meta["files"] = file_hashes(out, (CLIP_FRAMES, CLIP_INDEX, RESOLVED_CONFIG))
    write_json(out / CLIP_META, meta)  # last: a folder with meta.json is a finished one
    return meta


def near_a_switch(labels: np.ndarray, starts: np.ndarray, lengths: np.ndarray, window: int) -> np.ndarray:
    """Per frame: whether a change of label (the command differs from the frame before, in the same
    episode) lies within ``window`` frames of it, before or after. Behaviour cloning from clips with
    history copies the last command; the frames where the teacher changes its mind are the ones that
    teach when to turn (the copycat problem, Wen et al. 2020)."""
    near = np.zeros(len(labels), bool)
    kernel = np.ones(2 * window + 1, np.int64)
    for start, n in zip(starts, lengths):
        mine = labels[start : start + n]
        change = np.zeros(n, np.int64)
        change[1:] = mine[1:] != mine[:-1]
        # full[t + window] sums the changes of frames t - window .. t + window
        near[start : start + n] = np.convolve(change, kernel, mode="full")[window : window + n] > 0
    return near


def _clip_index(pp, starts, lengths, split, labels, frame_split, labelled, depth, heading, flow) -> tuple[dict, dict]:
    """index.npz's arrays (and, under 'frame_split', each frame's side: 0 train, 1 test, 255 no clip
    ends there), and meta.json's fields for the optional arrays of version 2."""
    total = int(lengths.sum())
    all_ends = np.arange(total, dtype=np.int64)
    label_weight = None
    if not labelled.all():  # takeover files: the person's ticks are the labels, the network's weigh passed_weight
        label_weight = np.where(labelled, 1.0, pp.passed_weight).astype(np.float32)
        frame_split = np.where(label_weight > 0, frame_split, 255)  # weight 0: history only, no clip ends there
    if pp.switch_weight != 1.0:  # key frames: those near a change of the teacher's command weigh more
        near = near_a_switch(labels, starts, lengths, pp.switch_window_ticks)
        label_weight = (1.0 if label_weight is None else label_weight) * np.where(near, pp.switch_weight, 1.0)
        label_weight = label_weight.astype(np.float32)
    index = {
        "episode_start": starts,
        "episode_length": lengths,
        "episode_split": split,
        "labels": labels,
        "train_clips": all_ends[frame_split == 0],
        "test_clips": all_ends[frame_split == 1],
    }
    extra = {}  # the optional per-frame arrays of version 2, named in meta.json
    if depth is not None:
        index["depth_scan"], extra["depth_bins"] = depth, pp.depth_bins
    if heading is not None:
        index["heading_rad"], extra["heading"] = heading, True
    if flow is not None:
        index["flow_scan"], extra["flow_bins"] = flow, pp.flow_bins
    if label_weight is not None:
        index["label_weight"], extra["label_weights"] = label_weight, True
    index["frame_split"] = frame_split
    return index, extra


def _episode_entry(e: dict, side: int, start: int, length: int) -> dict:
    """meta.json's entry of one episode: where it came from, its side of the split, where its frames are."""
    return {
        "source": e["source"],
        "file": e["file"],
        "world": e["world"],
        "outcome": e["outcome"],
        "split": ("train", "test", "both")[side],
        "start": int(start),
        "length": int(length),
    }


def _gather_episodes(demo_dirs) -> tuple[list[dict], list[dict]]:
    """Every episode the demonstrations manifests list, in order, and one row per source folder."""
    episodes, sources = [], []
    for k, d in enumerate(demo_dirs):
        d = Path(d)
        m = read_manifest(d)
        sources.append({"folder": str(d), "manifest_sha256": sha256_file(d / MANIFEST), "episodes": len(m["episodes"])})
        for e in m["episodes"]:
            if not (d / e["file"]).is_file():
                raise AvoidError(f"{d / MANIFEST}: lists {e['file']}, which is missing; rerun 'avoid record --out {d}'")
            episodes.append({"source": str(d), "source_index": k, **e})
    return episodes, sources


def _usable_episodes(episodes: list[dict], pp, demo_dirs) -> tuple[list[dict], list[dict]]:
    """The episodes kept, and the crashed demonstrations left out.

    A crashed demonstration is the labeller's own failure: left out by default. When noise or
    a network flew (relabelled), the crash is theirs and the labels are the corrections we want."""

    def crashed_demo(e: dict) -> bool:
        return e["outcome"] == "crash" and not e.get("relabelled", False) and not pp.include_crashed

    excluded = [e for e in episodes if crashed_demo(e)]
    kept = [e for e in episodes if not crashed_demo(e) and e["length"] > 0]
    if not kept:
        raise AvoidError(
            f"preprocess: no usable episodes in {', '.join(map(str, demo_dirs))} "
            f"({len(excluded)} crashed); record more, or set preprocess.include_crashed=true"
        )
    longest = max(e["length"] for e in kept)
    if pp.clip_length > longest:
        raise AvoidError(
            f"preprocess.clip_length={pp.clip_length} frames is longer than every episode in "
            f"{', '.join(map(str, demo_dirs))} (the longest has {longest}); lower preprocess.clip_length"
        )
    return kept, excluded


def pool_depth_scan(scan_m: np.ndarray, bins: int) -> np.ndarray:
    """(N, W) depth scans min-pooled into (N, bins) float16: the nearest surface in each bin of columns."""
    if scan_m.shape[1] < bins:
        raise ValueError(f"a depth scan of {scan_m.shape[1]} columns cannot fill {bins} bins")
    return np.stack([part.min(axis=1) for part in np.array_split(scan_m, bins, axis=1)], axis=1).astype(np.float16)


def pool_flow_scan(flow_px: np.ndarray, scan_m: np.ndarray, bins: int) -> np.ndarray:
    """(N, W) flow scans in (N, bins) float16: in each bin of columns, the flow of its nearest surface
    (the column ``pool_depth_scan`` takes the bin's depth from), so an obstacle's motion is not averaged
    away with the wall behind it."""
    if flow_px.shape[1] < bins:
        raise ValueError(f"a flow scan of {flow_px.shape[1]} columns cannot fill {bins} bins")
    out = [
        np.take_along_axis(f, d.argmin(axis=1)[:, None], axis=1)[:, 0]
        for f, d in zip(np.array_split(flow_px, bins, axis=1), np.array_split(scan_m, bins, axis=1))
    ]
    return np.stack(out, axis=1).astype(np.float16)


def _checked_scans(ep: dict, path: Path, pp) -> None:
    """The episode has the privileged scans preprocess.depth_bins and flow_bins pool, wide enough."""
    if "depth_scan_m" not in ep:
        raise AvoidError(
            f"{path}: has no depth scan (an avoid.episode v1 file); record it again with this avoid, or set "
            "preprocess.depth_bins=0 and preprocess.flow_bins=0"
        )
    if ep["depth_scan_m"].shape[1] < max(pp.depth_bins, pp.flow_bins):
        raise AvoidError(
            f"{path}: its depth scan has {ep['depth_scan_m'].shape[1]} columns, fewer than preprocess.depth_bins="
            f"{pp.depth_bins} or flow_bins={pp.flow_bins}; lower them"
        )
    if pp.flow_bins and "flow_scan_px" not in ep:
        raise AvoidError(
            f"{path}: has no flow scan; record it with --set record.flow_scan=true, or set preprocess.flow_bins=0"
        )


def _write_frames(out: Path, kept: list[dict], starts, lengths, pp, lag_ticks: int, progress: bool) -> tuple:
    """frames.npy, every kept frame once as the network sees it, written through a memory map; the
    labels; the depth scans (preprocess.depth_bins) and the headings (preprocess.heading), or None;
    whether each label is the labeller's; the flow scans (preprocess.flow_bins), or None."""
    from tqdm import tqdm  # only long loops show progress

    total = int(lengths.sum())
    h, w = pp.image_size
    labels = np.empty(total, np.uint8)
    depth = np.empty((total, pp.depth_bins), np.float16) if pp.depth_bins else None
    heading = np.empty(total, np.float32) if pp.heading else None
    flow = np.empty((total, pp.flow_bins), np.float16) if pp.flow_bins else None
    labelled = np.ones(total, bool)  # whether each frame's label is the labeller's (episode v2's labelled)
    check_free_disk(out, total * (h * w + 17), f"preprocessing {total} frames at {h}x{w}")  # frames, labels, index
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / CLIP_FRAMES) as tmp:
        frames = np.lib.format.open_memmap(tmp, mode="w+", dtype=np.uint8, shape=(total, h, w))

        def convert(job) -> None:
            e, s, n = job
            # The manifest holds each episode's content hash: a truncated, corrupted or swapped
            # file is refused by name before a byte of it reaches the clips
            ep = load_episode(Path(e["source"]) / e["file"], e.get("sha256"), Path(e["source"]) / MANIFEST)
            if len(ep["labels"]) != n:
                raise AvoidError(
                    f"{Path(e['source']) / e['file']}: holds {len(ep['labels'])} frames, its manifest says {n}; "
                    "record again"
                )
            frames[s : s + n] = to_model_frames(ep["frames"], (h, w))
            labels[s : s + n] = shift_labels(ep["labels"], lag_ticks)
            if depth is not None or flow is not None:
                _checked_scans(ep, Path(e["source"]) / e["file"], pp)
            if depth is not None:
                depth[s : s + n] = pool_depth_scan(ep["depth_scan_m"], pp.depth_bins)
            if flow is not None:
                flow[s : s + n] = pool_flow_scan(ep["flow_scan_px"], ep["depth_scan_m"], pp.flow_bins)
            if heading is not None:
                heading[s : s + n] = ep["poses"][:, 2]
            if "labelled" in ep:  # shifted with the labels: frame t is labelled where tick t + lag was
                labelled[s : s + n] = shift_labels(ep["labelled"], lag_ticks)

        # Threads overlap reading one episode with converting another (numpy and OpenCV
        # release the GIL); each writes its own slice, so the result does not depend on order.
        jobs = list(zip(kept, starts, lengths))
        with ThreadPoolExecutor(max_workers=2) as pool:
            for _ in tqdm(
                pool.map(convert, jobs), total=len(jobs), desc="preprocess", unit="episode", disable=not progress
            ):
                pass
        frames.flush()
        frames = None  # release the memory map before the file is renamed
    return labels, depth, heading, labelled, flow


def _pilot_balance(kept: list[dict], starts, lengths, labels: np.ndarray) -> dict[str, dict]:
    """Class balance per pilot (keystroke files name theirs; the scripted pilot is 'scripted')."""
    pilots: dict[str, dict] = {}
    for e, s0, n in zip(kept, starts, lengths):
        # manifest rows of keystroke replays carry pilot_name; the others were labelled by the scripted pilot
        who = (e["pilot_name"] or "unnamed") if "pilot_name" in e else "scripted"
        row = pilots.setdefault(who, {"episodes": 0, "frames": 0, **{c: 0 for c in CLASS_NAMES}})
        row["episodes"] += 1
        row["frames"] += int(n)
        for i, c in enumerate(CLASS_NAMES):
            row[c] += int((labels[s0 : s0 + n] == i).sum())
    return pilots


def _split_counts(labels: np.ndarray, frame_split: np.ndarray, starts, lengths) -> dict[str, dict]:
    counts = {}
    for name, code in (("train", 0), ("test", 1)):
        lab = labels[frame_split == code]
        in_split = [(frame_split[s : s + n] == code).any() for s, n in zip(starts, lengths)]
        counts[name] = {
            "episodes": int(np.sum(in_split)),
            "clips": int(len(lab)),
            **{c: int((lab == i).sum()) for i, c in enumerate(CLASS_NAMES)},
        }
    return counts
