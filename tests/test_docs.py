"""The front door and the docs: the README's size and what it must say, links that resolve, an index
that names every page, and no measured figure typed outside the generated blocks."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tools import prose_figures

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
DOCS = sorted((REPO / "docs").glob("*.md"))
PAGES = [README, *DOCS, REPO / "models" / "README.md"]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s#]+)(?:#[^)]*)?\)")


def test_the_readme_is_a_front_door():
    text = README.read_text(encoding="utf-8")
    assert len(text) <= 12_000, f"README.md has {len(text)} characters; move sections into docs/ (at most 12,000)"
    assert "doi.org/" in text, "the README links the paper"
    pictures = [m.group(1) for m in re.finditer(r"!\[[^\]]*\]\(([^)\s]+)\)", text)]
    assert pictures and all((REPO / p).is_file() for p in pictures), pictures
    assert ".venv/bin/avoid" in text and "source .venv/bin/activate" in text, "how to run avoid after set-up"
    assert "(LICENSE)" in text and (REPO / "LICENSE").is_file()


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_resolves(page):
    if not page.is_file():
        pytest.fail(f"{page.relative_to(REPO)} is missing")
    broken = [
        url
        for url in LINK.findall(page.read_text(encoding="utf-8"))
        if not url.startswith(("http://", "https://", "mailto:")) and not (page.parent / url).exists()
    ]
    assert not broken, f"{page.relative_to(REPO)} links to what does not exist: {broken}"


def test_the_docs_index_names_every_page():
    index = (REPO / "docs" / "README.md").read_text(encoding="utf-8")
    linked = {Path(u).name for u in LINK.findall(index)}
    missing = [p.name for p in DOCS if p.name != "README.md" and p.name not in linked]
    assert not missing, f"docs/README.md does not link {missing}"


def test_no_measured_figure_stands_outside_the_generated_blocks():
    figures = prose_figures.find([p for p in PAGES if p.is_file()])
    assert not figures, "measured figures typed into prose (put them in a generated block):\n" + "\n".join(
        map(str, figures[:20])
    )


def test_the_scan_catches_a_typed_figure_and_nothing_else(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "\n".join(
            [
                "# A page",
                "The quick pipeline took 252.9 s here, about 5 minutes.",  # two times
                "It crossed 19/20 unseen maps, 95% of them, 1.7x faster, and 305 of 320 in the suite.",
                "Each interval is a 95% Wilson interval; the paper reports 96% and 81% and 3 of 3 maps.",
                "Clips of 8 frames at 32x32, a 3x3x3 kernel, a 7:3 split, 15 Hz; run `avoid eval --fresh 100`.",
                "<!-- demo:begin -->",
                "<!-- avoid:provenance run=abc run_dirty=false written=abc written_dirty=false -->",
                "| bc | 6/20 (30%, 95% CI 15-52%) | 68.3 s |",
                "<!-- demo:end -->",
                "```",
                "took 12 s",
                "```",
            ]
        )
        + "\n"
    )
    found = [(f.line, f.figure) for f in prose_figures.find([page])]
    assert found == [
        (2, "252.9 s"),
        (2, "5 minutes"),
        (3, "19/20"),
        (3, "95%"),
        (3, "1.7x"),
        (3, "305 of 320"),
    ]


def test_a_page_a_command_writes_whole_is_one_block(tmp_path):
    """A provenance line alone does not make a page generated: the page is one block, markers and all
    (python -m tools results page, avoid ablation --out write them)."""
    page = tmp_path / "RESULTS.md"
    page.write_text(
        "<!-- avoid:provenance run=abc run_dirty=false written=abc written_dirty=false -->\n"
        "# Results\nThe pipeline took 1462.3 s.\n"
    )
    assert [f.figure for f in prose_figures.find([page])] == ["1462.3 s"]
    page.write_text("<!-- results-page:begin -->\n" + page.read_text() + "<!-- results-page:end -->\n")
    assert prose_figures.find([page]) == []


# ------------------------------------------------------------------ the default checkpoint, named one way
GENERATED = re.compile(r"<!-- ([\w-]+):begin -->.*?<!-- \1:end -->", re.S)  # rewritten by their commands
CALLED_DEFAULT = (
    re.compile(r"\bdefault\b[^.\n|]{0,60}?(models/[\w.-]+\.(?:pt|json))"),  # 'the default, `models/x.pt`'
    re.compile(r"(models/[\w.-]+\.(?:pt|json))`?\)?,? (?:is |\()?the default\b"),  # 'models/x.pt is the default'
)


def default_checkpoint() -> str:
    """The one source that names the default checkpoint: the Makefile's DEFAULT_CHECKPOINT."""
    found = re.findall(r"^DEFAULT_CHECKPOINT \?= (\S+)$", (REPO / "Makefile").read_text(), re.M)
    assert len(found) == 1, "the Makefile names DEFAULT_CHECKPOINT once"
    return found[0]


def help_texts() -> dict[str, str]:
    """Every command's help and examples, avoid's and the docs' tools'."""
    from avoidcli.cli import app
    from tools.__main__ import app as tools_app

    out = {}
    for name, a in (("avoid", app), ("python -m tools", tools_app)):
        groups = [(name, a), *((f"{name} {g.name}", g.typer_instance) for g in a.registered_groups)]
        for prefix, group in groups:
            for c in group.registered_commands:
                out[f"{prefix} {c.name}"] = f"{c.callback.__doc__ or ''}\n{c.epilog or ''}"
    return out


def called_default(text: str) -> list[str]:
    text = GENERATED.sub("", text)
    return [m.group(1) for pattern in CALLED_DEFAULT for m in pattern.finditer(text)]


def test_the_default_checkpoint_is_named_one_way_everywhere():
    default = default_checkpoint()
    assert (REPO / default).is_file()
    changelog = (REPO / "CHANGELOG.md").read_text()
    unreleased = changelog[: changelog.index("\n## ", changelog.index("## Unreleased") + 5)]
    texts = {p.name: p.read_text() for p in [REPO / "README.md", *DOCS, REPO / "models" / "README.md"]}
    texts |= {"CHANGELOG.md (Unreleased)": unreleased, **help_texts()}
    wrong = [f"{where}: {name}" for where, text in texts.items() for name in called_default(text) if name != default]
    assert not wrong, f"called the default, but the Makefile's DEFAULT_CHECKPOINT is {default}: {wrong}"
    assert called_default("The default, `models/other.pt`, flies") == ["models/other.pt"]  # the scan bites
    # every checkpoint a help example flies (not one it writes: --out, --to) is one that ships
    shipped = {f"models/{p.name}" for p in (REPO / "models").iterdir()}
    flown = r"(?<!--out )(?<!--to )(?<!-o )(models/[\w.-]+\.(?:pt|json))"
    named = {m for text in help_texts().values() for m in re.findall(flown, text)}
    assert named <= shipped, named - shipped


def test_no_two_tracked_paths_differ_only_by_case():
    """A clone on a case-insensitive file system (macOS's default) would keep one of them."""
    import subprocess

    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    seen: dict[str, str] = {}
    clashes = [(seen[f.lower()], f) for f in files if seen.setdefault(f.lower(), f) != f]
    assert not clashes, clashes


QUOTED = re.compile(r"(?:`|^|\$ |&& |; )(avoid|python -m tools) ([a-z][a-z-]*)(?: ([a-z][a-z-]*))?", re.M)


def quoted_commands() -> set[tuple[str, ...]]:
    """Every `avoid CMD` (and `python -m tools CMD`) the README and the docs quote in code spans and
    blocks, outside the generated blocks (their commands write them anew: tools/ quotes no old name)."""
    found = set()
    for page in [REPO / "README.md", *DOCS, REPO / "models" / "README.md"]:
        text = GENERATED.sub("", page.read_text())
        code = re.findall(r"```.*?```", text, re.S) + re.findall(r"`[^`\n]+`", text)
        for chunk in code:
            for tool, cmd, sub in QUOTED.findall(chunk.strip("`")):
                found.add((tool, cmd, sub))
    return found


def test_every_quoted_command_exists():
    from typer.testing import CliRunner

    from avoidcli.cli import app
    from tools.__main__ import app as tools_app

    apps = {"avoid": app, "python -m tools": tools_app}
    missing = []
    for tool, cmd, sub in sorted(quoted_commands()):
        a = apps[tool]
        groups = {g.name: g.typer_instance for g in a.registered_groups}
        names = {c.name for c in a.registered_commands}
        if cmd in groups:
            args = [cmd, sub, "--help"] if sub else [cmd, "--help"]
        elif cmd in names:
            args = [cmd, "--help"]
        else:
            missing.append(f"{tool} {cmd}")
            continue
        r = CliRunner().invoke(a, args)
        if r.exit_code != 0:
            missing.append(f"{tool} {' '.join(args[:-1])} (exit {r.exit_code})")
    assert len(quoted_commands()) > 20  # the scan finds the docs' commands
    assert not missing, missing
    writers = "".join(p.read_text() for p in (REPO / "tools").glob("*.py"))
    assert not re.search(r"`avoid (results|docs-check)\b", writers)  # what the blocks will say once made again


# Pages a person reads in one sitting: 15,000 characters at most (a page that grows past it is split
# by topic, a generated one by its generator: the ablation's page per family, say).
# docs/RESULTS.md: issue 47's lead (both scales, both suites' leaderboards, the human path, the realism and
# dynamics families) and each section's commit and processor took it to 29,000; its generator is to write the
# lead as a page of its own (tools/results_lead.py), which will take it off this list.
STILL_OVERSIZED: set[str] = {"RESULTS.md"}


def test_no_page_grows_past_15000_characters():
    pages = {p.name: p for p in DOCS} | {
        "README.md (top)": REPO / "README.md",
        "models/README.md": REPO / "models" / "README.md",
    }
    over = sorted(n for n, p in pages.items() if len(p.read_text(encoding="utf-8")) > 15_000)
    assert set(over) <= STILL_OVERSIZED, sorted(set(over) - STILL_OVERSIZED)


# Each make target that reads another's output, the variable that names what it reads, and the target
# that writes it: on a missing input it says in one line which to run first, and writes nothing.
NEEDS = [
    ("demo-docs", "RUN_DIR", "demo"),
    ("view", "RUN_DIR", "demo"),
    ("machines", "RUN_DIR", "demo"),
    ("human-docs", "HUMAN_DIR", "human"),
    ("human-suite", "HUMAN_DIR", "human"),
    ("human-suite-docs", "HUMAN_SUITE", "human-suite"),
    ("models-docs", "MODELS_SUITE", "suite-models"),
    ("robustness-docs", "MODELS_SUITE", "suite-models"),
    ("realism-docs", "REALISM_SUITE", "realism"),
    ("paper-docs", "PAPER_DIR", "paper"),
]


@pytest.mark.parametrize("target, var, first", NEEDS, ids=[t for t, _, _ in NEEDS])
def test_a_make_target_missing_its_input_names_the_target_to_run_first(target, var, first, tmp_path):
    import shutil
    import subprocess
    import sys

    if shutil.which("make") is None:
        pytest.skip("no make here")
    venv = Path(sys.executable).parent.parent  # the venv running the tests stands in for .venv
    r = subprocess.run(
        [
            "make",
            "--no-print-directory",
            "-o",
            f"{venv}/.installed",
            f"VENV={venv}",
            f"{var}={tmp_path / 'none'}",
            target,
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    said = [line for line in r.stderr.splitlines() if line.startswith(f"make {target}:")]
    assert r.returncode != 0 and said and f"make {first} first" in said[0], r.stdout + r.stderr
    assert "Traceback" not in r.stderr


def test_make_alone_lists_the_newcomers_targets_first_then_the_long_runs_then_the_docs():
    import shutil
    import subprocess

    if shutil.which("make") is None:
        pytest.skip("no make here")
    out = subprocess.run(["make", "--no-print-directory"], cwd=REPO, capture_output=True, text=True, check=True).stdout
    names = [line.split()[0] for line in out.splitlines() if line.startswith("  ")]
    heads = [line for line in out.splitlines() if line and not line.startswith(" ")]
    assert names[:6] == ["setup", "demo", "test", "stages", "suite", "view"], names[:6]
    assert heads[1:] == [
        "start here:",
        "the long runs (each writes under runs/ only):",
        "docs, checks and maintenance:",
    ]
    assert names.index("paper") < names.index("docs") < names.index("lint")
    assert len(names) == len(set(names))  # each once
    makefile = (REPO / "Makefile").read_text()
    assert set(names) == set(re.findall(r"^([a-z0-9-]+):[^=\n]*## ", makefile, re.M))  # and every one with a ##
