"""`python -m tools docs-check`: which generated docs blocks come from a run whose result today's code
would not give again.

Every generated block names the commit of its run (its provenance line, tools/docblocks.py). A block
is **stale** when the code has changed what its run gives, or an input it was made from changed:

- what the code gives is the behaviour fingerprint (tools/fingerprint.py, ``tools/fingerprint.json``,
  per processor kind): the block is stale when the fingerprint of its run's commit (stored in the
  file at that commit, or measured there since and kept in its history) differs, on a kind both
  know, in a part the block depends on (``PARTS``), from the one stored now. A comment, a refactor
  or a docs change leaves the fingerprint, and so every block, as it was; ``make repro`` fails on a
  commit that changes behaviour without saying so (``make fingerprint``).
- a run whose commit has no fingerprint to compare (made before the fingerprint came, and never
  measured since) falls back to the source: stale when a later commit touched the result code
  (``RESULT_CODE``).
- its inputs (``DEPENDS``: the block's configs, suites, models, benchmarks) are compared by content
  between the run's commit and now: a YAML or JSON file by what it parses to, a Python file by its
  syntax tree without docstrings (a comment or a docstring changes nothing), any other file by its
  bytes.

Such a block must carry the stale mark (``--mark`` writes it and takes it off blocks that are current
again); ``docs-check`` fails when a block has no provenance, or its mark does not say what git says.
"""

from __future__ import annotations

import itertools
import json
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import yaml

from avoidcli.errors import AvoidError
from avoidcli.util.fileio import write_text
from tools import docblocks, timings
from tools.fingerprint import FINGERPRINT, differs

# The code every result's numbers depend on (what records, preprocesses, trains, flies and scores): read
# only for runs that no fingerprint can vouch for.
RESULT_CODE = (
    "avoidcli/sim",
    "avoidcli/learn",
    "avoidcli/config",
    "avoidcli/formats/world.py",
    "avoidcli/formats/geometry.py",
    "avoidcli/formats/episode.py",
    "avoidcli/formats/clips.py",
    "avoidcli/formats/checkpoint.py",
    "avoidcli/formats/eval_summary.py",
    "avoidcli/formats/forensics.py",
    "avoidcli/formats/suite_report.py",
    "avoidcli/formats/pipeline_report.py",
    "avoidcli/flights",
    "avoidcli/render",
    "avoidcli/human/fly.py",
    "avoidcli/human/front_ends.py",
    *(f"avoidcli/stages/{s}.py" for s in ("gen_world", "record", "preprocess", "train", "eval", "dagger", "suite")),
    "avoidcli/experiments/pipeline.py",
)
DEFAULT_MODEL = docblocks.DEFAULT_MODEL  # read from the Makefile of the checked repository (default_model)
# an input 'Makefile:<target>' is that target's recipe and the variables it names, not the whole Makefile
MAKE_TARGET = "Makefile:"


def default_model(repo: Path) -> str:
    """The Makefile's DEFAULT_CHECKPOINT in ``repo`` (the one place that names the default checkpoint)."""
    make = repo / "Makefile"
    found = re.findall(r"^DEFAULT_CHECKPOINT \?= (\S+)$", make.read_text(), re.M) if make.is_file() else []
    return found[0] if found else "models"


def resolve_inputs(repo: Path, paths: tuple[str, ...]) -> tuple[str, ...]:
    """``paths`` with DEFAULT_MODEL read from ``repo``'s Makefile."""
    return tuple(default_model(repo) if x == DEFAULT_MODEL else x for x in paths)


# block name -> (what else it depends on, the command that writes it anew)
DEPENDS: dict[str | None, tuple[tuple[str, ...], str]] = {
    "demo": (("configs/quick.yaml", "configs/demo.yaml"), "make demo && make demo-docs"),
    "paper-table": (("configs/quick.yaml", "configs/demo.yaml"), "make demo && make demo-docs"),
    "machines": (
        ("configs/quick.yaml", "configs/demo.yaml", f"{MAKE_TARGET}machines"),
        "make demo && make machines && make machines-docs",
    ),
    "paper-now": (
        ("configs/paper.yaml",),
        "avoid pipeline --config configs/paper.yaml && make paper-now-docs",
    ),
    "human": (("configs/human.yaml", "avoidcli/formats/keys.py"), "make human && make human-docs"),
    "human-suite": (
        ("configs/human.yaml", "avoidcli/formats/keys.py", "suites"),
        "make human && make human-suite && make human-suite-docs",
    ),
    # the cards (models/README.md) are written from the suite's report, not an input to it
    "robustness": (("suites", "models", ":(exclude)models/README.md"), "make suite-models && make robustness-docs"),
    # models/README.md is the block's own file: the commit that writes it leaves the block current
    "models": (("models", "suites", ":(exclude)models/README.md"), "make models-docs"),
    # an ablation page reads its own ablation file, config and record (ablation_inputs) beside these
    "ablation": (("ablations", "suites", "avoidcli/experiments/ablation.py"), "make ablation-docs"),
    "bench": (("benchmarks",), "make bench && make bench-docs"),
    # the quadrotor flown alone: its response is the fingerprint's dynamics part (parts_of), the code that
    # gives it no input of its own
    "dynamics": ((), "make dynamics-docs"),
    # make realism flies the default checkpoint alone (DEFAULT_MODEL: the Makefile's DEFAULT_CHECKPOINT):
    # shipping another file leaves its numbers as they are
    "realism": (
        ("suites", "configs/quick.yaml", DEFAULT_MODEL),
        "make realism && make realism-docs",
    ),
    # wall times: the code every block depends on, and each row's own inputs from its own run's commit (the
    # versions installed, the configs and suites it uses: tools/timings.INPUTS, the block's row-inputs line).
    # Not tests/, Makefile or pyproject.toml: they change with nearly every commit, and a block always marked
    # old says nothing.
    "timings": ((), "make timings-docs"),
    None: (
        (
            "configs/paper.yaml",
            # each study's code counts from that study's own commit (the page's row-inputs line): studies run
            # after the pipeline, and run again without it
            "avoidcli/experiments/results.py",  # the results page, before it moved to tools/
            "tools/results_page.py",
            # its lead reads other runs too: each part's inputs from its own run (the page's row-inputs line)
            "tools/results_lead.py",
        ),
        "make paper && make paper-ship && make paper-docs",
    ),
}
# the fingerprint's parts each block depends on (the rest: the tiny pipeline's alone)
SIM_BLOCKS = ("robustness", "models", "realism", "suites", "human-suite", "ablation")
# the pages a command writes whole, each one block: docs/RESULTS.md, and every page avoid ablation
# writes (ablation_table.page_name: ablation-page, ablation-<stem>-page, each with its -families page),
# which depends on what the block 'ablation' does
DEPENDS["results-page"] = DEPENDS[None]
DEPENDS["suites"] = DEPENDS["realism"]  # the README's summary of make realism's report


def ablation_inputs(repo: Path, block: str) -> tuple[str, ...]:
    """What an ablation page is made from: its own ablation file, the config its levers build on (its
    ``config:``) and its record (``ablation-page`` is ablations/quick.yaml's, ``ablation-<stem>-page``
    that of ablations/<stem>.yaml, each with its -families page), the suites and the table's code; not
    the other ablation files."""
    stem = block.removesuffix("-families").removesuffix("-page").removeprefix("ablation")
    own = f"ablations/{stem.removeprefix('-') or 'quick'}.yaml"
    try:
        base = (yaml.safe_load((repo / own).read_text()) or {}).get("config")
    except (OSError, yaml.YAMLError, AttributeError):
        base = None  # a file gone or unreadable: its own path still says it changed
    record = own.removesuffix(".yaml") + ".record.json"
    return (own, record, *([base] if isinstance(base, str) else []), *DEPENDS["ablation"][0][1:])


def _kind(block: str | None) -> str | None:
    """The name ``DEPENDS`` and ``SIM_BLOCKS`` know ``block`` by: an ablation page by 'ablation'."""
    return "ablation" if block and block.startswith("ablation-") and block.endswith(("-page", "-families")) else block


@dataclass
class Finding:
    file: Path
    block: str  # the block's name, or '(whole file)'
    run: str
    status: str  # 'current', 'stale', 'no provenance', 'unrecorded' (its run named no commit), 'not in history'
    detail: str
    marked: bool
    ok: bool


def _git(repo: Path, *args) -> str:
    return subprocess.run(["git", *args], capture_output=True, text=True, check=True, cwd=repo).stdout.strip()


def changes_since(repo: Path, commit: str, paths: tuple[str, ...]) -> list[str] | None:
    """The commits after ``commit`` (to HEAD) that touch ``paths``, newest first ('sha subject'
    lines), or None when ``commit`` is not in this repository's history."""
    try:
        full = _git(repo, "rev-parse", "--verify", "--quiet", f"{commit}^{{commit}}")
    except subprocess.CalledProcessError:
        return None
    existing = [p for p in paths if (repo / p).exists() or _git(repo, "log", "-1", "--format=%h", "--", p)]
    if not existing:
        return []
    out = _git(repo, "log", "--format=%h %s", f"{full}..HEAD", "--", *existing)
    return [line for line in out.splitlines() if line]


def parts_of(block: str | None) -> tuple[str, ...]:
    # the run's behaviour, not its bytes: a new config field at a default that changes nothing is no
    # change of result (tools/fingerprint.py: behaviour against pipeline)
    if _kind(block) == "dynamics":
        return ("dynamics",)  # avoid dynamics' response alone: no pipeline runs under that block
    return ("behaviour", "sim") if _kind(block) in SIM_BLOCKS else ("behaviour",)


def _show(repo: Path, commit: str, path: str) -> bytes | None:
    """The bytes of ``path`` at ``commit`` (None where it is not there): a checkpoint is not text."""
    r = subprocess.run(["git", "show", f"{commit}:{path}"], capture_output=True, cwd=repo)
    return r.stdout if r.returncode == 0 else None


def fingerprint_at(repo: Path, commit: str) -> dict:
    """What the code of ``commit`` gives, per processor kind: tools/fingerprint.json's kinds at that
    commit, and what the file now keeps in its history for it (measured since in a worktree of it)."""
    known: dict = {}
    then = _show(repo, commit, str(FINGERPRINT))
    if then:
        known.update(json.loads(then.decode()).get("kinds", {}))
    now = repo / FINGERPRINT
    if now.is_file():
        # measured since in a worktree of the same code: its parts join the file's (the behaviour part,
        # say, that the file at that commit did not have yet)
        for k, v in json.loads(now.read_text()).get("history", {}).get(commit, {}).items():
            known[k] = {**known.get(k, {}), **v}
    return known


def behaviour_changed(repo: Path, commit: str, parts: tuple[str, ...]) -> tuple[bool | None, str]:
    """Whether today's code gives another result than ``commit``'s on the fingerprint's ``parts``
    (None: no kind known at both to tell), and in words which kind and part."""
    now = repo / FINGERPRINT
    today = json.loads(now.read_text()).get("kinds", {}) if now.is_file() else {}
    then = fingerprint_at(repo, commit)
    shared = [k for k in today if k in then and all(p in then[k] and p in today[k] for p in parts)]
    if not shared:
        return None, ""
    for k in shared:
        changed = differs(then[k], today[k], parts)
        if changed:
            return True, f"its {' and '.join(changed)} fingerprint on {k} changed since"
    return False, f"the fingerprint on {', '.join(shared)} is the same as its run's"


def _code(data: bytes):
    """A Python file as what it does: its syntax tree without comments and docstrings."""
    import ast

    tree = ast.parse(data.decode())
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (
            isinstance(body, list)
            and body
            and isinstance(body[0], ast.Expr)
            and isinstance(getattr(body[0], "value", None), ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree)


def _parsed(data: bytes | None, path: str):
    if data is not None and path.endswith(".py"):
        try:
            return _code(data)  # a comment or a docstring changes nothing
        except (SyntaxError, UnicodeDecodeError, ValueError):
            return data
    if data is None or not path.endswith((".yaml", ".yml", ".json")):
        return data
    try:
        return yaml.safe_load(data.decode())  # JSON is YAML: a comment, an order or a spacing changes nothing
    except (yaml.YAMLError, UnicodeDecodeError):
        return data


def make_target(makefile: bytes | None, target: str) -> tuple[str, ...] | None:
    """A Makefile's ``target`` as what it does: its rule and recipe lines, and the definitions of the
    variables they name, and of those theirs (None without the file or the target)."""
    if makefile is None:
        return None
    lines = makefile.decode(errors="replace").replace("\\\n", " ").splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith(f"{target}:")), None)
    if start is None:
        return None
    recipe = itertools.takewhile(lambda line: line.startswith("\t"), lines[start + 1 :])
    rule = [lines[start].split("##")[0].rstrip(), *recipe]  # the help text after ## changes nothing
    defined = {m.group(1): line for line in lines if (m := re.match(r"^(\w+)\s*(?:\?|:)?=", line))}
    named, todo = set(), list(rule)
    while todo:
        for name in re.findall(r"\$\((?:call )?(\w+)", todo.pop()):
            if name in defined and name not in named:
                named.add(name)
                todo.append(defined[name])
    return tuple(rule) + tuple(sorted(defined[n] for n in named))


def inputs_changed(repo: Path, commit: str, paths: tuple[str, ...]) -> list[str]:
    """The files under ``paths`` whose content differs between ``commit`` and the work tree's HEAD:
    YAML and JSON by what they parse to, Python by its syntax tree without docstrings, other files by
    their bytes; 'Makefile:<target>' by that target's recipe and variables (make_target)."""
    targets = [p for p in paths if p.startswith(MAKE_TARGET)]
    paths = tuple(p for p in paths if p not in targets)
    out = []
    for t in targets:
        name = t[len(MAKE_TARGET) :]
        if make_target(_show(repo, commit, "Makefile"), name) != make_target(_show(repo, "HEAD", "Makefile"), name):
            out.append(t)
    if not paths:
        return out
    names = _git(repo, "diff", "--name-only", commit, "HEAD", "--", *paths).splitlines()
    return out + [n for n in names if _parsed(_show(repo, commit, n), n) != _parsed(_show(repo, "HEAD", n), n)]


def _mark_text(commit: str, regenerate: str) -> str:
    # no count and no 'last commit' here: the mark stays true while more commits come (docs-check lists them)
    return (
        f"> **From an older commit.** This block's run is at {commit[:7]}; what its numbers depend on has "
        f"changed since (`make docs-check` says what). Regenerate with `{regenerate}`."
    )


def check_file(path: Path, mark: bool) -> list[Finding]:
    path = Path(path)
    if not path.is_file():
        raise AvoidError(f"{path}: not found; pass README.md or a file under docs/")
    try:
        repo = Path(_git(path.resolve().parent, "rev-parse", "--show-toplevel"))
    except (subprocess.CalledProcessError, FileNotFoundError):
        raise AvoidError(
            f"{path}: not inside a git work tree; docs-check compares commits, run it in a clone"
        ) from None
    text = path.read_text()
    findings = []
    # from the last block to the first, so that a mark written below leaves the lines above in place
    for b in reversed(docblocks.blocks(text)):
        finding, want = _check_block(path, repo, b, text.splitlines())
        findings.append(finding)
        if mark and want is not False:
            text = docblocks.set_mark(text, b, want)
    if mark and text != path.read_text():
        write_text(path, text)
        findings = [_as_marked(f) for f in findings]
    return list(reversed(findings))


def _check_block(path: Path, repo: Path, b, text_lines: list[str]) -> tuple[Finding, str | None | bool]:
    """The block's finding, and the mark it should carry (text, None for none, False: leave it as it is).
    A block made from runs at several commits (its row-inputs line) counts each run's inputs from its own."""
    extra, regenerate = DEPENDS.get(_kind(b.name), DEPENDS[None] if b.name is None else ((), "its generating command"))
    if _kind(b.name) == "ablation":
        extra, regenerate = ablation_inputs(repo, b.name), "make ablation-docs"
    extra = resolve_inputs(repo, extra)
    name = b.name or "(whole file)"
    run = b.provenance.get("run")
    marked = b.stale_span is not None
    if not run:
        detail = "the block names no run commit; write it again with its command"
        return Finding(path, name, "-", "no provenance", detail, marked, False), False
    if run == "unknown":
        detail = "its run recorded no commit: it cannot be checked, and is marked as from an older commit"
        want = (
            "> **From an older commit.** This block's run recorded no commit, so no commit is known to "
            f"reproduce it. Regenerate with `{regenerate}`."
        )
        return Finding(path, name, run, "unrecorded", detail, marked, marked), want
    try:
        full = _git(repo, "rev-parse", "--verify", "--quiet", f"{run}^{{commit}}")
    except subprocess.CalledProcessError:
        detail = f"{run} is not in this clone's history (a shallow clone?)"
        return Finding(path, name, run, "not in history", detail, marked, True), False
    changed, why = behaviour_changed(repo, full, parts_of(b.name))
    if changed is None:  # no fingerprint vouches for its run: the source decides
        code = changes_since(repo, run, RESULT_CODE) or []
        why = f"{len(code)} later commits touch its code, the last {code[0]}" if code else ""
        changed = bool(code)
    # a block made from several runs (the timings, the results page's lead) names each one's commit and inputs:
    # those count from that run; the block's own inputs from its run (the code: since the oldest, above)
    rows = timings.parse_row_inputs(text_lines[b.begin : b.end]) or []
    # the code that writes a block (tools/) counts from the commit that wrote it, what its run read from the run's
    writer = tuple(x for x in extra if x.startswith("tools/"))
    written = b.provenance.get("written")
    if writer and written not in (None, "unknown"):
        rows = [*rows, (written, writer)]
        extra = tuple(x for x in extra if x not in writer)
    each = (n for c, p in rows for n in inputs_changed(repo, c, resolve_inputs(repo, p)))
    inputs = sorted({*inputs_changed(repo, full, extra), *each})
    stale = changed or bool(inputs)
    if stale:
        detail = "; ".join(
            x for x in (why if changed else "", f"its inputs changed: {', '.join(inputs)}" if inputs else "") if x
        )
    else:
        detail = why or "no commit since its run touches its code"
        detail += "; its inputs are as they were" if extra else ""
    finding = Finding(path, name, run, "stale" if stale else "current", detail[:160], marked, marked == stale)
    return finding, _mark_text(run, regenerate) if stale else None


def _as_marked(f: Finding) -> Finding:
    """A finding once the file carries the marks it should."""
    marked = f.marked if f.status == "not in history" else f.status in ("stale", "unrecorded")
    return Finding(f.file, f.block, f.run, f.status, f.detail, marked, True)


def run(paths: list[Path], mark: bool = False) -> list[Finding]:
    return [f for p in paths for f in check_file(p, mark)]
