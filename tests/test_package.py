"""The package's architecture, checked from its source: the import graph of avoidcli has no
cycle, arrows point down the layers, no module takes another module's private name, and the
imports left inside functions are third-party ones that say why."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "avoidcli"
# Lower layers never import higher ones: util < config, formats < sim, learn < flights, render < stages, human
# < experiments, integrations, viz < cli, commands. sim and learn are peers, and sim imports nothing of
# learn's (test_sim_flies_any_policy_and_imports_nothing_from_learn): it flies whatever answers the policy
# interface (avoidcli/sim/policy.py).
LAYER = {
    "util": 0,
    "errors": 0,
    "config": 1,
    "formats": 1,
    "sim": 2,
    "learn": 2,
    "flights": 3,
    "render": 3,
    "stages": 4,
    "human": 4,
    "experiments": 5,
    "integrations": 5,
    "viz": 5,
    "cli": 6,
    "commands": 6,
}


def modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = p.with_suffix("").relative_to(PACKAGE.parent).parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


def imports(name: str, path: Path):
    """(imported module, imported names, line, inside a function, the line's text) for each import."""
    tree = ast.parse(path.read_text())
    lines = path.read_text().splitlines()
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    in_function = {
        id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef)) for n in ast.walk(f)
    }
    type_only = {
        id(n)
        for i in ast.walk(tree)
        if isinstance(i, ast.If) and "TYPE_CHECKING" in ast.unparse(i.test)
        for n in ast.walk(i)
    }
    for node in ast.walk(tree):
        if id(node) in type_only:  # for annotations only: never imported at run time
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            yield target, [a.name for a in node.names], node.lineno, id(node) in in_function, lines[node.lineno - 1]
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, [], node.lineno, id(node) in in_function, lines[node.lineno - 1]


def graph() -> dict[str, set[str]]:
    mods = modules()
    edges: dict[str, set[str]] = {m: set() for m in mods}
    for m, p in mods.items():
        for target, names, *_ in imports(m, p):
            for n in names:
                if f"{target}.{n}" in mods:
                    edges[m].add(f"{target}.{n}")
            if target in mods and not all(f"{target}.{n}" in mods for n in names or ["?"]):
                edges[m].add(target)
        edges[m].discard(m)
    return edges


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(v: str) -> list[str] | None:
        state[v] = 1
        stack.append(v)
        for w in sorted(edges[v]):
            if state.get(w) == 1:
                return stack[stack.index(w) :] + [w]
            if w not in state and (c := visit(w)):
                return c
        stack.pop()
        state[v] = 2
        return None

    for v in sorted(edges):
        if v not in state and (c := visit(v)):
            return c
    return None


def layer(module: str) -> int:
    parts = module.split(".")
    return LAYER.get(parts[1], 0) if len(parts) > 1 else 0


def test_the_import_graph_has_no_cycle():
    cycle = find_cycle(graph())
    assert cycle is None, " -> ".join(cycle)


def test_the_cycle_finder_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_imports_point_down_the_layers():
    bad = [f"{m} imports {t}" for m, ts in graph().items() for t in ts if layer(t) > layer(m)]
    assert not bad, bad


def test_sim_flies_any_policy_and_imports_nothing_from_learn():
    edges = graph()
    assert any(t.startswith("avoidcli.sim") for t in edges["avoidcli.learn.policies"] | edges["avoidcli.stages.eval"])
    bad = [f"{m} imports {t}" for m, ts in edges.items() if m.startswith("avoidcli.sim") for t in ts]
    bad = [b for b in bad if b.split(" imports ")[1].startswith("avoidcli.learn")]
    assert not bad, bad


def test_no_module_takes_another_modules_private_name():
    bad = []
    for m, p in modules().items():
        for target, names, line, *_ in imports(m, p):
            if target.startswith("avoidcli") and target != m:
                bad += [f"{p.name}:{line}: {target}.{n}" for n in names if n.startswith("_") and n != "__version__"]
        for node in ast.walk(ast.parse(p.read_text())):  # module._name through an imported module
            if (
                isinstance(node, ast.Attribute)
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
                and isinstance(node.value, ast.Name)
                and node.value.id in _imported_modules(m, p)
            ):
                bad.append(f"{p.name}:{node.lineno}: {node.value.id}.{node.attr}")
    assert not bad, bad


def _imported_modules(name: str, path: Path) -> set[str]:
    mods = modules()
    out = set()
    for target, names, *_ in imports(name, path):
        out |= {n for n in names if f"{target}.{n}" in mods}
    return out


def test_imports_inside_functions_are_third_party_and_say_why():
    stdlib = set(sys.stdlib_module_names)
    bad = []
    for m, p in modules().items():
        for target, _, line, inside, text in imports(m, p):
            if not inside:
                continue
            first = target.split(".")[0]
            if first == "avoidcli" and not m.startswith("avoidcli.commands") or first in stdlib:
                bad.append(f"{p.name}:{line}: {text.strip()} (belongs at the top)")
            elif "#" not in text and first != "avoidcli":
                bad.append(f"{p.name}:{line}: {text.strip()} (say why it is here)")
    assert not bad, bad


@pytest.mark.parametrize("folder", [f.name for f in sorted(PACKAGE.iterdir()) if (f / "__init__.py").is_file()])
def test_each_folder_says_what_it_holds(folder):
    doc = ast.get_docstring(ast.parse((PACKAGE / folder / "__init__.py").read_text()))
    assert doc and len(doc) > 20


def test_every_stage_module_has_run():
    """stages/ holds stages: each module there is one, with its run(config, ...); what a stage is made
    of lives in the room named for it (flights/, formats/, learn/, ...)."""
    stages = sorted((PACKAGE / "stages").glob("*.py"))
    assert len(stages) >= 8
    missing = [
        p.name
        for p in stages
        if p.name != "__init__.py"
        and not any(isinstance(n, ast.FunctionDef) and n.name == "run" for n in ast.parse(p.read_text()).body)
    ]
    assert not missing, missing


# A newcomer holds a module in their head: its size and its functions' are kept small.
# Split by idea, not by line count: the limit is where a module has surely grown two ideas.
MAX_MODULE_LINES, MAX_CLI_LINES, MAX_FUNCTION_LINES = 600, 550, 60


def test_modules_and_functions_stay_small():
    too_long = []
    for m, p in modules().items():
        lines = len(p.read_text().splitlines())
        if lines > (MAX_CLI_LINES if m == "avoidcli.cli" else MAX_MODULE_LINES):
            too_long.append(f"{p.relative_to(PACKAGE.parent)}: {lines} lines")
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    too_long.append(f"{p.relative_to(PACKAGE.parent)}:{node.lineno}: {node.name}, {n} lines")
    assert not too_long, too_long


def test_importing_avoid_and_building_a_policy_change_nothing_process_wide(tmp_path):
    """``import avoidcli`` registers the env and nothing else global; a NetworkPolicy leaves torch's
    thread count and malloc's settings to whoever built it (the stages set their own)."""
    import subprocess

    probe = (
        "import torch; torch.set_num_threads(3); import avoidcli, avoidcli.sim, avoidcli.learn.policies; "
        "from avoidcli.learn import hardware; print(torch.get_num_threads(), hardware.buffers_kept())"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["3", "False"]


# The docs' upkeep (tools/: python -m tools results, docs-check) lives beside the package, never in it:
# the product imports nothing of it, and the wheel carries none of it.
TOOLS = PACKAGE.parent / "tools"
MAINTENANCE = {p.stem for p in TOOLS.glob("*.py")} - {"__init__", "__main__"}
# what the docs' tools were called inside avoidcli before they left it (results_page was results, run_view markdown)
MOVED_OUT = {
    "avoidcli/experiments/blocks.py",
    "avoidcli/experiments/timings.py",
    "avoidcli/experiments/model_cards.py",
    "avoidcli/experiments/results.py",
    "avoidcli/experiments/results_studies.py",
    "avoidcli/experiments/docs_check.py",
    "avoidcli/experiments/prose_figures.py",
    "avoidcli/experiments/markdown.py",
    "avoidcli/formats/docblocks.py",
}


def test_the_product_imports_nothing_of_the_docs_tools():
    bad = [
        f"{p.relative_to(PACKAGE.parent)}:{line}: {text.strip()}"
        for m, p in modules().items()
        for target, _, line, _, text in imports(m, p)
        if target.split(".")[0] == "tools"
    ]
    assert not bad, bad
    assert MAINTENANCE >= {"blocks", "docs_check", "docblocks", "timings", "model_cards", "results_page"}
    assert not [m for m in modules() if m.rsplit(".", 1)[-1] in MAINTENANCE], "a docs tool's name inside avoidcli"


def test_the_wheel_holds_the_product_and_none_of_the_docs_tools(tmp_path):
    """``pip wheel . --no-deps`` (from a copy of the checkout: the build writes build/ and egg-info where it runs)."""
    import importlib.util
    import shutil
    import subprocess
    import zipfile

    try:
        listed = subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            cwd=PACKAGE.parent,
            capture_output=True,
            check=True,
        ).stdout.decode()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git work tree: cannot tell the checkout's files from generated ones")
    src = tmp_path / "src"
    for rel in filter(None, listed.split("\0")):
        if (PACKAGE.parent / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(PACKAGE.parent / rel, src / rel)
    cmd = [sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "-q", "-w", str(tmp_path / "out")]
    if importlib.util.find_spec("setuptools") is not None:  # the venv's setuptools (3.12's venvs have none)
        cmd.append("--no-build-isolation")
    r = subprocess.run(cmd, cwd=src, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    [wheel] = (tmp_path / "out").glob("avoidcli-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {"avoidcli/cli.py", "avoidcli/formats/shipping.py", "avoidcli/util/markdown.py"} <= names
    assert not [n for n in names if n.startswith("tools/")], "tools/ is in the wheel"
    assert not MOVED_OUT & names, sorted(MOVED_OUT & names)
    assert not [n for n in names if n.endswith(".py") and Path(n).stem in MAINTENANCE], "a docs tool in the wheel"
