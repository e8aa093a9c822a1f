"""Checkpoints and episodes that cannot be read say why, and keep the cause for --debug; a
checkpoint away from its training manifest is checked by the weight digest inside it."""

import shutil

import pytest
import torch
from conftest import tiny_config
from typer.testing import CliRunner

from avoidcli.cli import app
from avoidcli.errors import AvoidError
from avoidcli.formats.checkpoint import load_checkpoint, weights_digest
from avoidcli.formats.episode import load_episode
from avoidcli.stages import gen_world, preprocess, record, train

runner = CliRunner()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ck")
    cfg = tiny_config(tmp, "record.episodes=2", "train.epochs=1", "train.threads=1")
    gen_world.run(cfg, tmp / "worlds", kinds=("train",), count=1, progress=False)
    record.run(cfg, tmp / "worlds", tmp / "demos", progress=False)
    preprocess.run(cfg, [tmp / "demos"], tmp / "clips", progress=False)
    train.run(cfg, tmp / "clips", tmp / "train", progress=False)
    return tmp


def _alone(trained, tmp_path, name="alone.pt"):
    """The checkpoint copied away from its training manifest."""
    dst = tmp_path / name
    shutil.copyfile(trained / "train" / "checkpoint.pt", dst)
    return dst


def test_the_checkpoint_carries_the_digest_of_its_weights(trained):
    ck = load_checkpoint(trained / "train" / "checkpoint.pt")
    assert ck["weights_sha256"] == weights_digest(ck["model_state"])


def test_a_checkpoint_without_its_manifest_is_checked_by_its_digest(trained, tmp_path, capsys):
    alone = _alone(trained, tmp_path)
    assert load_checkpoint(alone)["step"] > 0  # its own digest: fine, and no note
    assert "unverified" not in capsys.readouterr().err
    ck = torch.load(alone, weights_only=False)
    first = next(iter(ck["model_state"]))
    ck["model_state"][first] = ck["model_state"][first] + 0.01  # weights changed after training
    torch.save(ck, alone)
    with pytest.raises(AvoidError, match=r"alone.pt: its weights do not match the digest stored in it"):
        load_checkpoint(alone)


def test_a_checkpoint_with_neither_manifest_nor_digest_loads_saying_so_once(trained, tmp_path, capsys):
    old = _alone(trained, tmp_path, "old.pt")
    ck = torch.load(old, weights_only=False)
    del ck["weights_sha256"]  # as written before the digest existed
    torch.save(ck, old)
    load_checkpoint(old)
    load_checkpoint(old)
    err = capsys.readouterr().err
    assert err.count("old.pt: unverified: no training manifest beside it and no weight digest in it") == 1


@pytest.mark.parametrize(
    "raised, kind",
    [
        (PermissionError(13, "Permission denied"), "permission denied"),
        (
            ModuleNotFoundError("No module named 'torch._six'"),
            "written by another version of torch, numpy or avoid (ModuleNotFoundError: No module named 'torch._six')",
        ),
        (
            RuntimeError("PytorchStreamReader failed reading zip archive: failed finding central directory"),
            "corrupt or truncated (RuntimeError: PytorchStreamReader failed",
        ),
    ],
)
def test_an_unreadable_checkpoint_names_the_kind_of_failure(trained, tmp_path, monkeypatch, raised, kind):
    alone = _alone(trained, tmp_path)

    def failing_load(*a, **k):
        raise raised

    monkeypatch.setattr(torch, "load", failing_load)
    with pytest.raises(
        AvoidError, match="not a readable checkpoint: " + kind.replace("(", r"\(").replace(")", r"\)")
    ) as e:
        load_checkpoint(alone)
    assert e.value.__cause__ is raised  # kept for --debug


def test_a_truncated_checkpoint_and_episode_say_so_in_one_line_and_debug_shows_the_cause(trained, tmp_path):
    alone = _alone(trained, tmp_path)
    alone.write_bytes(alone.read_bytes()[:1000])
    r = runner.invoke(
        app,
        [
            "eval",
            "--checkpoint",
            str(alone),
            "--worlds",
            str(trained / "worlds"),
            "--out",
            str(tmp_path / "e"),
            "--no-progress",
        ],
    )
    assert r.exit_code == 1 and "alone.pt: not a readable checkpoint: corrupt or truncated (" in r.output
    assert "Traceback" not in r.output
    r = runner.invoke(
        app,
        [
            "--debug",
            "eval",
            "--checkpoint",
            str(alone),
            "--worlds",
            str(trained / "worlds"),
            "--out",
            str(tmp_path / "e"),
            "--no-progress",
        ],
    )
    assert isinstance(r.exception, AvoidError) and r.exception.__cause__ is not None

    ep = tmp_path / "episode_00000.npz"
    ep.write_bytes((trained / "demos" / "episode_00000.npz").read_bytes()[:500])
    with pytest.raises(
        AvoidError,
        match=r"episode_00000.npz: not a readable episode file: corrupt or truncated "
        r"\(BadZipFile: ",
    ) as e:
        load_episode(ep)
    assert e.value.__cause__ is not None
