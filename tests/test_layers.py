"""The pipeline flows one way (docs/layout.md): each stage imports only the stages below it,
no module imports itself back through others, and imports inside functions (which hide
cycles) are the few that keep a heavy library or the command line's start-up lazy."""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import ROOT


PKG = ROOT / "hcsynth"


# bottom to top; a module belongs to the first entry that prefixes its dotted name
LAYERS = [
    ("hcsynth.version", "hcsynth.errors", "hcsynth.numerics", "hcsynth.yamlio", "hcsynth.files", "hcsynth.rng",
     "hcsynth.distributions"),
    ("hcsynth.physics",),
    ("hcsynth.spec",),
    ("hcsynth.control",),
    ("hcsynth.lower",),
    ("hcsynth.backends",),
    ("hcsynth.analysis",),
    ("hcsynth.sim",),
    ("hcsynth.robust",),
    ("hcsynth.identify",),
    ("hcsynth.tuning",),
    ("hcsynth.verify", "hcsynth.check", "hcsynth.init", "hcsynth.schema"),
    ("hcsynth.cli", "hcsynth.__main__"),
    ("hcsynth",),  # the package's own __init__: the public API over everything
]


MAX_FUNCTION_IMPORTS = 5  # hcsynth imports inside functions outside the CLI


def modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(ROOT).with_suffix("")
        name = ".".join(rel.parts)
        out[name[:-len(".__init__")] if name.endswith(".__init__") else name] = p
    return out


def layer(name: str) -> int:
    for i, group in enumerate(LAYERS):
        for prefix in group:
            if prefix == "hcsynth" and name != "hcsynth":
                continue
            if name == prefix or name.startswith(prefix + "."):
                return i
    raise AssertionError(f"{name} is in no layer: add it to LAYERS (and docs/layout.md)")


def imports(name: str, path: Path, known: dict) -> list[tuple[str, bool, int]]:
    """(imported module, inside a function, line) of every hcsynth import of a module."""
    tree = ast.parse(path.read_text())
    in_function = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            in_function.update(id(n) for n in ast.walk(node) if n is not node)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package.split(".")[:len(package.split(".")) - (node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else []))
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                out.append((sub if sub in known else target, id(node) in in_function, node.lineno))
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("hcsynth"):
            out.append((node.module, id(node) in in_function, node.lineno))
        elif isinstance(node, ast.Import):
            out.extend((a.name, id(node) in in_function, node.lineno) for a in node.names if a.name.startswith("hcsynth"))
    return out


def test_each_stage_imports_only_the_stages_below_it():
    known = modules()
    bad = []
    for name, path in known.items():
        for target, _, line in imports(name, path, known):
            if layer(target) > layer(name):
                bad.append(f"{path.relative_to(ROOT)}:{line}: {name} (layer {layer(name)}) imports {target} "
                           f"(layer {layer(target)})")
    assert not bad, "\n".join(bad)


def test_no_import_cycles():
    known = modules()
    graph = {n: {t for t, _, _ in imports(n, p, known) if t in known and t != n} for n, p in known.items()}
    state, stack, cycles = {}, [], []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for t in graph[n]:
            if state.get(t) == 1:
                cycles.append(" -> ".join(stack[stack.index(t):] + [t]))
            elif t not in state:
                visit(t)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    assert not cycles, "\n".join(cycles)


def test_few_imports_hide_inside_functions():
    known = modules()
    inner = [f"{known[n].relative_to(ROOT)}:{line}: {t}" for n, p in known.items() if layer(n) != layer("hcsynth.cli")
             for t, inside, line in imports(n, p, known) if inside]
    assert len(inner) <= MAX_FUNCTION_IMPORTS, "\n".join(inner)


def test_the_layer_test_sees_a_violation(tmp_path, monkeypatch):
    """The test can fail: a physics module importing the controller design is caught."""
    known = modules()
    fake = tmp_path / "bad.py"
    fake.write_text("from ..control.design import design\n")
    found = imports("hcsynth.physics.bad", fake, known)
    assert found == [("hcsynth.control.design", False, 1)]
    assert layer("hcsynth.control.design") > layer("hcsynth.physics.bad")


def test_docs_layout_has_a_row_for_every_module_and_no_other():
    import re

    text = (ROOT / "docs" / "layout.md").read_text()
    rows = set(re.findall(r"^\| `(hcsynth/[^`]+\.py)` \|", text, re.M))
    tree = {str(p.relative_to(ROOT)) for p in PKG.rglob("*.py")}
    assert not (tree - rows), f"modules without a row in docs/layout.md: {sorted(tree - rows)}"
    assert not (rows - tree), f"rows of docs/layout.md for no module: {sorted(rows - tree)}"


#: test files that test no one module: the public API, the README, this file, the recipes, the benchmarks
NOT_A_MODULE = {"test_api": "hcsynth/__init__.py", "test_readme": None, "test_layers": None, "test_extending": None,
                "test_bench": None}


def test_the_tests_mirror_the_package():
    """tests/<package>/test_<module>.py tests hcsynth/<package>/<module>.py (a module named like
    another package's, report.py, as test_<package>_<module>.py); tests/cli/ holds the command
    line's end-to-end tests (test_cli_*.py); the top-level modules' tests sit in tests/."""
    tests = ROOT / "tests"
    found = []
    for p in sorted(tests.rglob("test_*.py")):
        rel = p.relative_to(tests)
        if rel.parts[0] in ("extending", "bad_specs", "corpus"):
            continue
        stem = p.stem
        if len(rel.parts) == 1:
            ok = stem in NOT_A_MODULE or (PKG / f"{stem[5:]}.py").is_file()
        elif rel.parts[0] == "cli":
            ok = stem.startswith("test_cli_")
        else:
            pkg, module = rel.parts[0], stem[5:]
            ok = (PKG / pkg / f"{module}.py").is_file() or (
                module.startswith(pkg + "_") and (PKG / pkg / f"{module[len(pkg) + 1:]}.py").is_file())
        if not ok:
            found.append(str(rel))
        else:
            assert len(rel.parts) <= 2, rel
    assert not found, f"test files that mirror no module: {found}"
    assert len(list(tests.rglob("test_*.py"))) >= 40


def test_every_package_is_installed():
    """pyproject.toml lists every package of hcsynth/ (an installed copy lacking one fails to import)."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in PKG.rglob("__init__.py")}
    assert found <= listed, sorted(found - listed)
