import torch
import torch.nn as nn

from avoidcli.config import ModelConfig
from avoidcli.learn.models import Paper3DCNN


def test_the_papers_layer_pattern():
    m = Paper3DCNN(ModelConfig(), clip_length=8, image_size=(32, 32))
    convs = [layer for layer in m.modules() if isinstance(layer, nn.Conv3d)]
    pools = [layer for layer in m.modules() if isinstance(layer, nn.MaxPool3d)]
    linears = [layer for layer in m.modules() if isinstance(layer, nn.Linear)]
    assert len(convs) == 4 and all(c.kernel_size == (3, 3, 3) for c in convs)
    assert len(pools) == 2 and all(p.kernel_size == 2 for p in pools)
    assert len(linears) == 2 and linears[-1].out_features == 3  # one hidden layer, then the 3 commands
    out = m(torch.zeros(5, 1, 8, 32, 32))
    assert out.shape == (5, 3)
    assert torch.allclose(out.softmax(1).sum(1), torch.ones(5))


def test_pool_before_relu_is_the_papers_relu_before_pool_values_and_gradients():
    # the network pools before each ReLU (an eighth of the activations to rectify); max and ReLU
    # commute, so a network built in the paper's order with the same weights agrees exactly
    torch.manual_seed(0)
    ours = Paper3DCNN(ModelConfig(), clip_length=8, image_size=(32, 32))
    papers = Paper3DCNN(ModelConfig(), clip_length=8, image_size=(32, 32))
    papers.load_state_dict(ours.state_dict())
    layers = list(papers.features)
    for i in (1, 4):  # conv, pool, relu -> conv, relu, pool
        assert isinstance(layers[i], nn.MaxPool3d) and isinstance(layers[i + 1], nn.ReLU)
        layers[i], layers[i + 1] = layers[i + 1], layers[i]
    papers.features = nn.Sequential(*layers)
    x = torch.randn(6, 1, 8, 32, 32)
    x[0] = x[0].round()  # ties inside pooling windows, zeros included
    for m in (ours, papers):
        m.zero_grad()
        m(x).square().sum().backward()
    assert torch.equal(ours(x), papers(x))
    for (name, a), (_, b) in zip(ours.named_parameters(), papers.named_parameters()):
        assert torch.equal(a.grad, b.grad), name


def test_a_single_clip_runs_the_batched_kernel_and_agrees_with_the_reference_convolution():
    from avoidcli.learn.models import Conv3d

    torch.manual_seed(0)
    conv = Conv3d(1, 8, 3, padding=1)
    ref = nn.Conv3d(1, 8, 3, padding=1)
    ref.load_state_dict(conv.state_dict())  # the same parameters under the same names
    x = torch.randn(1, 1, 8, 32, 32)
    with torch.no_grad():
        assert torch.allclose(conv(x), ref(x), atol=1e-5)
        # a batch of one and the same clip inside a batch of four: the same kernel, sums to ~1e-7
        assert torch.allclose(conv(x)[0], conv(torch.cat([x, torch.randn(3, 1, 8, 32, 32)]))[0], atol=1e-5)
    assert conv(x).requires_grad  # with autograd on, nn.Conv3d's own path


def test_first_conv_fp32_under_autocast():
    from avoidcli.learn.models import Conv3d

    conv = Conv3d(1, 4, 3, padding=1)
    x = torch.randn(2, 1, 4, 8, 8)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert conv(x).dtype == torch.bfloat16
        conv.fp32_under_autocast = True
        assert conv(x).dtype == torch.float32
    assert conv(x).dtype == torch.float32


def test_truncated_normal_init():
    m = Paper3DCNN(ModelConfig(init_std=0.05), clip_length=4, image_size=(16, 16))
    for layer in m.modules():
        if isinstance(layer, (nn.Conv3d, nn.Linear)):
            w = layer.weight.detach()
            assert w.abs().max() <= 0.1 + 1e-6  # truncated at two standard deviations
            assert 0.02 < w.std() < 0.05
            assert torch.all(layer.bias == 0)


def test_the_one_model_registry_names_the_classes_that_build_each_kind():
    import avoidcli.learn.models as models
    from avoidcli.config import MODEL_KIND_NAMES, MODEL_KINDS

    assert MODEL_KIND_NAMES == tuple(MODEL_KINDS) and "cnn3d" in MODEL_KINDS
    for kind, where in MODEL_KINDS.items():
        cls = models.custom_model_class(where)
        assert getattr(models, where.split(":")[1]) is cls and issubclass(cls, torch.nn.Module), kind
        assert type(models.build_model(ModelConfig(kind=kind), 8, (16, 16))) is cls


def test_every_model_kind_maps_clips_to_three_logits():
    from avoidcli.learn.models import MODEL_KINDS, build_model

    x = torch.randn(3, 1, 8, 16, 16)
    outs = {}
    for kind in MODEL_KINDS:
        m = build_model(ModelConfig(kind=kind), 8, (16, 16))
        outs[kind] = m(x)
        assert outs[kind].shape == (3, 3)
    # single-frame models see only the last frame: changing earlier frames changes nothing
    y = x.clone()
    y[:, :, :-1] = 0
    for kind in ("mlp_frame", "cnn2d_frame"):
        m = build_model(ModelConfig(kind=kind), 8, (16, 16))
        assert torch.equal(m(x), m(y))
    for kind in ("cnn2d_stack", "cnn3d", "cnn_gru"):
        m = build_model(ModelConfig(kind=kind), 8, (16, 16))
        assert not torch.equal(m(x), m(y))


# ------------------------------------------------------------- a model named by import path
def test_a_model_class_named_by_import_path_trains_flies_and_is_recorded(data, tmp_path, monkeypatch):
    import pytest
    from conftest import REPO

    from avoidcli.config import ConfigError, load_config
    from avoidcli.errors import AvoidError
    from avoidcli.formats.checkpoint import load_checkpoint
    from avoidcli.learn.models import build_model
    from avoidcli.learn.policies import load_policy
    from avoidcli.stages import eval as evaluate
    from avoidcli.stages import train
    from avoidcli.util.fileio import sha256_file

    cfg, tmp = data
    monkeypatch.chdir(REPO)  # a file path is read from the working directory, as on the command line
    kind = "examples/custom_model.py:TinyClipNet"
    c = load_config(
        None,
        [
            f"model.kind={kind}",
            "train.epochs=1",
            "train.batch_size=32",
            "train.eval_every=5",
            "train.threads=1",
            "eval.canonical=false",
            "eval.batch_size=4",
            *[f"sim.camera.{k}=32" for k in ("width", "height")],
        ],
    )
    assert build_model(c.model, 8, (32, 32))(torch.randn(2, 1, 8, 32, 32)).shape == (2, 3)
    train.run(c, tmp / "clips", tmp_path / "train", progress=False)
    ck = load_checkpoint(tmp_path / "train" / "checkpoint.pt")
    assert ck["model_config"]["kind"] == kind
    assert ck["model_source"]["sha256"] == sha256_file(REPO / "examples" / "custom_model.py")
    # eval rebuilds it from the checkpoint and flies it in closed loop
    policy = load_policy(tmp_path / "train" / "checkpoint.pt")
    assert type(policy.model).__name__ == "TinyClipNet"
    s = evaluate.run(
        c, tmp_path / "train" / "checkpoint.pt", tmp_path / "eval", world_sources=[str(tmp / "worlds")], progress=False
    ).summary
    assert s["policies"]["network"]["all"]["worlds"] >= 1
    # and exports: the ONNX file gives the checkpoint's commands
    import numpy as np

    from avoidcli.learn.export import export_policy
    from avoidcli.learn.policies import ExportedPolicy

    meta = export_policy(tmp_path / "train" / "checkpoint.pt", tmp_path / "custom.onnx", "onnx")
    assert meta["model_kind"] == kind
    clips = np.random.default_rng(0).integers(0, 256, (64, policy.clip_length, *policy.image_size), dtype=np.uint8)
    assert np.array_equal(ExportedPolicy(tmp_path / "custom.onnx").act(clips), policy.act(clips))
    # a package path works too, and the bad ones are one line each
    monkeypatch.syspath_prepend(str(REPO / "examples"))
    assert type(build_model(ModelConfig(kind="custom_model:TinyClipNet"), 8, (32, 32))).__name__ == "TinyClipNet"
    for bad, message in (
        ("nowhere/model.py:Net", "no file nowhere/model.py"),
        ("no_such_module_here:Net", "importing no_such_module_here failed"),
        ("custom_model:Missing", "has no torch.nn.Module subclass Missing"),
    ):
        with pytest.raises(AvoidError, match=message):
            build_model(ModelConfig(kind=bad), 8, (32, 32))
    with pytest.raises(ConfigError, match="model.kind"):
        ModelConfig(kind="not a kind")


# ------------------------------------------------------------- seeing motion: frame differences (issue 44)
def test_motion_channels_are_each_frame_minus_the_one_lag_frames_before():
    from avoidcli.learn.models import motion_channels

    x = torch.randn(2, 1, 8, 6, 6)
    assert motion_channels(x, ()) is x  # no lags: the frames alone, untouched
    out = motion_channels(x, (1, 3))
    assert out.shape == (2, 3, 8, 6, 6) and torch.equal(out[:, :1], x)
    for t in range(8):
        assert torch.equal(out[:, 1, t], x[:, 0, t] - x[:, 0, max(t - 1, 0)])
        assert torch.equal(out[:, 2, t], x[:, 0, t] - x[:, 0, max(t - 3, 0)])
    # a still scene has no motion: every difference channel is zero
    still = torch.randn(1, 1, 1, 6, 6).expand(1, 1, 8, 6, 6).contiguous()
    assert not motion_channels(still, (2,))[:, 1:].any()


def test_a_network_with_motion_lags_reads_them_and_without_keeps_the_papers_weights():
    import pytest

    from avoidcli.errors import AvoidError
    from avoidcli.learn.models import build_model

    torch.manual_seed(0)
    paper = build_model(ModelConfig(), 8, (16, 16))
    torch.manual_seed(0)
    same = build_model(ModelConfig(motion_lags=()), 8, (16, 16))
    assert all(torch.equal(a, b) for a, b in zip(paper.state_dict().values(), same.state_dict().values()))
    m = build_model(ModelConfig(motion_lags=(2, 4)), 8, (16, 16))
    assert m.features[0].in_channels == 3 and m(torch.randn(4, 1, 8, 16, 16)).shape == (4, 3)
    # a moving dot and the same dot standing still: the network with differences tells them apart
    # through its difference channels alone (its frame channel's weights zeroed)
    with torch.no_grad():
        m.features[0].weight[:, 0] = 0
    moving, still = torch.zeros(1, 1, 8, 16, 16), torch.zeros(1, 1, 8, 16, 16)
    for t in range(8):
        moving[0, 0, t, 8, 4 + t] = 1.0
    still[0, 0, :, 8, 11] = 1.0
    assert not torch.equal(m(moving), m(still))
    with pytest.raises(AvoidError, match="a lag must be shorter than the clip"):
        build_model(ModelConfig(motion_lags=(8,)), 8, (16, 16))
    with pytest.raises(AvoidError, match="built on the 3D-CNN only"):
        build_model(ModelConfig(kind="cnn2d_stack", motion_lags=(2,)), 8, (16, 16))
    # a model named by import path is refused by the same check, before its module is imported
    with pytest.raises(AvoidError, match=r"model.frame_stride: built on the 3D-CNN only.*model.frame_stride=1"):
        build_model(ModelConfig(kind="no/such/file.py:Net", frame_stride=2), 8, (16, 16))


def test_motion_lags_are_checked_when_the_config_is_read():
    import pytest

    from avoidcli.config import load_config
    from avoidcli.errors import AvoidError

    assert load_config(None, ["model.motion_lags=[2,4]"]).model.motion_lags == (2, 4)
    for bad in ("[0]", "[2,2]"):
        with pytest.raises(AvoidError, match="model.motion_lags"):
            load_config(None, [f"model.motion_lags={bad}"])


def test_a_strided_network_reads_every_kth_frame_ending_at_the_newest():
    import pytest

    from avoidcli.errors import AvoidError
    from avoidcli.learn.models import build_model

    torch.manual_seed(0)
    strided = build_model(ModelConfig(frame_stride=3), 22, (16, 16))  # 8 frames over 22: 1.4 s at 15 Hz
    assert strided.frames_read == (0, 3, 6, 9, 12, 15, 18, 21)
    torch.manual_seed(0)
    plain = build_model(ModelConfig(), 8, (16, 16))  # the same weights, drawn from the same seed
    x = torch.randn(3, 1, 22, 16, 16)
    assert torch.equal(strided(x), plain(x[:, :, list(strided.frames_read)]))
    # the differences are taken at the full rate, then strided
    torch.manual_seed(0)
    both = build_model(ModelConfig(frame_stride=3, motion_lags=(1,)), 22, (16, 16))
    y = x.clone()
    y[:, :, 20] += 1.0  # a frame the stride skips: the difference at frame 21 sees it
    assert not torch.equal(both(x), both(y)) and torch.equal(strided(x), strided(y))
    with pytest.raises(AvoidError, match="lower model.frame_stride"):
        build_model(ModelConfig(frame_stride=3), 8, (16, 16))  # 3 frames read: too few for two pools
