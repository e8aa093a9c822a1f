"""python -m tools results models (tools/model_cards.py): a card for every shipped file, computed from the
file and a suite report; the default's first; the suite row where the report flew that file's bytes."""

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import torch
from conftest import REPO
from typer.testing import CliRunner

from avoidcli.errors import AvoidError
from avoidcli.formats.shipping import ship_checkpoint
from avoidcli.learn.policies import write_ensemble
from avoidcli.util.fileio import sha256_file, write_json
from avoidcli.util.stats import format_rate, wilson_interval
from tools import docs_check, model_cards
from tools.__main__ import app

RATE = re.compile(r"\d+/\d+ \(\d+%, 95% CI \d+-\d+%\)")


def git(repo, *args) -> str:
    return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True, check=True).stdout.strip()


@pytest.fixture
def shipped(data, tmp_path, monkeypatch):
    """models/ in tmp_path: the tiny checkpoint shipped from a quick run's path (a.pt), a copy with
    another learning rate shipped from an ablation lever's path (b.pt), and an ensemble of the two."""
    _, trained = data
    monkeypatch.chdir(tmp_path)  # shipped_from keeps the relative paths the commands were given
    sources = {
        "a.pt": Path("runs/quick/dagger2/train/checkpoint.pt"),
        "b.pt": Path("runs/ablation/wide/dagger4/train/checkpoint.pt"),
    }
    for name, src in sources.items():
        src.parent.mkdir(parents=True)
        ck = torch.load(trained / "train" / "checkpoint.pt", map_location="cpu", weights_only=False)
        ck["config"]["train"]["lr"] = 0.002 if name == "b.pt" else ck["config"]["train"]["lr"]
        torch.save(ck, src)
        ship_checkpoint(src, Path("models") / name)
    write_ensemble([Path("models/a.pt"), Path("models/b.pt")], Path("models/vote.json"))
    return Path("models")


def suite_report(path: Path, split: str, flown: dict, commit: str = "ab" * 20) -> Path:
    """A small suite report (avoid.suite-report v1, avoidcli/stages/suite.py): ``flown`` maps each label
    to (file, successes per family) for the families in_distribution, denser_2x and their pooled 'all'."""

    def stats(k, n):
        return {"successes": k, "worlds": n, "success_rate": k / n, "ci95": list(wilson_interval(k, n))}

    families = []
    for i, name in enumerate(("in_distribution", "denser_2x", "all")):
        n = (4, 2, 6)[i]
        policies = {label: stats(ks[i], n) for label, (_, ks) in flown.items()}
        families.append({"name": name, "worlds": n, "policies": {**policies, "scripted": stats(n, n)}})
    checkpoints = [{"label": lb, "path": str(f), "sha256": sha256_file(f), "step": 1} for lb, (f, _) in flown.items()]
    report = {
        "format": "avoid.suite-report",
        "version": 1,
        "code": {"commit": commit, "dirty": False},
        "suite": {"name": "standard", "file": "suites/standard.yaml", "sha256": "0" * 64},
        "split": split,
        "checkpoints": checkpoints,
        "families": families,
    }
    path.mkdir(parents=True, exist_ok=True)
    write_json(path / "suite.json", report)
    return path


def cards(text: str) -> dict:
    """Card heading -> the card's text."""
    parts = re.split(r"^## (.+)$", text, flags=re.M)
    return dict(zip(parts[1::2], parts[2::2]))


def test_a_card_per_file_the_default_first_and_the_suite_row_by_sha(shipped):
    suite = suite_report(
        Path("suite"), "test", {"a": (shipped / "a.pt", (3, 1, 4)), "v": (shipped / "vote.json", (4, 2, 6))}
    )
    text = model_cards.models_block(shipped, suite, shipped / "b.pt")
    found = cards(text)
    assert list(found) == ["b.pt (default)", "a.pt", "vote.json"]  # the default first, marked; then by name
    assert "The default checkpoint is `models/b.pt`" in text and "manifest.json` has no card" in text
    assert text.splitlines()[1].startswith(f"<!-- avoid:provenance run={'ab' * 6} ")  # the suite report's commit
    assert f"test seeds, flown at commit {'ab' * 3}a; machine: not recorded)" in text  # and what flew it, where kept
    a, b, vote = found["a.pt"], found["b.pt (default)"], found["vote.json"]
    assert f"| all | 6 | {format_rate(4, 6)} |" in a and f"| in_distribution | 4 | {format_rate(3, 4)} |" in a
    assert a.index("| all |") < a.index("| in_distribution |") < a.index("| denser_2x |")
    assert model_cards.NOT_FLOWN in b and "| all |" not in b  # b's bytes were never flown: no row is made up
    assert f"| all | 6 | {format_rate(6, 6)} |" in vote
    assert "[a.pt](#apt)" in vote and "[b.pt](#bpt-default)" in vote  # its members' cards
    assert "`train.lr=0.002`" in b and "train.lr=" not in a  # the recipe: what differs from the built-in config
    assert "`avoid ablation ablations/quick.yaml --only wide`, then `avoid ship runs/ablation/wide" in b
    assert "`avoid pipeline --config runs/quick/config.yaml`, then `avoid ship runs/quick/dagger2/train/" in a
    ck = torch.load(shipped / "a.pt", map_location="cpu", weights_only=False)
    assert f"{ck['data']['train_clips']} train clips" in a and f"weights_sha256 `{ck['weights_sha256']}`" in a
    assert f"file sha256 `{sha256_file(shipped / 'a.pt')}` (listed in manifest.json)" in a
    assert "run_dir=" not in text and "init_from" not in text  # paths left out


def test_several_reports_give_each_card_the_first_that_flew_its_file(shipped):
    newer = suite_report(Path("newer"), "test", {"b": (shipped / "b.pt", (4, 2, 6))}, commit="cd" * 20)
    older = suite_report(
        Path("older"), "test", {"a": (shipped / "a.pt", (3, 1, 4)), "b": (shipped / "b.pt", (0, 0, 0))}
    )
    text = model_cards.models_block(shipped, [newer, older], shipped / "b.pt")
    found = cards(text)
    assert f"| all | 6 | {format_rate(6, 6)} |" in found["b.pt (default)"]  # the newer report's row, not the older's
    assert "`newer/suite.json`" in found["b.pt (default)"] and "`older/suite.json`" in found["a.pt"]
    assert f"| all | 6 | {format_rate(4, 6)} |" in found["a.pt"] and model_cards.NOT_FLOWN in found["vote.json"]
    assert "--suite newer --suite older" in text
    # neither commit is in this repository's history: the first is the block's provenance
    assert text.splitlines()[1].startswith(f"<!-- avoid:provenance run={'cd' * 6} ")


def test_a_validation_report_gives_no_test_row(shipped):
    suite = suite_report(Path("suite"), "validation", {"a": (shipped / "a.pt", (3, 1, 4))})
    found = cards(model_cards.models_block(shipped, suite, shipped / "a.pt"))
    assert all(model_cards.NOT_FLOWN in card and "whose split is validation" in card for card in found.values())
    assert not RATE.search("".join(found.values()))


def test_the_page_is_made_with_its_title_and_rewritten_in_place(shipped):
    suite = suite_report(Path("suite"), "test", {"a": (shipped / "a.pt", (3, 1, 4))})
    page = model_cards.write(shipped, suite, shipped / "a.pt")
    assert page == shipped / "README.md"
    text = page.read_text()
    assert text.startswith("# Shipped checkpoints\n\n<!-- models:begin -->\n<!-- avoid:provenance ")
    assert text.rstrip().endswith("<!-- models:end -->")
    page.write_text(text.replace("# Shipped checkpoints", "# Shipped checkpoints\n\nA note kept above the block."))
    again = model_cards.write(shipped, suite, shipped / "a.pt").read_text()
    assert "A note kept above the block." in again and again.count("## a.pt (default)") == 1
    assert "README.md" not in cards(again)  # the page has no card of its own


def test_bad_inputs_are_one_line_naming_the_file(shipped):
    suite = suite_report(Path("suite"), "test", {"a": (shipped / "a.pt", (3, 1, 4))})
    with pytest.raises(AvoidError, match=r"--default models/c.pt: not a checkpoint of models; pass one of a.pt, b.pt"):
        model_cards.models_block(shipped, suite, shipped / "c.pt")
    with pytest.raises(AvoidError, match=r"nowhere/suite.json: missing; run the suite into nowhere first"):
        model_cards.models_block(shipped, Path("nowhere"), shipped / "a.pt")
    (shipped / "notes.txt").write_text("x")
    with pytest.raises(AvoidError, match=r"notes.txt: neither a checkpoint \(.pt\) nor an ensemble"):
        model_cards.models_block(shipped, suite, shipped / "a.pt")
    (shipped / "notes.txt").unlink()
    spec = json.loads((shipped / "vote.json").read_text())
    spec["members"][1]["sha256"] = "0" * 64  # the ensemble lists another file than b.pt
    write_json(shipped / "vote.json", spec)
    with pytest.raises(AvoidError, match=r"vote.json: members\[1\].*not the file listed"):
        model_cards.models_block(shipped, suite, shipped / "a.pt")


def test_the_command_writes_the_page_and_fails_in_one_line(shipped):
    runner = CliRunner()
    suite = suite_report(Path("suite"), "test", {"a": (shipped / "a.pt", (3, 1, 4))})
    r = runner.invoke(app, ["results", "models", "models", "--suite", "suite", "--default", "models/a.pt"])
    assert r.exit_code == 0, r.output
    assert "## a.pt (default)" in (shipped / "README.md").read_text()
    r = runner.invoke(app, ["results", "models", "--suite", "nowhere", "--default", "models/a.pt"])
    assert r.exit_code == 1 and "nowhere/suite.json: missing" in r.output and "Traceback" not in r.output
    assert suite.is_dir()


def test_a_dirty_tree_is_refused_and_the_committed_page_is_current_for_docs_check(shipped, tmp_path):
    git(tmp_path, "init", "-q", ".")
    git(tmp_path, "config", "user.email", "t@example.com")
    git(tmp_path, "config", "user.name", "t")
    git(tmp_path, "add", "models")
    git(tmp_path, "commit", "-qm", "models")
    suite = suite_report(
        Path("suite"), "test", {"a": (shipped / "a.pt", (3, 1, 4))}, git(tmp_path, "rev-parse", "HEAD")
    )
    (shipped / "vote.json").write_text((shipped / "vote.json").read_text() + "\n")  # uncommitted
    with pytest.raises(AvoidError, match="README.md: the tree has uncommitted changes"):
        model_cards.write(shipped, suite, shipped / "a.pt")
    assert not (shipped / "README.md").exists()
    git(tmp_path, "checkout", "-q", "--", "models/vote.json")
    model_cards.write(shipped, suite, shipped / "a.pt")
    git(tmp_path, "add", "models/README.md")
    git(tmp_path, "commit", "-qm", "the model cards")  # touches models/, but only the page itself
    [finding] = docs_check.check_file(shipped / "README.md", mark=False)
    assert (finding.block, finding.status, finding.ok) == ("models", "current", True)
    shutil.copy(shipped / "a.pt", shipped / "c.pt")
    git(tmp_path, "add", "models/c.pt")
    git(tmp_path, "commit", "-qm", "another checkpoint")
    [finding] = docs_check.check_file(shipped / "README.md", mark=False)
    assert finding.status == "stale" and "make models-docs" in docs_check.DEPENDS["models"][1]


def assert_page_covers(models: Path, page: Path) -> None:
    """Every file of ``models`` (its digest list and the page aside) has a card on ``page``; the default's
    comes first, marked, with a row of the suite's test split."""
    assert page.is_file(), f"{page} is missing; write it with make models-docs"
    text = page.read_text()
    found = cards(text)
    names = {h.removesuffix(" (default)") for h in found}
    shipped = {p.name for p in models.iterdir() if p.name not in ("manifest.json", "README.md")}
    assert shipped <= names, f"no card for {sorted(shipped - names)} in {page}; run make models-docs"
    first, card = next(iter(found.items()))
    assert first.endswith(" (default)") and sum(h.endswith(" (default)") for h in found) == 1
    assert "test seeds" in card and RATE.search(card), f"the default's card ({first}) shows no row of the test split"
    assert text.count("<!-- models:begin -->") == 1 and "<!-- avoid:provenance run=" in text


def test_every_shipped_file_has_a_card_and_the_default_a_test_row():
    """The committed page (make models-docs writes it) covers models/ as it is now."""
    assert_page_covers(REPO / "models", REPO / "models" / "README.md")
