"""The package's dependency rules (docs/architecture.md), read from the source with ``ast``: core imports nothing else
of PhyPlan, only plugins import plugins, the core stays small, and no modules import each other in a cycle."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "phyplan"
CORE_LINES = 1500
CYCLES_ALLOWED: list[set[str]] = []


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def imports(path: Path) -> set[str]:
    """Every PhyPlan module ``path`` imports, at the top, in a function or under TYPE_CHECKING: ``from a import b``
    counts as ``a.b`` where that is a module, else as ``a``."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the package, up level - 1
                up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(up + ([base] if base else []))
            for a in node.names:
                found.add(f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base)
    return {m for m in found if m == "phyplan" or m.startswith("phyplan.")}


GRAPH = {name: imports(path) & MODULES.keys() for name, path in MODULES.items()}


def test_the_graph_sees_the_imports():  # guards the checks below against a parser that finds nothing
    assert "phyplan.core.task" in GRAPH["phyplan.run.runner"]
    assert "phyplan.compose.world" in GRAPH["phyplan.plugins.simulators.skills_sim"]
    assert sum(len(v) for v in GRAPH.values()) > 200


def test_core_imports_nothing_outside_core():
    offenders = {}
    for module, path in MODULES.items():
        if module == "phyplan.core" or module.startswith("phyplan.core."):
            bad = sorted(m for m in imports(path) if m != "phyplan.core" and not m.startswith("phyplan.core."))
            if bad:
                offenders[module] = bad
    print(offenders)
    assert not offenders, f"phyplan.core imports outside core: {offenders}"


def plugin_strings(path: Path) -> set[str]:
    """Lazy targets in ``path``: strings (f-strings' text included, docstrings not) naming ``phyplan.plugins``."""
    tree = ast.parse(path.read_text(), str(path))
    docs = {
        id(n.body[0].value)
        for n in ast.walk(tree)
        if isinstance(n, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
        and n.body
        and isinstance(n.body[0], ast.Expr)
    }
    return {
        n.value
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs
        and n.value.startswith("phyplan.plugins")
    }


def test_only_plugins_import_plugins():
    offenders = {}
    for path in MODULES.values():
        rel = path.relative_to(ROOT).as_posix()
        if rel.startswith("plugins/"):
            continue
        bad = sorted(m for m in imports(path) if m.startswith("phyplan.plugins")) + sorted(plugin_strings(path))
        if bad:
            offenders[rel] = bad
    print("outside phyplan/plugins, importing phyplan.plugins:", offenders)
    assert not offenders, f"only plugins may import phyplan.plugins: {offenders}"


def test_the_core_is_small():
    lines = sum(len(p.read_text().splitlines()) for p in (ROOT / "core").glob("*.py"))
    print(f"phyplan/core: {lines} lines")
    assert lines <= CORE_LINES, f"phyplan/core/*.py has {lines} lines; keep contracts there, at most {CORE_LINES}"


def cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = set()
            while True:
                w = stack.pop()
                on.discard(w)
                part.add(w)
                if w == v:
                    break
            if len(part) > 1:
                out.append(part)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


@pytest.mark.parametrize(
    ("graph", "expected"),
    [({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [{"a", "b", "c"}]), ({"a": {"b"}, "b": set()}, [])],
)
def test_the_cycle_finder(graph, expected):
    assert cycles(graph) == expected


def through_inits(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The graph of modules alone: an import of a package (its ``__init__`` re-exports) stands for the modules that
    ``__init__`` imports, so that ``pkg.a`` importing ``pkg`` whose init imports ``pkg.a`` is no cycle, while
    ``pkg.a -> pkg -> pkg.b -> pkg.a`` is."""
    packages = {m for m, p in MODULES.items() if p.name == "__init__.py"}

    def expand(module: str, seen: frozenset[str]) -> set[str]:
        out = set()
        for d in graph[module]:
            if d in packages and d not in seen:
                out |= expand(d, seen | {d})
            elif d not in packages:
                out.add(d)
        return out

    return {m: expand(m, frozenset({m})) - {m} for m in graph if m not in packages}


def test_no_import_cycles():
    found = [c for c in cycles(through_inits(GRAPH)) if c not in CYCLES_ALLOWED]
    print("import cycles:", found)
    assert not found, f"modules that import each other (directly or round a loop): {found}"


def test_the_version_is_written_once():
    """pyproject.toml is the one place; the package and the citation file do not repeat it."""
    from importlib import metadata

    import phyplan

    assert phyplan.__version__ == metadata.version("phyplan")
    citation = (ROOT.parent / "CITATION.cff").read_text()
    assert not [line for line in citation.splitlines() if line.startswith("version:")]
    literal = f'"{metadata.version("phyplan")}"'
    assert not [p for p in MODULES.values() if literal in p.read_text()], f"{literal} written in the package"
