"""avoid export-policy: ONNX and TorchScript files that give avoid's commands and that eval flies."""

import json

import numpy as np
import pytest
from conftest import REPO

from avoidcli.errors import AvoidError
from avoidcli.formats.clips import ClipData
from avoidcli.learn.policies import ExportedPolicy, NetworkPolicy

SHIPPED = REPO / "models" / "quick_dagger4.pt"


def _clips(clips_dir, n=1000):
    """``n`` real clips of the tiny run's demonstrations, with their mirror images where there are too few."""
    data = ClipData(clips_dir)
    ends = np.concatenate([data.clips("train"), data.clips("test")])
    clips = data.batch(ends)[0]
    while len(clips) < n:
        clips = np.concatenate([clips, clips[..., ::-1]])
    return np.ascontiguousarray(clips[:n])


@pytest.mark.parametrize(
    "fmt, suffix",
    [pytest.param("onnx", ".onnx", marks=pytest.mark.e2e), ("torchscript", ".ts")],  # ONNX export ~12 s: make test-e2e
)
def test_an_exported_policy_gives_avoids_commands_and_eval_flies_it(data, tmp_path, fmt, suffix):
    from avoidcli.learn.export import export_policy
    from avoidcli.stages import eval as evaluate

    cfg, tmp = data
    ck = tmp / "train" / "checkpoint.pt"  # the tiny run's network, which sees the tiny run's clips
    out = tmp_path / f"policy{suffix}"
    meta = export_policy(ck, out, fmt)
    ours, theirs = NetworkPolicy(ck), ExportedPolicy(out)
    t, (h, w) = ours.clip_length, ours.image_size
    assert meta["input"]["shape"] == ["batch", t, h, w] and meta["output"]["class_names"] == [
        "left",
        "right",
        "straight",
    ]
    clips = _clips(tmp / "clips")
    assert clips.shape == (1000, t, h, w) and clips.dtype == np.uint8
    assert (theirs.clip_length, theirs.image_size) == (t, (h, w))
    assert theirs.weights_sha256 == ours.weights_sha256
    np.testing.assert_allclose(theirs.logits(clips), ours.logits(clips).numpy(), atol=1e-4)
    assert np.array_equal(theirs.act(clips), ours.act(clips))  # the same command on every one of 1,000 clips
    if fmt == "onnx":  # a file that runs without avoid: onnxruntime alone, its metadata saying how
        import onnxruntime as ort

        session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
        props = session.get_modelmeta().custom_metadata_map
        assert json.loads(props["avoid.policy"]) == meta and props["class_names"] == "left,right,straight"
        assert np.array_equal(session.run(None, {"clips": clips[:7]})[0].argmax(1), ours.act(clips[:7]))
        assert export_policy(ck, tmp_path / "again.onnx", fmt) == meta
        assert (tmp_path / "again.onnx").read_bytes() == out.read_bytes()  # same checkpoint, same bytes
    # eval flies the file as it flies the checkpoint: the same flights
    flights = {}
    for name, policy_file in (("pt", ck), (fmt, out)):
        evaluate.run(cfg, policy_file, tmp_path / name, world_sources=[str(tmp / "worlds")], progress=False)
        flights[name] = (tmp_path / name / "results.jsonl").read_bytes()
    assert flights["pt"] == flights[fmt]


def test_a_bad_export_or_policy_file_is_one_line(tmp_path):
    from avoidcli.learn.export import export_policy

    with pytest.raises(AvoidError, match="ends in .onnx"):
        export_policy(SHIPPED, tmp_path / "policy.pt", "onnx")
    with pytest.raises(AvoidError, match="use one of onnx, torchscript"):
        export_policy(SHIPPED, tmp_path / "policy.onnx", "tflite")
    bad = tmp_path / "broken.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(AvoidError, match="broken.onnx: not a readable policy file"):
        ExportedPolicy(bad)
