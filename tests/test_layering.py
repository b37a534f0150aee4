"""The house rules: planners stay below the world and the benchmark, bench/ stays above plugins, no import
cycles, no oversized modules.

The static checks read the sources with :mod:`ast` (nothing is imported); the planner check imports each
planner module in its own fresh interpreter and looks at ``sys.modules``.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: Largest allowed source module (lines).
MAX_LINES = 550
#: What importing a planner must not load (a name or any of its submodules).
PLANNER_FORBIDDEN = ("pybullet", "towerbench.world", "towerbench.bench")
#: What no module of the benchmark package may import (plugins sit above it).
BENCH_FORBIDDEN = ("towerbench.planners", "towerbench.envs")
#: Source roots checked for size (package name -> directory).
SIZE_ROOTS = ("towerbench", "towerbench.planners", "towerbench.envs")


def _package_dirs() -> dict[str, Path]:
    """Package name -> source directory, from ``[tool.setuptools] package-dir`` (the packages live apart)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10: the layout as it is written in pyproject.toml
        mapping = {"towerbench": "towerbench", "towerbench.planners": "planners", "towerbench.envs": "envs"}
    else:
        with open(REPO / "pyproject.toml", "rb") as f:
            mapping = tomllib.load(f)["tool"]["setuptools"]["package-dir"]
    return {pkg: REPO / d for pkg, d in mapping.items()}


def _modules() -> dict[str, Path]:
    """Every towerbench module name -> its file; a file under a nested package root takes that root's name."""
    roots = sorted(_package_dirs().items(), key=lambda kv: len(kv[1].parts), reverse=True)
    out: dict[str, Path] = {}
    seen: set[Path] = set()
    for pkg, root in roots:  # deepest directories first, so each file gets its most specific package
        for path in sorted(root.rglob("*.py")):
            if path in seen or "__pycache__" in path.parts:
                continue
            seen.add(path)
            rel = path.relative_to(root).with_suffix("").parts
            if rel[-1] == "__init__":
                rel = rel[:-1]
            out[".".join((pkg, *rel))] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve_from(module: str, node: ast.ImportFrom) -> str:
    """Absolute name of the module an ``ImportFrom`` reads from (relative imports resolved)."""
    if node.level == 0:
        return node.module or ""
    base = module.split(".")
    if not _is_package(module):
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _targets(module: str, node: ast.Import | ast.ImportFrom) -> Iterator[str]:
    """The modules an import statement loads: ``from pkg import sub`` loads ``pkg.sub`` when that is a module."""
    if isinstance(node, ast.Import):
        for alias in node.names:
            yield alias.name
        return
    src = _resolve_from(module, node)
    for alias in node.names:
        sub = f"{src}.{alias.name}"
        yield sub if sub in MODULES else src


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _module_level_imports(tree: ast.Module) -> Iterator[ast.Import | ast.ImportFrom]:
    """Imports executed when the module is imported: top level and inside module-level ``if``/``try``/``with``
    and class bodies, not in functions and not under ``if TYPE_CHECKING:``."""
    stack: list[ast.stmt] = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If):
            stack.extend(node.orelse if _is_type_checking(node.test) else node.body + node.orelse)
        elif isinstance(node, (ast.Try, ast.With, ast.ClassDef, ast.For, ast.While)):
            for field in ("body", "orelse", "finalbody"):
                stack.extend(getattr(node, field, []))
            for handler in getattr(node, "handlers", []):
                stack.extend(handler.body)


def _parse(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _within(name: str, prefixes: tuple[str, ...]) -> str | None:
    return next((p for p in prefixes if name == p or name.startswith(p + ".")), None)


def import_graph() -> dict[str, set[str]]:
    """Module-level import edges between towerbench modules."""
    graph: dict[str, set[str]] = {}
    for name, path in MODULES.items():
        deps = graph.setdefault(name, set())
        for node in _module_level_imports(_parse(path)):
            for target in _targets(name, node):
                if target in MODULES and target != name:
                    deps.add(target)
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle path ``[a, b, ..., a]`` per strongly connected component with more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    components: list[list[str]] = []

    def strongconnect(v: str) -> None:  # Tarjan; the graph has a few hundred nodes, recursion is fine
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strongconnect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                components.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strongconnect(v)
    cycles = []
    for comp in components:  # shortest path from the first member back to itself inside its component
        members, start = set(comp), comp[0]
        parent: dict[str, str] = {}
        frontier, found = [start], None
        while frontier and found is None:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v] & members):
                    if w == start:
                        found = v
                        break
                    if w not in parent:
                        parent[w] = v
                        nxt.append(w)
                if found is not None:
                    break
            frontier = nxt
        path = [start]
        v = found
        while v is not None and v != start:
            path.append(v)
            v = parent.get(v)
        cycles.append([start, *reversed(path[1:]), start])
    return cycles


# ------------------------------------------------------------------------------------------ the scanner itself
def test_cycle_finder_reports_the_path():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert find_cycles(graph) == [["a", "b", "c", "a"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []


def test_import_resolution_handles_relative_and_submodule_imports():
    tree = ast.parse(
        "from . import fast\nfrom .spheres import arm_spheres\nfrom towerbench.tower import primitives as tp\n"
        "import towerbench.world\nfrom typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import towerbench.bench\n"
        "def f():\n    import towerbench.envs\n"
    )
    targets = {t for node in _module_level_imports(tree) for t in _targets("towerbench.collision.compiled", node)}
    assert {
        "towerbench.collision.fast",
        "towerbench.collision.spheres",
        "towerbench.tower.primitives",
        "towerbench.world",
    } <= targets
    assert "towerbench.bench" not in targets and "towerbench.envs" not in targets


def test_module_map_covers_the_separate_package_roots():
    assert "towerbench.world" in MODULES
    assert any(m.startswith("towerbench.planners.") for m in MODULES)
    assert any(m.startswith("towerbench.envs.") for m in MODULES)
    assert "towerbench.planners.common" in MODULES and _is_package("towerbench.planners.common")


# ------------------------------------------------------------------------------------------ the rules
_PLANNER_IMPORT = """
import importlib, json, sys
FORBIDDEN = {forbidden!r}
chains = {{}}

class Spy:  # records the import chain (module frames) that first asks for a forbidden module
    def find_spec(self, name, path=None, target=None):
        hit = next((f for f in FORBIDDEN if name == f or name.startswith(f + ".")), None)
        if hit and hit not in chains:
            frame, chain = sys._getframe(1), []
            while frame is not None:
                mod = frame.f_globals.get("__name__", "")
                if frame.f_code.co_name == "<module>" and mod.startswith("towerbench") and mod not in chain:
                    chain.append(mod)
                frame = frame.f_back
            chains[hit] = [*reversed(chain), name]
        return None

sys.meta_path.insert(0, Spy())
importlib.import_module({module!r})
loaded = [f for f in FORBIDDEN if f in sys.modules]
print(json.dumps({{f: chains.get(f, []) for f in loaded}}))
"""

PLANNER_MODULES = sorted(m for m in MODULES if _within(m, ("towerbench.planners",)))


def test_importing_a_planner_loads_neither_pybullet_nor_the_world_nor_the_benchmark():
    assert PLANNER_MODULES
    procs = {
        m: subprocess.Popen(
            [sys.executable, "-c", _PLANNER_IMPORT.format(forbidden=PLANNER_FORBIDDEN, module=m)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for m in PLANNER_MODULES
    }
    offenders, errors = {}, {}
    for m, p in procs.items():
        out, err = p.communicate(timeout=300)
        if p.returncode != 0:
            errors[m] = err.strip().splitlines()[-1:] if err.strip() else [f"exit {p.returncode}"]
            continue
        loaded = json.loads(out.strip().splitlines()[-1])
        if loaded:
            offenders[m] = {f: " -> ".join(chain) for f, chain in loaded.items()}
    assert not errors, f"planner modules that fail to import: {errors}"
    assert not offenders, "planner modules that load what they must not (import chain): " + json.dumps(
        offenders, indent=1
    )


def test_bench_imports_no_planners_and_no_envs():
    offenders = []
    for name, path in sorted(MODULES.items()):
        if not _within(name, ("towerbench.bench",)):
            continue
        for node in ast.walk(_parse(path)):  # every import statement, function-local ones included
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for target in _targets(name, node):
                    if _within(target, BENCH_FORBIDDEN):
                        offenders.append(f"{path.relative_to(REPO)}:{node.lineno} imports {target}")
    assert not offenders, "bench/ must not import planners or envs:\n" + "\n".join(offenders)


def test_no_import_cycles():
    cycles = find_cycles(import_graph())
    assert not cycles, "module-level import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


@pytest.mark.parametrize("root", SIZE_ROOTS)
def test_no_module_over_the_size_limit(root):
    offenders = []
    for name, path in sorted(MODULES.items()):
        if _within(name, (root,)) and not any(
            _within(name, (other,)) for other in SIZE_ROOTS if other != root and other.startswith(root + ".")
        ):
            n = len(path.read_text(encoding="utf-8").splitlines())
            if n > MAX_LINES:
                offenders.append(f"{path.relative_to(REPO)} ({n} lines)")
    assert not offenders, f"modules over {MAX_LINES} lines: " + ", ".join(offenders)
