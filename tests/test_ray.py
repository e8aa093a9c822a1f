"""The Ray backend (util/cluster.py, --ray): record, eval and the suite on a local cluster of two
nodes write the bytes of one local run; a worker node removed mid-run loses nothing; a driver
stopped after its tasks came back flies none of them again; and the one-line errors."""

from __future__ import annotations

import copy
import json
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import REPO, tiny_config
from test_suite_sim import SUITE  # a plain family and two with simulator settings

from avoidcli.errors import AvoidError
from avoidcli.experiments import manifest, pipeline
from avoidcli.stages import eval as evaluate
from avoidcli.stages import eval_cluster, record, suite
from avoidcli.util import cluster as ray_cluster

pytestmark = pytest.mark.ray  # make compat-ray (make test leaves them out: each starts Ray)
ray = pytest.importorskip("ray", reason="the Ray backend's extra: pip install -e '.[ray]'")
from ray.cluster_utils import Cluster as LocalCluster  # noqa: E402


@pytest.fixture(scope="module")
def two_nodes():
    """A head and one more node, one CPU each, as two machines would be (separate raylets and
    object stores; one filesystem, which the backend does not use)."""
    c = LocalCluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    node = c.add_node(num_cpus=1)
    ray.init(address=c.address, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield c, node
    ray.shutdown()
    c.shutdown()


def files_of(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def same_files(a: Path, b: Path) -> None:
    """The same files, each the same bytes but for what ``avoid manifest --compare`` holds volatile
    (where the network ran: an eval summary's compute names the threads a task flew on)."""
    fa, fb = files_of(a), files_of(b)
    assert sorted(fa) == sorted(fb)
    raw = [n for n in fa if fa[n] != fb[n]]
    assert [n for n in raw if Path(n).name != "summary.json"] == []
    got = manifest.compare(a, b)
    assert got["same"], got["differences"][:3]


def test_record_and_eval_on_two_nodes_are_the_bytes_of_a_local_run(data, two_nodes, tmp_path):
    cfg, trained = data
    where = ray_cluster.Cluster(two_nodes[0].address)
    record.run(cfg, trained / "worlds", tmp_path / "demos", progress=False, cluster=where)
    same_files(trained / "demos", tmp_path / "demos")
    ck, worlds = trained / "train" / "checkpoint.pt", [str(trained / "worlds")]
    cfg.eval.canonical = True  # 2 test worlds and the 3 canonical maps: three shares of two
    try:
        evaluate.run(cfg, ck, tmp_path / "local", clips_dir=trained / "clips", world_sources=worlds, progress=False)
        eval_cluster.run(
            cfg,
            ck,
            tmp_path / "ray",
            clips_dir=trained / "clips",
            world_sources=worlds,
            progress=False,
            cluster=where,
            worlds_per_task=2,
        )
    finally:
        cfg.eval.canonical = False
    same_files(tmp_path / "local", tmp_path / "ray")


def test_the_suite_on_two_nodes_writes_the_local_leaderboard(data, two_nodes, tmp_path):
    _, trained = data
    (tmp_path / "tiny.yaml").write_text(SUITE)
    cfg = tiny_config(tmp_path, "eval.threads=1")
    ck = [("net", trained / "train" / "checkpoint.pt")]
    common = dict(worlds_cache=tmp_path / "cache", progress=False, log=lambda m: None)
    suite.run(cfg, ck, tmp_path / "tiny.yaml", tmp_path / "local", **common)
    suite.run(cfg, ck, tmp_path / "tiny.yaml", tmp_path / "ray", cluster=ray_cluster.Cluster("auto"), **common)
    a, b = files_of(tmp_path / "local"), files_of(tmp_path / "ray")
    assert sorted(a) == sorted(b) and "net/sim-late/summary.json" in a
    differ = [n for n in a if a[n] != b[n]]
    assert differ == ["suite.json"]  # its elapsed_s, the run's wall time, and nothing else
    ja, jb = json.loads(a["suite.json"]), json.loads(b["suite.json"])
    assert ja.pop("elapsed_s") >= 0 and jb.pop("elapsed_s") >= 0 and ja == jb


def test_the_pipeline_on_two_nodes_is_the_local_pipeline(tiny_pipeline, two_nodes, tmp_path):
    """bc, noise and a DAgger round with every recording and eval as tasks (training on the driver):
    artifact by artifact the tiny pipeline of the local backend (avoid manifest --compare)."""
    cfg, run_dir, _ = tiny_pipeline
    rcfg = copy.deepcopy(cfg)
    rcfg.run_dir = str(tmp_path / "run")
    pipeline.run(rcfg, progress=False, log=lambda m: None, cluster=ray_cluster.Cluster("auto"))
    got = manifest.compare(run_dir, rcfg.run_dir)
    assert got["same"] and got["compared"] > 50, got["differences"][:3]


def test_a_node_lost_mid_run_is_retried_elsewhere_with_the_same_bytes(data, two_nodes, tmp_path):
    """The second node goes while its episodes fly: Ray runs them again on the head; the folder ends
    as the local run's, and nothing half-written is left."""
    cfg, trained = data
    c, node = two_nodes
    out = tmp_path / "demos"

    def remove_when_started() -> None:
        deadline = time.monotonic() + 120
        while not list(out.glob("episode_*.npz")) and time.monotonic() < deadline:
            time.sleep(0.05)
        c.remove_node(node)

    killer = threading.Thread(target=remove_when_started)
    killer.start()
    try:
        record.run(cfg, trained / "worlds", out, progress=False, cluster=ray_cluster.Cluster(c.address))
    finally:
        killer.join()
        two_nodes_back(c)
    same_files(trained / "demos", out)
    assert not list(out.glob(".*.tmp"))


def two_nodes_back(c) -> None:
    """The fixture's second node again, for the tests after this one."""
    if len([n for n in ray.nodes() if n["Alive"]]) < 2:
        c.add_node(num_cpus=1)


def test_a_driver_stopped_after_its_shares_came_back_flies_none_again(data, two_nodes, tmp_path, monkeypatch):
    cfg, trained = data
    ck, where = trained / "train" / "checkpoint.pt", ray_cluster.Cluster("auto")
    worlds = [str(trained / "worlds")]
    evaluate.run(cfg, ck, tmp_path / "local", world_sources=worlds, progress=False)

    def stopped(*args, **kwargs):
        raise KeyboardInterrupt  # the driver killed once every share came back, before writing the eval

    monkeypatch.setattr(eval_cluster, "_join", stopped)
    with pytest.raises(KeyboardInterrupt):
        eval_cluster.run(
            cfg, ck, tmp_path / "ray", world_sources=worlds, progress=False, cluster=where, worlds_per_task=1
        )
    monkeypatch.undo()
    assert len(list((tmp_path / "ray" / eval_cluster.SHARES_DIR).glob("*.key.json"))) == 2

    def no_tasks(*args, **kwargs):
        raise AssertionError("a share flown again")

    monkeypatch.setattr(ray_cluster, "run_tasks", no_tasks)
    eval_cluster.run(cfg, ck, tmp_path / "ray", world_sources=worlds, progress=False, cluster=where, worlds_per_task=1)
    same_files(tmp_path / "local", tmp_path / "ray")


def test_a_tasks_error_comes_back_as_one_line_naming_its_episode(data, two_nodes, tmp_path):
    cfg, trained = data
    worlds = tmp_path / "worlds"
    shutil.copytree(trained / "worlds", worlds)
    specs = record.episode_specs(cfg, worlds, None)
    bundle = ray_cluster.Bundle.of([])  # the worlds not shipped: the task cannot find its world file
    with pytest.raises(AvoidError, match=r"^record on the cluster, episode 0 \(world .*\): .*"):
        ray_cluster.run_tasks(
            ray_cluster.Cluster("auto"),
            record.record_episode_shipped,
            [(record._named_absolutely(specs[0]), bundle)],
            "record",
            lambda i, v: None,
            lambda i: f"episode 0 (world {Path(specs[0].world_file).stem})",
            progress=False,
        )


def avoid_cli(*args: str, env_code: str = "pass") -> subprocess.CompletedProcess:
    code = f"import sys; {env_code}; from avoidcli.cli import app; sys.argv = ['avoid', *sys.argv[1:]]; app()"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=REPO, timeout=120)


def test_ray_missing_or_unreachable_is_one_line():
    args = ("suite", "--checkpoint", "models/quick_dagger4.pt", "--families", "in_distribution")
    missing = avoid_cli(*args, "--ray", "local", env_code="sys.modules['ray'] = None")
    assert missing.returncode == 1 and "pip install 'avoidcli[ray]'" in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1 and "Traceback" not in missing.stderr
    gone = avoid_cli(*args, "--ray", "127.0.0.1:9")
    assert gone.returncode == 1 and "nothing answers there" in gone.stderr
    assert len(gone.stderr.strip().splitlines()) == 1


@pytest.mark.ray_search  # about a quarter of an hour on 2 cores: make compat-ray-search, not CI
def test_a_search_draws_the_same_trials_and_writes_its_best_as_a_row(two_nodes, tmp_path):
    """Two Tune trials of train.lr (Optuna's TPE, seeded), each a tiny pipeline scored on the validation
    seeds: search.json lists them, the table has the best as its row, no test world is ever made, and
    the same file searches the same trials again (found on disk, not flown)."""
    from avoidcli.experiments import ablation, search

    (tmp_path / "tiny_suite.yaml").write_text(SUITE)
    p = tmp_path / "ablation.yaml"
    p.write_text(
        f"format: avoid.ablation\nversion: 1\nconfig: {REPO / 'configs' / 'tiny.yaml'}\n"
        f"suite: {tmp_path / 'tiny_suite.yaml'}\nsplit: validation\nruns_dir: {tmp_path / 'runs'}\nbaseline: base\n"
        "levers:\n- {name: base, description: the tiny recipe, set: []}\n"
        "search:\n  name: lr_search\n  description: Adam's step size\n  trials: 2\n  seed: 3\n  cpus_per_trial: 1\n"
        "  params:\n  - {key: train.lr, low: 0.0003, high: 0.003, log: true}\n"
    )
    ab, cache = ablation.load_ablation(p), tmp_path / "cache"
    search.run(ab, cache, ray_cluster.Cluster("auto"), lambda m: None)
    first = ablation.run(p, run_missing=False, worlds_cache=cache, progress=False, log=lambda m: None)  # the table
    found = json.loads((tmp_path / "runs" / "search" / "search.json").read_text())
    assert found["format"] == "avoid.search" and found["split"] == "validation" and len(found["trials"]) == 2
    assert all(t["set"][0].startswith("train.lr=") and 0 <= t["validation"] <= 1 for t in found["trials"])
    row = next(r for r in first["rows"] if r["name"] == "lr_search")
    assert row["set"] == found["trials"][found["best"]]["set"] and row["search"]["trials"] == 2
    assert not [d.name for d in (tmp_path / "cache").iterdir() if "-test-" in d.name]  # the test split never made
    again = search.run(ab, cache, ray_cluster.Cluster("auto"), lambda m: None)
    assert [t["set"] for t in again["trials"]] == [t["set"] for t in found["trials"]]


def test_two_levers_side_by_side_write_the_rows_of_two_local_runs(two_nodes, tmp_path):
    """avoid ablation --ray --only a,b: each lever's pipeline and validation suite one task, one per node;
    the rows are those of the same levers run here one after the other."""
    from avoidcli.experiments import ablation

    (tmp_path / "tiny_suite.yaml").write_text(SUITE)
    rows = {}
    for where in ("local", "ray"):
        p = tmp_path / f"{where}.yaml"
        p.write_text(
            f"format: avoid.ablation\nversion: 1\nconfig: {REPO / 'configs' / 'tiny.yaml'}\n"
            f"suite: {tmp_path / 'tiny_suite.yaml'}\nsplit: validation\nruns_dir: {tmp_path / where}\nbaseline: a\n"
            "levers:\n- {name: a, description: the tiny recipe, set: []}\n"
            "- {name: b, description: two epochs, set: [train.epochs=2]}\n"
        )
        kwargs = dict(worlds_cache=tmp_path / "cache", progress=False, log=lambda m: None)
        if where == "ray":
            nodes = ablation.levers_side_by_side(p, ["a", "b"], cluster=ray_cluster.Cluster("auto"), **kwargs)
            assert sorted(nodes.values()) == [1, 1]  # one lever on each node, at once
        got = ablation.run(p, None, ["a", "b"], **kwargs)
        keep = (
            "name",
            "set",
            "final",
            "unseen",
            "canonical",
            "families",
            "config_sha256",
        )  # not the checkpoint file: it names its folder
        rows[where] = [{k: r[k] for k in keep} for r in got["rows"]]
    assert rows["ray"] == rows["local"] and len(rows["local"]) == 2


QUICK_LEVERS = ("today", "seed1")  # two whole quick pipelines and their validation suites


@pytest.mark.ray_ablation  # hours on 2 cores (four quick pipelines and suites): make compat-ray-ablation, not CI
def test_two_quick_levers_side_by_side_write_the_rows_of_the_two_run_one_after_the_other(two_nodes, tmp_path):
    """The issue's check with the shipped file: `avoid ablation ablations/quick.yaml --ray ADDRESS
    --only today,seed1` (one lever on each node, at once) writes the rows the same command without
    --ray writes, lever after lever; each in a runs folder of its own, so nothing is reused between them."""
    text = (REPO / "ablations" / "quick.yaml").read_text()
    rows = {}
    for where in ("local", "ray"):
        p = tmp_path / f"{where}.yaml"
        p.write_text(text.replace("runs_dir: runs/ablation\n", f"runs_dir: {tmp_path / where}\n"))
        cmd = [str(Path(sys.executable).parent / "avoid"), "ablation", str(p), "--only", ",".join(QUICK_LEVERS)]
        cmd += ["--no-record", "--no-progress", "--worlds-cache", str(tmp_path / "cache")]
        cmd += ["--ray", two_nodes[0].address] if where == "ray" else []
        done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr[-2000:]
        if where == "ray":
            assert "side by side on the cluster" in done.stdout
        got = json.loads((tmp_path / where / "ablation.json").read_text())
        keep = ("name", "set", "final", "unseen", "canonical", "families", "config_sha256")
        rows[where] = [{k: r[k] for k in keep} for r in got["rows"] if r["status"] == "live"]
    assert rows["ray"] == rows["local"] and [r["name"] for r in rows["local"]] == list(QUICK_LEVERS)
