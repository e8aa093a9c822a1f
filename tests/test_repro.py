"""avoid manifest: what is compared, what is left out, and that a changed byte is named."""

from __future__ import annotations

import json
import shutil

import numpy as np
import torch
from typer.testing import CliRunner

from avoidcli.cli import app
from avoidcli.experiments import manifest
from avoidcli.util.fileio import save_npz, sha256_file, torch_bytes


def make_run(root, workers=1, time_s=1.0, compute=None):
    """A small run folder with one artifact of each kind, as the stages write them (``compute``: where
    the network ran, as the checkpoint and the eval summary record it)."""
    compute = compute or {
        "device": "cpu",
        "precision": "fp32",
        "cpu_model": "AMD EPYC",
        "aten_isa": "AVX2",
        "onednn_isa": "Intel AVX2",
        "threads": 2,
    }
    (root / "bc" / "train").mkdir(parents=True)
    (root / "config.yaml").write_text(f"run_dir: {root}\nrecord:\n  workers: {workers}\n  seed: 0\n")
    save_npz(root / "bc" / "episode_00000.npz", {"frames": np.arange(1000, dtype=np.uint8)})
    ck = {
        "config": {"run_dir": str(root), "record": {"workers": workers}},
        "model_state": {"w": torch.ones(3)},
        "data": {"clips_dir": str(root / "bc" / "clips")},
        "compute": compute,
    }
    (root / "bc" / "train" / "checkpoint.pt").write_bytes(torch_bytes(ck))
    (root / "bc" / "train" / "metrics.jsonl").write_text(
        json.dumps({"step": 5, "time_s": time_s, "train/loss": 0.5}) + "\n"
    )
    (root / "bc" / "summary.json").write_text(
        json.dumps(
            {
                "checkpoint": {
                    "path": str(root / "bc" / "train" / "checkpoint.pt"),
                    "sha256": sha256_file(root / "bc" / "train" / "checkpoint.pt"),
                },
                "compute": compute,
            }
        )
    )
    (root / "report.md").write_text(
        f"| bc | 1 |\n{manifest.VOLATILE_BEGIN}\nwall {time_s} s\n{manifest.VOLATILE_END}\n"
    )
    return root


def test_runs_that_differ_only_in_folder_workers_and_wall_time_compare_equal(tmp_path):
    a = make_run(tmp_path / "a", workers=1, time_s=1.0)
    b = make_run(tmp_path / "b", workers=2, time_s=7.5)
    assert (a / "bc" / "train" / "checkpoint.pt").read_bytes() != (b / "bc" / "train" / "checkpoint.pt").read_bytes()
    result = manifest.compare(a, b)
    assert result["same"] and result["compared"] == 6, result


def test_runs_from_two_machines_compare_by_what_they_made_not_where(tmp_path):
    """The machine a network trained and flew on (the checkpoint's and the summary's ``compute``) is left
    out: the same bytes made on an AMX and on an AVX2 processor compare equal, and a real difference still shows."""
    a = make_run(tmp_path / "a")
    b = make_run(
        tmp_path / "b",
        compute={
            "device": "cpu",
            "precision": "fp32",
            "cpu_model": "Intel Xeon Platinum 8480+",
            "aten_isa": "AVX512",
            "onednn_isa": "Intel AVX-512 with AMX",
            "threads": 16,
        },
    )
    assert manifest.compare(a, b)["same"]
    (b / "bc" / "train" / "metrics.jsonl").write_text(json.dumps({"step": 5, "time_s": 1.0, "train/loss": 0.6}) + "\n")
    assert not manifest.compare(a, b)["same"]


def test_a_real_difference_is_named_with_where_it_is(tmp_path):
    a = make_run(tmp_path / "a")
    b = make_run(tmp_path / "b")
    (b / "bc" / "train" / "metrics.jsonl").write_text(json.dumps({"step": 5, "time_s": 1.0, "train/loss": 0.6}) + "\n")
    result = manifest.compare(a, b)
    assert [d["artifact"] for d in result["differences"]] == ["bc/train/metrics.jsonl"]
    assert "first at [0].train/loss: '0.5' against '0.6'" in result["differences"][0]["what"]

    c = make_run(tmp_path / "c")
    ck = torch.load(c / "bc" / "train" / "checkpoint.pt", weights_only=True)
    ck["model_state"]["w"][1] = 2.0
    (c / "bc" / "train" / "checkpoint.pt").write_bytes(torch_bytes(ck))
    diffs = manifest.compare(a, c)["differences"]
    # the checkpoint first; the summary that holds its (now other) hash after it
    assert diffs[0]["artifact"] == "bc/train/checkpoint.pt" and "model_state.w.sha256" in diffs[0]["what"]
    assert [d["artifact"] for d in diffs] == ["bc/train/checkpoint.pt", "bc/summary.json"]


def test_a_flipped_byte_fails_the_cli_naming_the_artifact(tmp_path):
    a = make_run(tmp_path / "a")
    b = tmp_path / "b"
    shutil.copytree(a, b)  # a copy, moved: its artifacts still name a's folder, and still compare
    runner = CliRunner()
    assert runner.invoke(app, ["manifest", str(a), "--compare", str(b)]).exit_code == 0
    ep = b / "bc" / "episode_00000.npz"
    data = bytearray(ep.read_bytes())
    data[-10] ^= 1
    ep.write_bytes(bytes(data))
    r = runner.invoke(app, ["manifest", str(a), "--compare", str(b)])
    assert r.exit_code == 1
    assert "the first: bc/episode_00000.npz (bytes digest differs: first at byte" in r.stderr


def test_check_finds_a_changed_lost_or_added_file(tmp_path):
    a = make_run(tmp_path / "a")
    path, written = manifest.write(a)
    assert path.name == "run-manifest.json" and len(written["artifacts"]) == 6
    assert manifest.check(a)["same"]
    (a / "bc" / "episode_00000.npz").unlink()
    (a / "extra.txt").write_text("x")
    diffs = {d["artifact"]: d["what"] for d in manifest.check(a)["differences"]}
    assert diffs == {"bc/episode_00000.npz": "missing", "extra.txt": "added"}
    r = CliRunner().invoke(app, ["manifest", str(a), "--check"])
    assert r.exit_code == 1 and "2 of 5 artifacts differ" in r.stderr


def test_an_unknown_manifest_version_is_refused(tmp_path):
    a = make_run(tmp_path / "a")
    path, written = manifest.write(a)
    path.write_text(json.dumps({**written, "version": 99}))
    r = CliRunner().invoke(app, ["manifest", str(path), "--compare", str(a)])
    assert r.exit_code == 1 and "avoid.run-manifest version 99 is not one this avoid reads (1)" in r.stderr


def test_a_damaged_artifact_is_a_difference_not_a_crash(tmp_path):
    a = make_run(tmp_path / "a")
    b = make_run(tmp_path / "b")
    ck = b / "bc" / "train" / "checkpoint.pt"
    ck.write_bytes(ck.read_bytes()[:100])  # torn: not loadable any more
    (b / "bc" / "summary.json").write_text('{"checkpoint": ')
    diffs = {d["artifact"]: d["what"] for d in manifest.compare(a, b)["differences"]}
    assert "cannot be read as torch" in diffs["bc/train/checkpoint.pt"]
    assert "cannot be read as json" in diffs["bc/summary.json"]


def test_the_run_digest_follows_the_artifacts():
    from avoidcli.experiments.manifest import run_digest

    a = {"artifacts": {"x.json": {"sha256": "1" * 64}, "y.npz": {"sha256": "2" * 64}}}
    b = {"artifacts": dict(reversed(list(a["artifacts"].items())))}  # order does not matter
    assert run_digest(a) == run_digest(b)
    b["artifacts"]["y.npz"] = {"sha256": "3" * 64}
    assert run_digest(a) != run_digest(b)
