"""The privileged flow (sim.privileged_flow, Renderer.image_flow): the true sideways image motion of each
pixel beside the camera's frame, the diagnostic of issue 44. It must agree with the motion the frames
themselves show, tell a crossing obstacle from a still one, and leave the camera's own frame as it was."""

import math

import numpy as np
import pytest
from test_moving import crossing, still

from avoidcli.config import SimConfig, load_config
from avoidcli.sim.env import AvoidEnv
from avoidcli.sim.pose import Pose
from avoidcli.sim.render import Renderer
from avoidcli.sim.sensor import FLOW_GREY_PER_PIXEL

DT = 1.0 / 15.0


def privileged() -> SimConfig:
    sim = SimConfig()
    sim.privileged_flow = True
    return sim


def obstacle_pixels(r: Renderer) -> np.ndarray:
    """The pixels of the last render that show the world's one obstacle (the last body built)."""
    cam = r.sim.camera
    seg = np.asarray(r.last_segmentation).reshape(cam.height, cam.width)
    return seg == r.bodies[-1]


def flown(world, t_s: float, x_m: float) -> tuple[Renderer, Pose, Pose]:
    """A renderer of ``world`` drawn from a drone flying straight along the axis at 2 m/s, at ``x_m``."""
    r = Renderer(world, privileged())
    pose, last = Pose(x_m, 0.0, 0.0), Pose(x_m - 2.0 * DT, 0.0, 0.0)
    r.move_obstacles(t_s)
    r.render(pose)
    return r, pose, last


def test_the_flow_is_the_motion_the_frames_show():
    # the crossing obstacle from 5 m to 3 m ahead: its pixels' flow, summed tick by tick, against how far
    # their centre moves over those ticks in the frames themselves (a tick's move is under a pixel)
    world, t, x = crossing(), 2.0, 5.0
    r, pose, last = flown(world, t, x)
    start, predicted = np.nonzero(obstacle_pixels(r))[1].mean(), 0.0
    for _ in range(15):
        predicted += r.image_flow(pose, last, t, DT)[obstacle_pixels(r)].mean()
        t, last, pose = t + DT, pose, Pose(pose.x_m + 2.0 * DT, 0.0, 0.0)
        r.move_obstacles(t)
        r.render(pose)
    moved = np.nonzero(obstacle_pixels(r))[1].mean() - start
    r.close()
    assert abs(moved) > 2  # it crossed pixels, leftwards (its drift beats the drone's approach)
    assert predicted == pytest.approx(moved, rel=0.25)


def test_a_crossing_obstacle_flows_across_where_a_still_one_only_grows():
    world, t, x = crossing(), 3.5, 6.0  # at t 3.5 s it crosses the axis, going +y: to the drone's left
    moving, pose, last = flown(world, t, x)
    standing, *_ = flown(still(world, t), t, x)
    m_flow, s_flow = moving.image_flow(pose, last, t, DT), standing.image_flow(pose, last, t, DT)
    m_mask, s_mask = obstacle_pixels(moving), obstacle_pixels(standing)
    np.testing.assert_array_equal(m_mask, s_mask)  # the same picture: only the flow tells them apart
    # dead ahead and still: its two edges move apart (it grows), its centre stays
    assert abs(s_flow[s_mask].mean()) < 0.05
    cols = np.nonzero(s_mask)[1]
    left, right = s_mask & (np.arange(64) < cols.mean())[None, :], s_mask & (np.arange(64) > cols.mean())[None, :]
    assert s_flow[left].mean() < 0 < s_flow[right].mean()
    # going to the left at 1 m/s, 4 m away: about f * v / d = 32 * 1 / 4 pixels a second, leftwards
    expect = -32.0 * 1.0 / 4.0 * DT
    assert m_flow[m_mask].mean() == pytest.approx(expect, rel=0.25)
    moving.close()
    standing.close()


def test_the_frame_beside_the_flow_is_the_camera_frame_as_it_was():
    world = crossing()
    plain, flow = AvoidEnv(world, SimConfig()), AvoidEnv(world, privileged())
    a, _ = plain.reset(seed=3)
    b, _ = flow.reset(seed=3)
    for action in [0, 0, 2, 1, 2, 2]:
        assert b.shape == (64, 128, 3) == flow.observation_space.shape
        np.testing.assert_array_equal(b[:, :64], a)
        assert (b[:, 64:, 0] == b[:, 64:, 1]).all()  # grey
        a, *_ = plain.step(action)
        b, *_ = flow.step(action)
    # the far wall ahead barely flows, and outwards from the centre; the near ground flows outwards, fast
    top, bottom = b[0, 64:, 0].astype(int), b[-1, 64:, 0].astype(int)
    assert abs(top[32] - 128) <= 1 and top[0] < 128 < top[-1] and np.abs(top - 128).max() < 16
    assert bottom[0] == 0 and bottom[-1] == 255
    assert FLOW_GREY_PER_PIXEL > 0
    plain.close()
    flow.close()


def test_the_flow_needs_an_image_twice_as_wide_as_high(tmp_path):
    from avoidcli.errors import AvoidError
    from avoidcli.stages import preprocess

    p = tmp_path / "c.yaml"
    p.write_text("sim:\n  privileged_flow: true\n")
    cfg = load_config(p)
    assert cfg.sim.privileged_flow and math.isclose(cfg.sim.speed_mps, 2.0)
    with pytest.raises(AvoidError, match=r"preprocess.image_size is \[32, 32\].*image_size=\[32,64\]"):
        preprocess.run(cfg, [tmp_path / "demos"], tmp_path / "clips", progress=False)
    assert not (tmp_path / "clips").exists()


def test_a_network_trained_on_the_flow_flies_only_with_it_and_is_never_shipped(tmp_path):
    import torch
    from conftest import REPO

    from avoidcli.errors import AvoidError
    from avoidcli.formats.shipping import ship_checkpoint
    from avoidcli.stages import eval as evaluate

    shipped = REPO / "models" / "quick_dagger4.pt"  # trained on the camera alone
    cfg = load_config(None)
    cfg.sim.privileged_flow, cfg.preprocess.image_size = True, (32, 64)
    with pytest.raises(AvoidError, match=r"without the privileged flow.*sim.privileged_flow=false"):
        evaluate.run(cfg, shipped, tmp_path / "eval", progress=False)
    assert not (tmp_path / "eval").exists()  # refused before anything was written
    ck = torch.load(shipped, map_location="cpu", weights_only=False)
    ck["config"]["sim"]["privileged_flow"] = True
    torch.save(ck, tmp_path / "flow.pt")
    with pytest.raises(AvoidError, match="never a network to ship"):
        ship_checkpoint(tmp_path / "flow.pt", tmp_path / "models" / "flow.pt")
    assert not (tmp_path / "models").exists()


def test_a_network_learns_and_flies_with_the_flow_through_every_stage(tmp_path):
    # gen-world, the teacher's demonstrations, the clips, training, a DAgger round and the closed-loop
    # eval, all with the flow beside the frames: what the ablation's diagnostic row runs, small
    from conftest import TINY_TRAIN, tiny_config

    from avoidcli.formats.clips import ClipData
    from avoidcli.stages import dagger, gen_world, preprocess, record, train
    from avoidcli.stages import eval as evaluate

    flow = ["sim.privileged_flow=true", "preprocess.image_size=[16,32]"]
    cfg = tiny_config(tmp_path, *TINY_TRAIN, *flow, "dagger.rounds=1", "dagger.episodes=2", "dagger.epochs=1")
    gen_world.run(cfg, tmp_path / "worlds", progress=False)
    record.run(cfg, tmp_path / "worlds", tmp_path / "demos", progress=False)
    preprocess.run(cfg, [tmp_path / "demos"], tmp_path / "clips", progress=False)
    frames = np.asarray(ClipData(tmp_path / "clips").frames)
    assert frames.shape[1:] == (16, 32)
    right = frames[:, :, 16:].astype(int)
    assert right[:, :, 0].mean() < 120 and right[:, :, -1].mean() > 136  # flying forwards: outwards
    train.run(cfg, tmp_path / "clips", tmp_path / "train", progress=False)
    ck = tmp_path / "train" / "checkpoint.pt"
    dagger.run(cfg, tmp_path / "worlds", [tmp_path / "demos"], ck, tmp_path / "dagger", False, progress=False)
    assert any((tmp_path / "dagger").rglob("checkpoint.pt"))
    s = evaluate.run(cfg, ck, tmp_path / "eval", world_sources=[str(tmp_path / "worlds")], progress=False).summary
    assert len(s["worlds"]) == 2 and (tmp_path / "eval" / "summary.json").is_file()
