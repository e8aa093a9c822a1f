import torch
import torch.nn as nn

from avoidcli.config import ModelConfig
from avoidcli.learn.models import Paper3DCNN


def test_the_papers_layer_pattern():
    m = Paper3DCNN(ModelConfig(), clip_length=8, image_size=(32, 32))
    convs = [l for l in m.modules() if isinstance(l, nn.Conv3d)]
    pools = [l for l in m.modules() if isinstance(l, nn.MaxPool3d)]
    linears = [l for l in m.modules() if isinstance(l, nn.Linear)]
    assert len(convs) == 4 and all(c.kernel_size == (3, 3, 3) for c in convs)
    assert len(pools) == 2 and all(p.kernel_size == 2 for p in pools)
    assert len(linears) == 2 and linears[-1].out_features == 3  # one hidden layer, then the 3 commands
    out = m(torch.zeros(5, 1, 8, 32, 32))
    assert out.shape == (5, 3)
    assert torch.allclose(out.softmax(1).sum(1), torch.ones(5))


def test_truncated_normal_init():
    m = Paper3DCNN(ModelConfig(init_std=0.05), clip_length=4, image_size=(16, 16))
    for l in m.modules():
        if isinstance(l, (nn.Conv3d, nn.Linear)):
            w = l.weight.detach()
            assert w.abs().max() <= 0.1 + 1e-6  # truncated at two standard deviations
            assert 0.02 < w.std() < 0.05
            assert torch.all(l.bias == 0)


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
