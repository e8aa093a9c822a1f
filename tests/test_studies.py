"""experiments/studies.py: each study of docs/RESULTS.md on a tiny pipeline run."""

import copy

import pytest

from avoidcli.experiments import studies
from avoidcli.formats.checkpoint import load_checkpoint


@pytest.mark.e2e  # six studies (~6 s; three also in test_commands.py): make test-e2e
def test_every_study_on_a_tiny_run(tiny_pipeline):
    cfg, run, _ = tiny_pipeline
    cfg = copy.deepcopy(cfg)  # the session's run config stays as it was
    cfg.study.worlds_per_point, cfg.study.densities = 1, (1.0, 2.0)
    dens = studies.run(cfg, "density", run, progress=False, log=lambda m: None)
    assert {(r["density"], r["policy"]) for r in dens["rows"]} == {
        (d, p) for d in (1.0, 2.0) for p in ("network", "straight", "scripted")
    }
    kept = sorted((run / "bc" / "train" / "checkpoints").glob("step_*.pt"))
    assert kept and kept[-1].read_bytes() == (run / "bc" / "train" / "checkpoint.pt").read_bytes()
    cks = studies.run(cfg, "checkpoints", run, progress=False, log=lambda m: None)
    assert [r["checkpoint"] for r in cks["rows"]] == [p.name for p in kept]
    split = studies.run(cfg, "split", run, progress=False, log=lambda m: None)
    by = {r["split"]: r for r in split["rows"]}
    assert by["episode"]["test_overlapping_train"] == 0.0 < by["clip"]["test_overlapping_train"]
    cfg.study.model_kinds, cfg.study.model_epochs, cfg.study.data_minutes = ("mlp_frame", "cnn_gru"), 1, (0.1,)
    mods = studies.run(cfg, "models", run, progress=False, log=lambda m: None)
    assert [(r["kind"], r["data"]) for r in mods["rows"]] == [
        (k, d) for d in ("bc", "dagger1") for k in ("mlp_frame", "cnn_gru")
    ]
    assert (
        load_checkpoint(run / "studies" / "models" / "bc" / "cnn_gru" / "train" / "checkpoint.pt")["model_config"][
            "kind"
        ]
        == "cnn_gru"
    )
    data = studies.run(cfg, "data", run, progress=False, log=lambda m: None)
    assert data["rows"][0]["episodes"] == 2 and 0 <= data["rows"][0]["test_acc"] <= 1
    for name in ("density", "checkpoints", "split", "models", "data"):
        assert (run / "studies" / name / "study.png").stat().st_size > 1000
