"""python -m tools docs-check (tools/docs_check.py) and the generated blocks' provenance (tools/docblocks.py),
in a scratch git repository: a block whose run predates a change to the code it depends on is found and marked."""

import json
import subprocess

import pytest
from typer.testing import CliRunner

from tools import docblocks, docs_check
from tools.__main__ import app

runner = CliRunner()


def git(repo, *args) -> str:
    return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True, check=True).stdout.strip()


def block(name: str, run: str, body: str) -> str:
    return (
        f"<!-- {name}:begin -->\n<!-- avoid:provenance run={run} run_dirty=false written={run} written_dirty=false "
        "-->\n"
        f"{body}\n<!-- {name}:end -->\n"
    )


@pytest.fixture
def repo(tmp_path):
    r = tmp_path / "scratch"
    (r / "avoidcli" / "sim").mkdir(parents=True)
    git(r.parent, "init", "-q", str(r))
    git(r, "config", "user.email", "t@example.com")
    git(r, "config", "user.name", "t")
    (r / "avoidcli" / "sim" / "env.py").write_text("SPEED = 2.0\n")
    (r / "NOTES.md").write_text("notes\n")
    git(r, "add", "-A")
    git(r, "commit", "-qm", "first")
    return r


def test_a_block_older_than_its_code_is_listed_marked_and_unmarked_when_regenerated(repo):
    first = git(repo, "rev-parse", "HEAD")
    readme = repo / "README.md"
    readme.write_text(
        "# x\n\n" + block("demo", first[:7], "| bc | 13/20 |") + "\n" + block("bench", first[:7], "fast") + "\nafter\n"
    )
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "the blocks")
    (repo / "NOTES.md").write_text("other notes\n")  # a change the numbers do not depend on
    git(repo, "commit", "-qam", "notes")
    assert [f.status for f in docs_check.run([readme])] == ["current", "current"]
    (repo / "avoidcli" / "sim" / "env.py").write_text("SPEED = 3.0\n")  # the simulator changes
    git(repo, "commit", "-qam", "faster drone")
    found = {f.block: f for f in docs_check.run([readme])}
    assert found["demo"].status == "stale" and not found["demo"].marked and not found["demo"].ok
    assert "faster drone" in found["demo"].detail and found["bench"].status == "stale"
    r = runner.invoke(app, ["docs-check", str(readme)])
    assert r.exit_code == 1 and "say less than git does" in r.output and "Traceback" not in r.output
    r = runner.invoke(app, ["docs-check", str(readme), "--mark"])
    assert r.exit_code == 0, r.output
    text = readme.read_text()
    assert text.count(docblocks.STALE_BEGIN) == 2 and "Regenerate with `make demo && make demo-docs`" in text
    assert "**From an older commit.** This block's run is at " + first[:7] in text and text.endswith("after\n")
    assert runner.invoke(app, ["docs-check", str(readme)]).exit_code == 0  # marked: what git says
    # the demo block written anew from a run of this commit: current; its leftover mark would be wrong
    now = git(repo, "rev-parse", "HEAD")
    stale_demo = text[text.index("<!-- demo:begin -->") : text.index("<!-- demo:end -->") + len("<!-- demo:end -->\n")]
    readme.write_text(text.replace(stale_demo, block("demo", now[:7], "| bc | 15/20 |")))
    found = {f.block: f for f in docs_check.run([readme])}
    assert found["demo"].status == "current" and found["demo"].ok and found["bench"].marked
    marked_current = readme.read_text().replace(
        f"run={now[:7]} run_dirty=false written={now[:7]} written_dirty=false -->\n",
        f"run={now[:7]} run_dirty=false written={now[:7]} written_dirty=false -->\n"
        f"{docblocks.STALE_BEGIN}\n> old\n{docblocks.STALE_END}\n",
    )
    readme.write_text(marked_current)
    assert not {f.block: f for f in docs_check.run([readme])}["demo"].ok
    docs_check.run([readme], mark=True)
    assert "> old" not in readme.read_text()


def test_a_block_without_provenance_or_with_an_unrecorded_run_is_named(repo):
    readme = repo / "README.md"
    readme.write_text("<!-- demo:begin -->\nno provenance\n<!-- demo:end -->\n" + block("bench", "unknown", "x"))
    found = {f.block: f for f in docs_check.run([readme])}
    assert found["demo"].status == "no provenance" and not found["demo"].ok
    assert found["bench"].status == "unrecorded" and not found["bench"].ok  # until marked
    docs_check.run([readme], mark=True)
    assert {f.block: f for f in docs_check.run([readme])}["bench"].ok
    assert "recorded no commit" in readme.read_text()


def test_the_provenance_line_names_the_run_and_says_when_a_tree_was_dirty():
    line = docblocks.provenance_line({"commit": "a" * 40, "dirty": True})
    fields = docblocks.parse_provenance(line)
    assert fields["run"] == "a" * 12 and fields["run_dirty"] == "true"
    assert "uncommitted changes" in docblocks.dirty_note({"commit": "a" * 40, "dirty": True})
    assert docblocks.parse_provenance(docblocks.provenance_line("abc1234+changes"))["run"] == "abc1234"
    assert docblocks.parse_provenance(docblocks.provenance_line(None))["run"] == "unknown"


def test_writing_a_block_into_a_dirty_tree_is_refused_unless_asked(repo, monkeypatch):
    from avoidcli.errors import AvoidError
    from tools import blocks

    monkeypatch.delenv("ALLOW_DIRTY", raising=False)
    readme = repo / "README.md"
    readme.write_text(block("demo", "unknown", "old"))
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "readme")
    (repo / "avoidcli" / "sim" / "env.py").write_text("SPEED = 4.0\n")  # uncommitted
    with pytest.raises(AvoidError, match="README.md: the tree has uncommitted changes"):
        blocks.write_block(readme, "<!-- demo:begin -->\nnew\n<!-- demo:end -->\n", "demo")
    assert "old" in readme.read_text()
    blocks.write_block(readme, "<!-- demo:begin -->\nnew\n<!-- demo:end -->\n", "demo", allow_dirty=True)
    assert "new" in readme.read_text()
    # a picture a docs target writes beside its page (docs/images) is docs, not code: the next block is written
    (repo / "docs" / "images").mkdir(parents=True)
    (repo / "docs" / "images" / "plot.png").write_bytes(b"one")
    git(repo, "checkout", "--", "avoidcli")
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "picture")
    (repo / "docs" / "images" / "plot.png").write_bytes(b"two")
    blocks.write_block(readme, "<!-- demo:begin -->\nnewer\n<!-- demo:end -->\n", "demo")
    assert "newer" in readme.read_text()


def _fingerprint(repo, kinds: dict, history: dict | None = None) -> None:
    (repo / "tools").mkdir(exist_ok=True)
    data = {"format": "avoid.fingerprint", "version": 1, "kinds": kinds, "history": history or {}}
    (repo / "tools" / "fingerprint.json").write_text(json.dumps(data, indent=1) + "\n")


def _status(readme) -> dict[str, str]:
    return {f.block: f.status for f in docs_check.run([readme])}


def test_stale_means_the_result_changed_not_the_source(repo):
    """A comment or a refactor of result code, or a comment in a config, stales nothing; a changed
    config value stales the blocks made from that config; a changed fingerprint part stales exactly
    the blocks that depend on that part (realism flies the families' simulator settings, demo and
    bench the tiny pipeline's paths alone)."""
    kind = "AVX2/Intel AVX2"
    _fingerprint(repo, {kind: {"pipeline": "p1", "behaviour": "b1", "sim": "s1", "commit": "x"}})
    (repo / "configs").mkdir()
    (repo / "configs" / "quick.yaml").write_text("train:\n  epochs: 4\n")
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "the fingerprint")
    run = git(repo, "rev-parse", "HEAD")[:7]
    readme = repo / "README.md"
    readme.write_text("".join(block(n, run, "numbers") + "\n" for n in ("demo", "bench", "realism")))
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "the blocks")
    assert _status(readme) == {"demo": "current", "bench": "current", "realism": "current"}
    (repo / "avoidcli" / "sim" / "env.py").write_text("SPEED = 2.0  # metres a second: a comment\n")
    (repo / "configs" / "quick.yaml").write_text("# the quick config\ntrain: {epochs: 4}\n")  # the same values
    git(repo, "commit", "-qam", "comments and a refactor")
    assert _status(readme) == {"demo": "current", "bench": "current", "realism": "current"}
    # a new config field at its default: every run's bytes change, its behaviour does not
    _fingerprint(repo, {kind: {"pipeline": "p9", "behaviour": "b1", "sim": "s1", "commit": "w"}})
    git(repo, "commit", "-qam", "a new config field, off by default")
    assert _status(readme) == {"demo": "current", "bench": "current", "realism": "current"}
    _fingerprint(
        repo, {kind: {"pipeline": "p9", "behaviour": "b1", "sim": "s2", "commit": "y"}}
    )  # fog renders otherwise
    git(repo, "commit", "-qam", "denser fog")
    assert _status(readme) == {"demo": "current", "bench": "current", "realism": "stale"}
    (repo / "configs" / "quick.yaml").write_text("# the quick config\ntrain: {epochs: 5}\n")
    git(repo, "commit", "-qam", "one more epoch")
    assert _status(readme) == {"demo": "stale", "bench": "current", "realism": "stale"}
    found = {f.block: f for f in docs_check.run([readme])}
    assert "configs/quick.yaml" in found["demo"].detail and "sim fingerprint on AVX2" in found["realism"].detail
    _fingerprint(
        repo, {kind: {"pipeline": "p2", "behaviour": "b2", "sim": "s2", "commit": "z"}, "AMX/y": {"pipeline": "q"}}
    )
    git(repo, "commit", "-qam", "a default changes the tiny pipeline")
    assert _status(readme)["bench"] == "stale"
    (repo / "models").mkdir()
    (repo / "models" / "a.pt").write_bytes(b"\x80\x02 a checkpoint is not text")
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "a checkpoint")
    full = git(repo, "rev-parse", run)
    assert docs_check.inputs_changed(repo, full, ("models", "configs")) == ["configs/quick.yaml", "models/a.pt"]
    # a Python input: its docstrings and comments change nothing, its code does
    (repo / "tools").mkdir(exist_ok=True)
    (repo / "tools" / "keys.py").write_text('"""Keys."""\n\ndef f():\n    """Once."""\n    return 1\n')
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "a python input")
    base = git(repo, "rev-parse", "HEAD")
    (repo / "tools" / "keys.py").write_text('"""Keys, said otherwise."""\n\n\ndef f():  # why\n    return 1\n')
    git(repo, "commit", "-qam", "its docstrings and a comment")
    assert docs_check.inputs_changed(repo, base, ("tools/keys.py",)) == []
    (repo / "tools" / "keys.py").write_text('"""Keys."""\n\ndef f():\n    return 2\n')
    git(repo, "commit", "-qam", "its code")
    assert docs_check.inputs_changed(repo, base, ("tools/keys.py",)) == ["tools/keys.py"]


def test_the_quadrotors_block_is_stale_when_its_response_changes_not_its_code(repo):
    """docs/dynamics.md's block is avoid dynamics' response: a refactor of the quadrotor's code that
    gives the same response (the fingerprint's dynamics part) leaves it current, a changed response
    stales it, and a change to the pipeline's behaviour leaves it as it was."""
    kind = "AVX2/Intel AVX2"
    parts = {"pipeline": "p1", "behaviour": "b1", "sim": "s1", "dynamics": "d1", "commit": "x"}
    _fingerprint(repo, {kind: parts})
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "the fingerprint")
    run = git(repo, "rev-parse", "HEAD")[:7]
    readme = repo / "README.md"
    readme.write_text(block("dynamics", run, "a response") + "\n" + block("demo", run, "numbers") + "\n")
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "the blocks")
    (repo / "avoidcli" / "sim" / "quadrotor.py").write_text("def thrust(u):\n    return 2 * u  # refactored\n")
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "the quadrotor refactored: the same response")
    assert _status(readme) == {"dynamics": "current", "demo": "current"}
    _fingerprint(repo, {kind: {**parts, "behaviour": "b2"}})
    git(repo, "commit", "-qam", "the pipeline learns otherwise")
    assert _status(readme) == {"dynamics": "current", "demo": "stale"}
    _fingerprint(repo, {kind: {**parts, "behaviour": "b2", "dynamics": "d2"}})
    git(repo, "commit", "-qam", "a stiffer yaw loop")
    found = {f.block: f for f in docs_check.run([readme])}
    assert found["dynamics"].status == "stale" and "dynamics fingerprint on AVX2" in found["dynamics"].detail
    assert docs_check.parts_of("dynamics") == ("dynamics",)


def test_an_ablation_page_reads_its_own_ablation_file_and_record_not_the_others(repo):
    """A row recorded into ablations/motion.record.json stales the motion page, not the dynamics page
    beside it; a change to the config the dynamics levers build on stales the dynamics page."""
    kind = "AVX2/Intel AVX2"
    _fingerprint(repo, {kind: {"pipeline": "p1", "behaviour": "b1", "sim": "s1", "commit": "x"}})
    (repo / "ablations").mkdir()
    (repo / "configs").mkdir()
    (repo / "configs" / "quick.yaml").write_text("train: {epochs: 4}\n")
    for stem in ("motion", "dynamics"):
        (repo / "ablations" / f"{stem}.yaml").write_text(f"config: configs/quick.yaml\nbaseline: {stem}\n")
        (repo / "ablations" / f"{stem}.record.json").write_text('{"rows": []}\n')
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "two ablations")
    run = git(repo, "rev-parse", "HEAD")[:7]
    pages = repo / "README.md"
    pages.write_text("".join(block(f"ablation-{s}-page", run, "rows") + "\n" for s in ("motion", "dynamics")))
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "the pages")
    (repo / "ablations" / "motion.record.json").write_text('{"rows": [{"name": "image64"}]}\n')
    git(repo, "commit", "-qam", "a motion row recorded")
    assert _status(pages) == {"ablation-motion-page": "stale", "ablation-dynamics-page": "current"}
    (repo / "configs" / "quick.yaml").write_text("train: {epochs: 5}\n")
    git(repo, "commit", "-qam", "the quick config trains longer")
    assert _status(pages) == {"ablation-motion-page": "stale", "ablation-dynamics-page": "stale"}
    assert docs_check.ablation_inputs(repo, "ablation-page-families")[:2] == (
        "ablations/quick.yaml",
        "ablations/quick.record.json",
    )


def test_the_dynamics_part_digests_the_response_not_the_commit_that_wrote_it(tmp_path):
    from tools.fingerprint import response_digest

    response = {"format": "avoid.dynamics", "version": 1, "hover": {"altitude_error_max_m": 0.01}}
    a, b, c = (tmp_path / n for n in ("a.json", "b.json", "c.json"))
    a.write_text(json.dumps({**response, "code": {"commit": "1" * 40, "dirty": False}}))
    b.write_text(json.dumps({**response, "code": {"commit": "2" * 40, "dirty": True}, "machine": {"cpu": "other"}}))
    c.write_text(json.dumps({**response, "hover": {"altitude_error_max_m": 0.02}, "code": {"commit": "1" * 40}}))
    assert response_digest(a) == response_digest(b) != response_digest(c)


def test_a_run_before_the_fingerprint_is_vouched_for_by_its_measured_history_or_by_its_source(repo):
    """A run made before the fingerprint came: current where the history holds the fingerprint its
    commit's code gives and it is today's; else stale as soon as a later commit touched result code."""
    old = git(repo, "rev-parse", "HEAD")
    readme = repo / "README.md"
    readme.write_text(block("demo", old[:7], "numbers"))
    (repo / "avoidcli" / "sim" / "env.py").write_text("SPEED = 2.0\n\n\n# reformatted\n")
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "a reformat")
    kind = "AVX2/Intel AVX2"
    _fingerprint(repo, {kind: {"pipeline": "p1", "behaviour": "b1", "sim": "s1", "commit": "x"}})
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "the fingerprint, nothing measured at the run's commit")
    assert _status(readme) == {"demo": "stale"}  # the source rule: a commit touched avoidcli/sim
    # measured at the run's commit before the behaviour part came: no part to read, the source rule holds
    _fingerprint(repo, {kind: {"pipeline": "p1", "behaviour": "b1", "sim": "s1"}}, {old: {kind: {"pipeline": "p1"}}})
    git(repo, "commit", "-qam", "measured at the run's commit, the old way")
    assert _status(readme) == {"demo": "stale"}
    same = {"pipeline": "p0", "behaviour": "b1", "sim": "s1"}  # other bytes, the same behaviour
    _fingerprint(repo, {kind: {"pipeline": "p1", "behaviour": "b1", "sim": "s1"}}, {old: {kind: same}})
    git(repo, "commit", "-qam", "measured at the run's commit: the same")
    assert _status(readme) == {"demo": "current"}
    other = {"pipeline": "p0", "behaviour": "b0", "sim": "s1"}
    _fingerprint(repo, {kind: {"pipeline": "p1", "behaviour": "b1", "sim": "s1"}}, {old: {kind: other}})
    git(repo, "commit", "-qam", "measured at the run's commit: another")
    assert _status(readme) == {"demo": "stale"}


def test_storing_a_changed_fingerprint_drops_the_other_kinds_and_the_check_names_the_part():
    from tools import fingerprint as fp

    stored = {"format": fp.FORMAT, "version": fp.VERSION, "kinds": {"A": {"pipeline": "p", "sim": "s"}, "B": {"x": 1}}}
    assert fp.check({"pipeline": "p", "sim": "s"}, "A", stored) is None
    assert fp.check({"pipeline": "p", "sim": "s"}, "C", stored) is None  # a kind nobody measured: nothing to hold
    why = fp.check({"pipeline": "p", "sim": "t"}, "A", stored)
    assert "the sim fingerprint of A changed" in why and "make fingerprint" in why
    same, dropped = fp.updated(stored, "A", {"pipeline": "p", "sim": "s"}, "c1", "m")
    assert dropped == [] and set(same["kinds"]) == {"A", "B"}
    new, dropped = fp.updated(stored, "A", {"pipeline": "p2", "sim": "s"}, "c2", "m")
    assert dropped == ["B"] and new["kinds"] == {"A": {"pipeline": "p2", "sim": "s", "commit": "c2", "machine": "m"}}
    assert stored["kinds"]["B"] == {"x": 1}  # the stored file is left as it was
    assert fp.set_args("sim.", {"sensor": {"drop_prob": 0.1}, "latency_ticks": 2}) == [
        "--set",
        "sim.sensor.drop_prob=0.1",
        "--set",
        "sim.latency_ticks=2",
    ]


def test_the_behaviour_digest_reads_what_a_run_did_not_the_config_it_echoes(tiny_pipeline, tmp_path):
    """A resolved config with one more field, an episode's meta, a baseline's cache key: the same
    behaviour. Another action in an episode, another weight: another."""
    import shutil

    import numpy as np
    import torch
    import yaml

    from avoidcli.experiments import manifest
    from tools.fingerprint import behaviour_digest

    _, shared, _ = tiny_pipeline
    run = tmp_path / "run"
    shutil.copytree(shared, run)
    digest = lambda: behaviour_digest(run, manifest.build(run))  # noqa: E731
    before = digest()
    for config in run.rglob("config.yaml"):  # a new field at its default, as every run writes it
        data = yaml.safe_load(config.read_text())
        data.setdefault("model", {})["a_new_field"] = 0
        config.write_text(yaml.safe_dump(data))
    ck_path = run / "bc" / "train" / "checkpoint.pt"
    ck = torch.load(ck_path, map_location="cpu", weights_only=False)
    ck["model_config"] = {**ck["model_config"], "a_new_field": 0}
    torch.save(ck, ck_path)
    episode = next(run.glob("bc/demos/episode_*.npz"))
    with np.load(episode, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(episode, **{**arrays, "meta": np.array('{"spec_sha256": "another"}')})
    assert digest() == before
    np.savez(episode, **{**arrays, "actions": (arrays["actions"] + 1) % 3})
    assert digest() != before
    np.savez(episode, **arrays)
    key = next(iter(ck["model_state"]))
    ck["model_state"][key] = ck["model_state"][key] + 1e-3
    torch.save(ck, ck_path)
    assert digest() != before


def test_every_page_avoid_ablation_writes_depends_on_what_the_ablation_does():
    """Not only the pages named when the rule was written: ablation_table.page_name's every page, and
    each page beside it, reads the ablation's inputs and the sim part of the fingerprint."""
    from avoidcli.experiments import ablation_table

    for stem in ("quick", *sorted(ablation_table.OWN_PAGES), "another"):
        page = ablation_table.page_name(f"ablations/{stem}.yaml")
        for block in (page, f"{page}-families"):
            assert docs_check.parts_of(block) == ("behaviour", "sim"), block
            assert docs_check._kind(block) == "ablation", block
    assert docs_check.parts_of("demo") == ("behaviour",) and docs_check._kind("demo") == "demo"


def test_a_part_measured_later_at_a_runs_commit_joins_the_fingerprint_its_file_had(repo):
    """The file at the run's commit had no behaviour part; one measured there since (the history)
    does: the block is read by it, not by the source rule, so a later change of result code's form
    stales nothing."""
    kind = "AVX2/Intel AVX2"
    _fingerprint(repo, {kind: {"pipeline": "p1", "sim": "s1", "commit": "x"}})
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "the fingerprint, before its behaviour part")
    run = git(repo, "rev-parse", "HEAD")
    readme = repo / "README.md"
    readme.write_text(block("demo", run[:7], "numbers"))
    (repo / "avoidcli" / "sim" / "env.py").write_text("SPEED = 2.0  # a refactor of result code\n")
    _fingerprint(repo, {kind: {"pipeline": "p2", "behaviour": "b1", "sim": "s1"}}, {run: {kind: {"behaviour": "b1"}}})
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "a refactor; the behaviour part, and measured at the run's commit")
    assert _status(readme) == {"demo": "current"}
    _fingerprint(repo, {kind: {"pipeline": "p2", "behaviour": "b2", "sim": "s1"}}, {run: {kind: {"behaviour": "b1"}}})
    git(repo, "commit", "-qam", "another behaviour")
    assert _status(readme) == {"demo": "stale"}


def commit(repo, message: str) -> str:
    """Every change in ``repo`` committed as ``message``; the new commit's sha."""
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", message)
    return git(repo, "rev-parse", "HEAD")


def test_the_timings_block_counts_each_rows_inputs_from_its_own_run(repo):
    """A row's time goes old when its own inputs change after its own run: a new make demo config leaves the
    paper pipeline's row current, and the block with it; the paper config's change makes it stale."""
    (repo / "configs").mkdir()
    (repo / "configs" / "paper.yaml").write_text("train:\n  epochs: 2\n")
    (repo / "configs" / "demo.yaml").write_text("train:\n  epochs: 4\n")
    paper_run = commit(repo, "configs")
    (repo / "configs" / "demo.yaml").write_text("train:\n  epochs: 2\n")
    demo_run = commit(repo, "a new demo recipe")
    rows = f"<!-- avoid:row-inputs {paper_run[:12]}=configs/paper.yaml {demo_run[:12]}=configs/demo.yaml -->"
    readme = repo / "README.md"
    readme.write_text(block("timings", paper_run[:12], rows + "\n| demo | 2 min |"))
    commit(repo, "the block")
    (found,) = docs_check.run([readme])
    assert found.status == "current"
    (repo / "configs" / "paper.yaml").write_text("train:\n  epochs: 3\n")
    git(repo, "commit", "-qam", "a new paper recipe")
    (found,) = docs_check.run([readme])
    assert found.status == "stale" and "its inputs changed: configs/paper.yaml" in found.detail


def current_then_stale(repo, readme, harmless, changed: str) -> None:
    """After ``harmless()`` is committed the block is current; after ``changed`` (a path, then written anew)
    is committed it is stale, naming ``changed``: a change that cannot move the result marks nothing."""
    harmless()
    git(repo, "commit", "-qam", "a change that cannot move the result")
    assert [f.status for f in docs_check.run([readme])] == ["current"]
    (repo / changed).write_bytes(b"a new default")
    git(repo, "commit", "-qam", "a change that can")
    (found,) = docs_check.run([readme])
    assert found.status == "stale" and changed in found.detail


def test_the_realism_block_reads_the_default_checkpoint_alone_among_the_shipped_files(repo):
    """make realism flies the Makefile's DEFAULT_CHECKPOINT: shipping another network leaves its block current."""
    (repo / "Makefile").write_text("DEFAULT_CHECKPOINT ?= models/default.pt\n")
    (repo / "models").mkdir()
    (repo / "models" / "default.pt").write_bytes(b"default")
    (repo / "models" / "paper.pt").write_bytes(b"paper")
    readme = repo / "README.md"
    readme.write_text(block("realism", commit(repo, "models")[:12], "numbers"))
    commit(repo, "the block")
    current_then_stale(repo, readme, lambda: (repo / "models" / "paper.pt").write_bytes(b"again"), "models/default.pt")


def test_the_machines_block_reads_its_own_make_target_not_the_whole_makefile(repo):
    """make machines' block depends on its target's recipe and the variables it names: a change to the set-up's
    recipe leaves it current, a change to MAPS makes it stale."""
    make = "MAPS ?= 100\nmachines: setup ## help\n\tavoid eval --count $(MAPS)\n\nsetup:\n\tpip install\n"
    (repo / "Makefile").write_text(make)
    readme = repo / "README.md"
    readme.write_text(block("machines", commit(repo, "the Makefile")[:12], "numbers"))
    commit(repo, "the block")
    (repo / "Makefile").write_text(make.replace("pip install", "pip install -q").replace("## help", "## more help"))
    git(repo, "commit", "-qam", "another set-up recipe")
    assert [f.status for f in docs_check.run([readme])] == ["current"]
    (repo / "Makefile").write_text(make.replace("MAPS ?= 100", "MAPS ?= 50"))
    git(repo, "commit", "-qam", "fewer maps")
    (found,) = docs_check.run([readme])
    assert found.status == "stale" and "Makefile:machines" in found.detail


def test_a_row_inputs_line_may_name_the_default_checkpoint(repo):
    """The timings' suite row flies the default checkpoint: its row names DEFAULT_MODEL, read from the Makefile."""
    (repo / "Makefile").write_text("DEFAULT_CHECKPOINT ?= models/default.pt\n")
    (repo / "models").mkdir()
    (repo / "models" / "default.pt").write_bytes(b"default")
    (repo / "models" / "README.md").write_text("cards\n")
    run = commit(repo, "models")
    readme = repo / "README.md"
    line = f"<!-- avoid:row-inputs {run[:12]}=suites,{docs_check.DEFAULT_MODEL} -->"
    readme.write_text(block("timings", run[:12], line + "\n| suite | 9 min |"))
    commit(repo, "the block")
    current_then_stale(repo, readme, lambda: (repo / "models" / "README.md").write_text("again\n"), "models/default.pt")


def test_the_code_that_writes_a_block_counts_from_the_commit_that_wrote_it(repo):
    """docs/RESULTS.md's writer (tools/results_page.py) changed after the paper run and before the page was
    written: current. Changed after the page: stale."""
    (repo / "tools").mkdir()
    (repo / "tools" / "results_page.py").write_text("TITLE = 'Results'\n")
    run = commit(repo, "the writer")
    (repo / "tools" / "results_page.py").write_text("TITLE = 'Results, and more'\n")
    written = commit(repo, "the writer grows")
    page = repo / "RESULTS.md"
    page.write_text(
        f"<!-- results-page:begin -->\n<!-- avoid:provenance run={run[:12]} run_dirty=false written={written[:12]} "
        "written_dirty=false -->\n# Results\n<!-- results-page:end -->\n"
    )
    commit(repo, "the page")
    (found,) = docs_check.run([page])
    assert found.status == "current", found.detail
    (repo / "tools" / "results_page.py").write_text("TITLE = 'Other results'\n")
    git(repo, "commit", "-qam", "the writer changes again")
    (found,) = docs_check.run([page])
    assert found.status == "stale" and "tools/results_page.py" in found.detail
