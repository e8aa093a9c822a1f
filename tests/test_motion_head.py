"""The motion head of issue 44 (record.flow_scan, preprocess.flow_bins, train.flow_weight): a privileged
target per image region, how fast its nearest surface moves sideways in the image, predicted beside the
command. Its scan must be the flow of the surface the depth scan measures, its bins the nearest
surface's, its mirror the mirrored motion, and a network must train on it without changing the rest."""

import json

import numpy as np
import pytest
import torch
from conftest import TINY_TRAIN, tiny_config
from test_moving import crossing
from test_privileged_flow import DT

from avoidcli.config import SimConfig, load_config
from avoidcli.errors import AvoidError
from avoidcli.learn.models import build_model, model_from_checkpoint
from avoidcli.sim.env import AvoidEnv
from avoidcli.sim.pose import Pose
from avoidcli.sim.render import Renderer
from avoidcli.stages.preprocess import pool_flow_scan


def test_the_flow_scan_is_the_flow_of_the_surface_the_depth_scan_measures():
    r = Renderer(crossing(), SimConfig())
    r.segmentation = True
    pose, last, t = Pose(6.0, 0.0, 0.0), Pose(6.0 - 2.0 * DT, 0.0, 0.0), 2.5
    r.move_obstacles(t)
    r.render(pose)
    scan, flow, depth = r.flow_scan(pose, last, t, DT), r.image_flow(pose, last, t, DT), r.depth_scan()
    cam = r.sim.camera
    z = np.asarray(r.last_depth_buffer).reshape(cam.height, cam.width)
    mid = cam.height // 2
    for col in range(cam.width):  # the nearer of the two middle rows, as the depth scan takes it
        row = mid - 1 + int(z[mid, col] < z[mid - 1, col])
        assert scan[col] == pytest.approx(flow[row, col], abs=1e-6)
    # the crossing obstacle (1 m to the right, going left at 1 m/s, 4 m ahead) flows left; the rest outwards
    seg = np.asarray(r.last_segmentation).reshape(cam.height, cam.width)
    on = seg[mid] == r.bodies[-1]
    assert on.any() and (scan[on] < 0).all() and depth[on].max() < 4.5
    r.close()


def test_a_bin_takes_the_flow_of_its_nearest_surface():
    flow = np.array([[1.0, -2.0, 3.0, 0.5]], np.float32)
    depth = np.array([[5.0, 2.0, 1.0, 9.0]], np.float32)  # bin 0: columns 0-1, bin 1: columns 2-3
    assert pool_flow_scan(flow, depth, 2).tolist() == [[-2.0, 3.0]]
    assert pool_flow_scan(flow, depth, 4).dtype == np.float16


def test_an_env_gives_flow_scans_only_where_asked():
    env = AvoidEnv(crossing(), SimConfig())
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="flow_scans"):
        env.flow_scan()
    env.flow_scans = True
    env.reset(seed=0)
    first = env.flow_scan()
    env.step(2)
    # flying straight along the axis: the walls and the ground flow outwards, left of centre leftwards
    after = env.flow_scan()
    assert first.shape == after.shape == (64,) and after[:8].mean() < 0 < after[-8:].mean()
    env.close()


def test_the_motion_head_is_built_last_and_leaves_the_papers_weights():
    cfg = load_config(None)
    torch.manual_seed(0)
    plain = build_model(cfg.model, 8, (32, 32))
    torch.manual_seed(0)
    both = build_model(cfg.model, 8, (32, 32), depth_bins=4, flow_bins=6)
    for k, v in plain.state_dict().items():
        assert torch.equal(v, both.state_dict()[k])
    logits, depth, flow = both(torch.zeros(2, 1, 8, 32, 32), with_flow=True)
    assert logits.shape == (2, 3) and depth is None and flow.shape == (2, 6)
    assert both(torch.zeros(2, 1, 8, 32, 32), with_depth=True, with_flow=True)[1].shape == (2, 4)
    cfg.model.kind = "cnn2d_frame"
    with pytest.raises(AvoidError, match="train.flow_weight: built on the 3D-CNN only"):
        build_model(cfg.model, 8, (32, 32), flow_bins=6)


def test_a_network_learns_the_flow_of_its_frames_through_the_stages(tmp_path):
    from avoidcli.formats.clips import ClipData
    from avoidcli.formats.episode import load_episode
    from avoidcli.learn.batches import Batches
    from avoidcli.stages import eval as evaluate
    from avoidcli.stages import gen_world, preprocess, record, train

    head = ["record.flow_scan=true", "preprocess.flow_bins=4", "train.flow_weight=1.0", "train.flip_augment=true"]
    cfg = tiny_config(tmp_path, *TINY_TRAIN, *head)
    gen_world.run(cfg, tmp_path / "worlds", progress=False)
    record.run(cfg, tmp_path / "worlds", tmp_path / "demos", progress=False)
    ep = load_episode(sorted((tmp_path / "demos").glob("episode_*.npz"))[0])
    assert ep["flow_scan_px"].shape == ep["depth_scan_m"].shape
    preprocess.run(cfg, [tmp_path / "demos"], tmp_path / "clips", progress=False)
    data = ClipData(tmp_path / "clips")
    assert data.flow.shape == (len(data.labels), 4) and data.flow_bins == 4
    # a mirrored clip's target is the mirrored motion: bins reversed, directions swapped
    plain, flipped = Batches(data, seed=0, batch_size=8, flip=False), Batches(data, seed=0, batch_size=8, flip=True)
    plain.batch(0)
    flipped.batch(0)
    same = (plain.last_flow == flipped.last_flow).all(dim=1)
    assert torch.equal(flipped.last_flow[~same], -plain.last_flow[~same].flip(-1))
    train.run(cfg, tmp_path / "clips", tmp_path / "train", progress=False)
    metrics = [json.loads(line) for line in (tmp_path / "train" / "metrics.jsonl").read_text().splitlines()]
    assert any("train/flow_loss" in m for m in metrics)
    ck = torch.load(tmp_path / "train" / "checkpoint.pt", map_location="cpu", weights_only=False)
    assert ck["data"]["flow_bins"] == 4 and model_from_checkpoint(ck).flow_head.out_features == 4
    s = evaluate.run(
        cfg,
        tmp_path / "train" / "checkpoint.pt",
        tmp_path / "eval",
        world_sources=[str(tmp_path / "worlds")],
        progress=False,
    ).summary
    assert len(s["worlds"]) == 2  # it flies from the frames alone

    # clips without flow scans, or episodes recorded without them: one line each, naming the fix
    cfg.preprocess.flow_bins, cfg.record.flow_scan = 0, False
    preprocess.run(cfg, [tmp_path / "demos"], tmp_path / "plain_clips", progress=False)
    with pytest.raises(AvoidError, match="needs flow targets.*record.flow_scan=true"):
        train.run(cfg, tmp_path / "plain_clips", tmp_path / "train2", progress=False)
    record.run(cfg, tmp_path / "worlds", tmp_path / "plain_demos", progress=False)
    assert "flow_scan_px" not in load_episode(sorted((tmp_path / "plain_demos").glob("episode_*.npz"))[0])
    cfg.preprocess.flow_bins = 4
    with pytest.raises(AvoidError, match="has no flow scan; record it with --set record.flow_scan=true"):
        preprocess.run(cfg, [tmp_path / "plain_demos"], tmp_path / "clips3", progress=False)
