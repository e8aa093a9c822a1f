import copy

import numpy as np
import pytest
from conftest import tiny_config

from avoidcli.formats.clips import ClipData, clip_windows
from avoidcli.formats.episode import load_episode
from avoidcli.sim.observation import ClipBuffer, to_model_frames
from avoidcli.stages import gen_world, preprocess, record


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("clips")
    cfg = tiny_config(tmp, "record.episodes=10")
    gen_world.run(cfg, tmp / "worlds", progress=False)
    record.run(cfg, tmp / "worlds", tmp / "demos", progress=False)
    meta = preprocess.run(cfg, [tmp / "demos"], tmp / "clips", progress=False)
    return cfg, tmp, meta


def test_split_is_7_to_3_by_episode(run):
    cfg, tmp, meta = run
    data = ClipData(tmp / "clips")
    split = data.index["episode_split"]
    assert (split == 1).sum() == 3 and (split == 0).sum() == 7
    starts, lengths = data.index["episode_start"], data.index["episode_length"]
    ep_of_frame = np.repeat(np.arange(len(starts)), lengths)
    train_eps = set(ep_of_frame[data.windows(data.clips("train")).ravel()])
    test_eps = set(ep_of_frame[data.windows(data.clips("test")).ravel()])
    assert train_eps.isdisjoint(test_eps)  # no episode, and no frame of one, on both sides
    assert len(data.clips("train")) + len(data.clips("test")) == meta["frames"]
    assert meta["counts"]["train"]["clips"] == len(data.clips("train"))


def test_clip_split_puts_episodes_on_both_sides(run):
    # The leaky split kept for the split study: clips drawn one by one, so one episode's
    # overlapping clips land on both sides; the same frames, the same clips in all.
    cfg, tmp, meta = run
    cfg = copy.deepcopy(cfg)  # the module's fixture stays as it was, whatever the test order
    cfg.preprocess.split = "clip"
    leaky = preprocess.run(cfg, [tmp / "demos"], tmp / "clips_by_clip", progress=False)
    data = ClipData(tmp / "clips_by_clip")
    assert leaky["split"] == "clip" and leaky["frames"] == meta["frames"]
    assert set(data.index["episode_split"]) == {2}
    starts, lengths = data.index["episode_start"], data.index["episode_length"]
    ep_of_frame = np.repeat(np.arange(len(starts)), lengths)
    both = set(ep_of_frame[data.clips("train")]) & set(ep_of_frame[data.clips("test")])
    assert len(both) == len(starts)  # every episode has clips on both sides
    n_test = len(data.clips("test"))
    assert abs(n_test / meta["frames"] - cfg.preprocess.test_fraction) < 0.05
    assert leaky["counts"]["train"]["clips"] + leaky["counts"]["test"]["clips"] == meta["frames"]


def test_frames_are_stored_once(run):
    cfg, tmp, meta = run
    T = cfg.preprocess.clip_length
    h, w = cfg.preprocess.image_size
    frames_bytes = meta["frames"] * h * w
    on_disk = sum(p.stat().st_size for p in (tmp / "clips").iterdir())
    assert on_disk < 1.2 * frames_bytes + 200_000  # about one copy of the frames
    assert on_disk < T * frames_bytes / 2  # far from T copies


def test_clips_are_grayscale_resized_windows_labelled_at_their_last_frame(run):
    cfg, tmp, meta = run
    data = ClipData(tmp / "clips")
    ep = load_episode(tmp / "demos" / "episode_00000.npz")
    e0 = meta["episodes"][0]
    assert e0["file"] == "episode_00000.npz"
    ends = np.arange(e0["start"], e0["start"] + e0["length"])
    x, y = data.batch(ends)
    assert x.shape == (len(ends), cfg.preprocess.clip_length, 16, 16) and x.dtype == np.uint8
    assert np.array_equal(y, ep["labels"])
    expect = to_model_frames(ep["frames"], (16, 16))
    assert np.array_equal(x[:, -1], expect)
    assert np.array_equal(x[0], np.repeat(expect[:1], cfg.preprocess.clip_length, axis=0))  # padded at the start


def test_live_clip_buffer_matches_the_stored_clips(run):
    cfg, tmp, meta = run
    data = ClipData(tmp / "clips")
    ep = load_episode(tmp / "demos" / "episode_00000.npz")
    buf = ClipBuffer(cfg.preprocess.clip_length, tuple(cfg.preprocess.image_size))
    x, _ = data.batch(np.arange(meta["episodes"][0]["length"]))
    for i, frame in enumerate(ep["frames"]):
        assert np.array_equal(buf.push(frame), x[i])


def test_crashed_excluded_by_default_and_aggregation(run, tmp_path):
    cfg, tmp, meta = run
    # aggregate the same folder twice: twice the episodes, still a clean split
    m2 = preprocess.run(cfg, [tmp / "demos", tmp / "demos"], tmp_path / "agg", progress=False)
    assert m2["frames"] == 2 * meta["frames"]
    assert sum(e["outcome"] == "crash" for e in m2["episodes"]) == 0


def test_clip_windows_clamp_at_episode_start():
    starts = np.array([0, 0, 0, 3, 3, 3, 3])
    w = clip_windows(np.array([1, 4, 6]), starts, 3)
    assert w.tolist() == [[0, 0, 1], [3, 3, 4], [4, 5, 6]]


def test_label_lag_moves_labels_earlier_within_each_episode():
    from avoidcli.stages.preprocess import shift_labels

    labels = np.array([2, 2, 0, 0, 2, 1, 1], np.uint8)
    assert shift_labels(labels, 0).tolist() == labels.tolist()
    assert shift_labels(labels, 2).tolist() == [0, 0, 2, 1, 1, 1, 1]  # the end keeps the final command


def test_class_balance_per_pilot_and_lag_in_meta(run):
    cfg, tmp, meta = run
    assert set(meta["pilots"]) == {"scripted"} and meta["label_lag_ticks"] == 0
    p = meta["pilots"]["scripted"]
    assert p["frames"] == meta["frames"] == p["left"] + p["right"] + p["straight"]
    cfg = copy.deepcopy(cfg)
    cfg.preprocess.label_lag_ms = 300.0
    lagged = preprocess.run(cfg, [tmp / "demos"], tmp / "clips_lag", progress=False)
    assert lagged["label_lag_ticks"] == round(0.3 * cfg.sim.control_hz)
    a, b = ClipData(tmp / "clips").labels, ClipData(tmp / "clips_lag").labels
    assert len(a) == len(b) and not np.array_equal(a, b)


def test_frames_near_a_switch_of_command_are_found_within_their_episode():
    from avoidcli.stages.preprocess import near_a_switch

    #               episode 0: a change at frame 3   | episode 1 (frames 7-11): changes at 8 and 11
    labels = np.array([2, 2, 2, 0, 0, 0, 0, 1, 2, 2, 2, 0], np.uint8)
    starts, lengths = np.array([0, 7]), np.array([7, 5])
    near = near_a_switch(labels, starts, lengths, 1)
    assert near.tolist() == [0, 0, 1, 1, 1, 0, 0, 1, 1, 1, 1, 1]  # frame 7 is no change: a new episode
    assert not near_a_switch(labels, starts, lengths, 0)[[0, 7, 9]].any()
    assert near_a_switch(labels, starts, lengths, 0).sum() == 3


def test_key_frames_weigh_more_in_the_clips_and_none_by_default(run):
    cfg, tmp, meta = run
    assert "label_weights" not in meta and "label_weight" not in ClipData(tmp / "clips").index  # the default
    cfg = copy.deepcopy(cfg)
    cfg.preprocess.switch_weight, cfg.preprocess.switch_window_ticks = 3.0, 2
    keyed = preprocess.run(cfg, [tmp / "demos"], tmp / "clips_keyed", progress=False)
    data = ClipData(tmp / "clips_keyed")
    w = data.index["label_weight"]
    assert keyed["label_weights"] and set(np.unique(w).tolist()) == {1.0, 3.0}
    labels, starts = data.labels, data.index["episode_start"]
    changed = [int(f) for f in range(1, len(labels)) if labels[f] != labels[f - 1] and f not in set(starts.tolist())]
    assert changed and all(w[f] == 3.0 for f in changed)  # every change of command is a key frame
    assert len(data.clips("train")) + len(data.clips("test")) == keyed["frames"]  # no clip lost
