"""The architecture contracts (``[tool.importlinter]`` in pyproject.toml, docs/architecture.md), module sizes, and
what importing a planner loads.

import-linter (grimp) walks one directory per root package, but towerbench is spread over several source roots
(``[tool.setuptools] package-dir``: ``planners/`` is installed as ``towerbench.planners``, ``envs/`` as
``towerbench.envs`` ...). So the contracts run on a copy of the installed layout, built from ``package-dir`` and
``packages``, in a subprocess whose ``PYTHONPATH`` puts that copy first.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("importlinter")  # Python 3.11+ (the dev extra installs it there)

import tomllib  # noqa: E402  (3.11+, like import-linter)

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = REPO / "pyproject.toml"
#: Largest allowed source module (lines).
MAX_LINES = 550
#: What importing a planner must not put in ``sys.modules`` (contract "planners" checks the same statically).
PLANNER_FORBIDDEN = ("pybullet", "pybullet_utils", "towerbench.world", "towerbench.experiment")


def installed_files() -> dict[Path, Path]:
    """Each ``.py`` file of the installed package: its path inside site-packages -> its source file.

    Mirrors setuptools: a listed package's directory is its longest ``package-dir`` prefix's directory plus the rest
    of its name, and only that directory's own modules belong to it (subpackages are listed separately).
    """
    setup = tomllib.loads(PYPROJECT.read_text(encoding="utf-8"))["tool"]["setuptools"]
    roots: dict[str, str] = setup["package-dir"]
    out: dict[Path, Path] = {}
    for package in setup["packages"]:
        parts = package.split(".")
        n = next(n for n in range(len(parts), 0, -1) if ".".join(parts[:n]) in roots)  # longest prefix first
        src = REPO / roots[".".join(parts[:n])] / Path(*parts[n:])
        for path in sorted(src.glob("*.py")):
            out[Path(*parts, path.name)] = path
    return out


def build_tree(dest: Path) -> Path:
    """Copy the installed layout under ``dest`` (copies, not symlinks: grimp's ``os.walk`` skips linked dirs)."""
    for rel, src in installed_files().items():
        (dest / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dest / rel)
    return dest


def lint(tree: Path) -> subprocess.CompletedProcess[str]:
    """Run ``lint-imports`` with pyproject.toml's contracts on ``tree`` (a fresh interpreter: grimp finds the
    package through ``importlib``, which must see the copy, not the editable install)."""
    env = {**os.environ, "PYTHONPATH": str(tree), "NO_COLOR": "1", "COLUMNS": "200"}
    cmd = [sys.executable, "-c", "from importlinter.cli import lint_imports_command; lint_imports_command()"]
    return subprocess.run(
        [*cmd, "--no-cache", "--no-logo", str(PYPROJECT)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.fixture(scope="module")
def tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_tree(tmp_path_factory.mktemp("installed"))


def test_the_copy_is_the_installed_layout(tree: Path):
    files = installed_files()
    pkg = tree / "towerbench"
    for rel in ("world.py", "planners/common/tree.py", "envs/registration.py", "conf/__init__.py"):
        assert (pkg / rel).is_file(), rel
    assert len(list(tree.rglob("*.py"))) == len(files)
    # every source package is listed in [tool.setuptools] packages, so none is invisible to the contracts
    sources = {p.parent for root in ("towerbench", "planners", "envs") for p in (REPO / root).rglob("__init__.py")}
    assert sources <= {src.parent for src in files.values()}


def test_the_architecture_contracts_hold(tree: Path):
    proc = lint(tree)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 broken" in proc.stdout


def test_a_lazy_back_edge_breaks_the_contracts(tree: Path, tmp_path: Path):
    bad = tmp_path / "bad"
    shutil.copytree(tree, bad)
    world = bad / "towerbench" / "world.py"
    with world.open("a", encoding="utf-8") as f:  # function-level imports: never run by `import`, still edges
        f.write("\n\ndef _back_edge():\n    import towerbench.experiment\n")
    line = len(world.read_text(encoding="utf-8").splitlines())
    with (bad / "towerbench" / "planners" / "common" / "paths.py").open("a", encoding="utf-8") as f:
        f.write("\n\ndef _via_execution():\n    from towerbench import execution\n")
    proc = lint(bad)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    out = proc.stdout
    assert f"towerbench.world -> towerbench.experiment (l.{line})" in out, out
    assert "towerbench.planners is not allowed to import pybullet" in out, out  # indirectly, through execution
    assert "towerbench.planners is not allowed to import towerbench.world" in out, out
    assert "2 broken" in out, out  # the layers contract and the planners contract, nothing else


_IMPORT_PLANNERS = """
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
for module in {modules!r}:
    importlib.import_module(module)
print(json.dumps({{f: chains.get(f, []) for f in FORBIDDEN if f in sys.modules}}))
"""


def test_importing_the_planners_loads_neither_pybullet_nor_the_world_nor_the_experiment():
    # The runtime twin of contract "planners": also catches imports grimp cannot see (importlib, __import__).
    # One interpreter for all of them: what the union loads bounds what each one loads.
    modules = sorted(
        str(rel.with_suffix("")).replace(os.sep, ".").removesuffix(".__init__")
        for rel in installed_files()
        if rel.parts[:2] == ("towerbench", "planners")
    )
    assert "towerbench.planners.bbirrt" in modules and "towerbench.planners.common" in modules
    script = _IMPORT_PLANNERS.format(forbidden=PLANNER_FORBIDDEN, modules=modules)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    loaded = json.loads(proc.stdout.strip().splitlines()[-1])
    assert not loaded, "importing the planners loads (import chain): " + json.dumps(loaded, indent=1)


def test_no_module_over_the_size_limit():
    sizes = {src: len(src.read_text(encoding="utf-8").splitlines()) for src in installed_files().values()}
    assert max(sizes.values()) > 100  # the files were read
    offenders = [f"{src.relative_to(REPO)} ({n} lines)" for src, n in sorted(sizes.items()) if n > MAX_LINES]
    assert not offenders, f"modules over {MAX_LINES} lines: " + ", ".join(offenders)
