"""The import structure: no cycles inside the package, no study importing another.

Walks every ``import`` statement (at module level and inside functions; not
those under ``if TYPE_CHECKING:``, which never run) with :mod:`ast`.
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "telesph"
STUDIES = ("validation", "benchmarks", "paper_figures")


def _type_checking_lines(tree: ast.Module) -> set[int]:
    lines = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                lines.update(range(sub.lineno, (sub.end_lineno or sub.lineno) + 1))
    return lines


def imports_of(path: Path, package: str) -> set[str]:
    """Modules (dotted, absolute) that the file at ``path`` in ``package`` imports."""
    tree = ast.parse(path.read_text())
    skip = _type_checking_lines(tree)
    out = set()
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            if node.module:  # `from . import x` imports the modules x, not the package's names
                out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)  # `from . import x` names modules
    return out


def graph(top: Path, name: str) -> dict[str, set[str]]:
    """Module -> the modules of the same top-level package it imports."""
    modules = {}
    for path in top.rglob("*.py"):
        rel = path.relative_to(top.parent).with_suffix("")
        mod = ".".join(rel.parts).removesuffix(".__init__")
        package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
        modules[mod] = (path, package)
    return {mod: {m for m in imports_of(path, package) if m in modules and m != mod}
            for mod, (path, package) in modules.items()}


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected component of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(g[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_walker_finds_a_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(g) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_walker_reads_relative_imports(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from .a import f\n")
    (pkg / "a.py").write_text("def f():\n    from . import b\n")
    (pkg / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                              "    from .a import f\nimport pkg.a\n")
    g = graph(pkg, "pkg")
    assert g["pkg.a"] == {"pkg.b"} and g["pkg.b"] == {"pkg.a"} and g["pkg"] == {"pkg.a"}


def test_no_import_cycles_in_the_package():
    g = graph(PACKAGE, "telesph")
    # the package's __init__ re-exports the API: it imports, nothing imports it back
    g = {m: deps - {"telesph"} for m, deps in g.items()}
    assert not cycles(g), f"import cycles: {cycles(g)}"


# the one exception: the body-model study runs the extremes map and the Fig. 3 scene as
# two of its problems, with their own measurement (nothing imports it back)
CROSS_STUDY = {"validation/body_models.py": {"benchmarks", "paper_figures"}}


def test_no_study_imports_another():
    """validation, benchmarks and paper_figures share only telesph and refcodes (the
    reference-code harness), which imports no study; CROSS_STUDY lists the exception."""
    for path in (ROOT / "refcodes").rglob("*.py"):
        package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
        studies = {m.split(".")[0] for m in imports_of(path, package)} & set(STUDIES)
        assert not studies, f"{path.relative_to(ROOT)} imports {studies}"
    for study in STUDIES:
        for path in (ROOT / study).rglob("*.py"):
            package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
            others = {m.split(".")[0] for m in imports_of(path, package)} & set(STUDIES)
            allowed = {study} | CROSS_STUDY.get(path.relative_to(ROOT).as_posix(), set())
            assert others <= allowed, f"{path.relative_to(ROOT)} imports {others - allowed}"
    for study in STUDIES:  # and nothing imports the exceptions back
        for path in (ROOT / study).rglob("*.py"):
            package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
            back = {m for m in imports_of(path, package)
                    if m.replace(".", "/") + ".py" in CROSS_STUDY}
            assert not back, f"{path.relative_to(ROOT)} imports {back}"
