"""`avoid export-policy`: a checkpoint as a file that flies without avoid (ONNX or TorchScript).

The exported graph takes the clip exactly as avoid's network sees it before normalisation and
returns the three commands' logits; the normalisation (the training split's mean and standard
deviation) is inside the graph, so a user feeds raw grey frames::

    input   clips   uint8 (batch, T, H, W): T grey frames of H x W, 0-255, oldest first
                    (what ``avoidcli.sim.wrappers.NetworkView`` and eval's ClipBuffer give)
    output  logits  float32 (batch, 3): 0 left, 1 right, 2 straight; the command is the argmax

Its metadata, format ``avoid.policy`` version 1 (JSON; ONNX: the model's ``metadata_props``
key ``avoid.policy``, beside plain keys ``class_names``, ``input_layout`` and
``normalisation``; TorchScript: the extra file ``avoid.policy.json``)::

    {"format": "avoid.policy", "version": 1,
     "input": {"name": "clips", "dtype": "uint8", "shape": ["batch", T, H, W], "layout": "..."},
     "output": {"name": "logits", "dtype": "float32", "class_names": ["left", "right", "straight"]},
     "normalisation": {"mean": m, "std": s, "where": "inside the graph: (clips - mean) / std"},
     "clip_length": T, "image_size": [H, W], "model_kind": "cnn3d",
     "checkpoint": {"sha256": "...", "weights_sha256": "...", "step": n}}

``avoid eval --checkpoint policy.onnx`` (or ``.ts``) flies it (``models.ExportedPolicy``).
"""

from __future__ import annotations

import io
import json
import logging
import warnings
from pathlib import Path

import torch
import torch.nn as nn

from avoidcli import CLASS_NAMES
from avoidcli.errors import AvoidError
from avoidcli.learn.models import POLICY_FORMAT, POLICY_VERSION
from avoidcli.learn.policies import NetworkPolicy
from avoidcli.util.fileio import sha256_file, write_bytes

FORMATS = {"onnx": ".onnx", "torchscript": ".ts"}
LAYOUT = "uint8 (batch, T, H, W): T grey frames of H x W, 0-255, oldest first"


class ExportGraph(nn.Module):
    """The network with its normalisation in front: raw uint8 clips in, logits out."""

    def __init__(self, model: nn.Module, mean: float, std: float):
        super().__init__()
        self.model, self.mean, self.std = model, float(mean), float(std)

    def forward(self, clips: torch.Tensor) -> torch.Tensor:
        return self.model(((clips.float() - self.mean) / self.std).unsqueeze(1))


def policy_metadata(policy: NetworkPolicy, checkpoint: Path) -> dict:
    t, (h, w) = policy.clip_length, policy.image_size
    return {
        "format": POLICY_FORMAT,
        "version": POLICY_VERSION,
        "input": {"name": "clips", "dtype": "uint8", "shape": ["batch", t, h, w], "layout": LAYOUT},
        "output": {"name": "logits", "dtype": "float32", "class_names": list(CLASS_NAMES)},
        "normalisation": {"mean": policy.mean, "std": policy.std, "where": "inside the graph: (clips - mean) / std"},
        "clip_length": t,
        "image_size": [h, w],
        "model_kind": policy.checkpoint["model_config"]["kind"],
        "checkpoint": {
            "sha256": sha256_file(checkpoint),
            "weights_sha256": policy.weights_sha256,
            "step": policy.checkpoint["step"],
        },
    }


def export_policy(checkpoint: str | Path, out: str | Path, fmt: str) -> dict:
    """Write ``checkpoint``'s network to ``out`` as ``fmt`` (onnx or torchscript); return its metadata."""
    checkpoint, out = Path(checkpoint), Path(out)
    if fmt not in FORMATS:
        raise AvoidError(f"export-policy --format {fmt!r}: use one of {', '.join(FORMATS)}")
    if out.suffix != FORMATS[fmt]:
        raise AvoidError(
            f"{out}: a {fmt} policy file ends in {FORMATS[fmt]} (that is how avoid eval knows it); "
            f"name it {out.with_suffix(FORMATS[fmt]).name}"
        )
    policy = NetworkPolicy(checkpoint)
    if policy.heading_input:
        raise AvoidError(
            f"{checkpoint}: this network also reads the drone's heading (model.heading_input); "
            "export takes networks that fly from clips alone"
        )
    meta = policy_metadata(policy, checkpoint)
    graph = ExportGraph(policy.model.to(memory_format=torch.contiguous_format), policy.mean, policy.std).eval()
    example = torch.zeros(2, policy.clip_length, *policy.image_size, dtype=torch.uint8)
    write_bytes(out, _onnx_bytes(graph, example, meta) if fmt == "onnx" else _torchscript_bytes(graph, example, meta))
    return meta


def _onnx_bytes(graph: nn.Module, example: torch.Tensor, meta: dict) -> bytes:
    import onnx  # the optional extra avoid[onnx]: only export and ONNX flights need it

    for name in ("torch.onnx", "torch.export", "onnxscript"):  # the exporter's progress lines are not ours to print
        logging.getLogger(name).setLevel(logging.ERROR)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # torch's own exporter internals, nothing the user can change
        try:
            program = torch.onnx.export(
                graph,
                (example,),
                dynamo=True,
                verbose=False,
                input_names=["clips"],
                output_names=["logits"],
                dynamic_shapes={"clips": {0: torch.export.Dim("batch")}},
            )
        except Exception as e:  # an op ONNX has no translation for (a user's model.kind, say): say which, briefly
            first = str(e).strip().splitlines()[0][:200]
            raise AvoidError(
                f"export-policy: torch's ONNX exporter cannot translate this network ({type(e).__name__}: "
                f"{first}); use operations ONNX supports, or --format torchscript"
            ) from e
    model = program.model_proto
    for key, value in (
        ("avoid.policy", json.dumps(meta, sort_keys=True)),
        ("class_names", ",".join(CLASS_NAMES)),
        ("input_layout", LAYOUT),
        (
            "normalisation",
            f"(clips - {meta['normalisation']['mean']}) / {meta['normalisation']['std']}, inside the graph",
        ),
    ):
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    return model.SerializeToString()


def _torchscript_bytes(graph: nn.Module, example: torch.Tensor, meta: dict) -> bytes:
    # PyTorch deprecates TorchScript (ONNX is the lasting format); the file is still what C++ and older
    # deployments load, so it is written, and the command says so once instead of torch's warning
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        traced = torch.jit.trace(graph, example)
    buf = io.BytesIO()
    torch.jit.save(traced, buf, _extra_files={"avoid.policy.json": json.dumps(meta, sort_keys=True)})
    return buf.getvalue()
