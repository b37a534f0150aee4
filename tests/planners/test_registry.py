"""Tests of the entry-point planner registry, including a real throw-away plugin distribution."""

from __future__ import annotations

import importlib
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from towerbench.planners.ompl_planners import OMPL_PLANNERS

from towerbench.errors import ConfigError, PlannerLoadError, UnknownPlannerError
from towerbench.planner import (
    Budget,
    Planner,
    Status,
    available_planners,
    get_planner_class,
    make_planner,
    planner_distribution,
)
from towerbench.testing import ToyProblem

OWN = ["bbirrt", "bas_rrt_star_connect", "rrt_star_connect", "informed_rrt_star", "a_star"]

_DUMMY_INIT = '''
"""A throw-away towerbench plugin: the straight line when it is valid."""
import numpy as np
from towerbench.planner import Planner, PlanResult, Status


class Straight(Planner):
    name = "dummy_straight"
    defaults = {"label": "straight"}

    def _solve(self, problem, deadline, rng, progress):
        if problem.is_motion_valid(problem.start, problem.goal):
            path = np.stack([problem.start, problem.goal])
            return PlanResult(False, Status.EXACT, path=path, cost=problem.distance(*path), iterations=1)
        return PlanResult(False, Status.TIMEOUT, iterations=1)
'''

_DUMMY_PYPROJECT = """
[build-system]
requires = ["setuptools>=68"]
build-backend = "setuptools.build_meta"

[project]
name = "tb-dummy-plugin"
version = "0.0.1"

[project.entry-points."towerbench.planners"]
dummy_straight = "tb_dummy_plugin:Straight"
broken_plugin = "tb_dummy_plugin_missing:X"

[tool.setuptools]
packages = ["tb_dummy_plugin"]
"""


@pytest.fixture(scope="module")
def dummy_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """pip-installs the dummy distribution into a private target dir (real wheel build + metadata).

    ``--target`` instead of the shared venv: other contributors run tests against the same venv in
    parallel, and a registered ``broken_plugin`` there would leak into their runs. Discovery is still
    importlib.metadata's own, through the ``.dist-info`` pip writes.
    """
    src = tmp_path_factory.mktemp("tb_dummy_src")
    (src / "tb_dummy_plugin").mkdir()
    (src / "tb_dummy_plugin" / "__init__.py").write_text(textwrap.dedent(_DUMMY_INIT))
    (src / "pyproject.toml").write_text(_DUMMY_PYPROJECT)
    site = tmp_path_factory.mktemp("tb_dummy_site")
    cmd = [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation"]
    subprocess.run([*cmd, "--target", str(site), str(src)], check=True, capture_output=True, timeout=120)
    assert list(site.glob("tb_dummy_plugin-0.0.1.dist-info/entry_points.txt"))
    return site


@pytest.fixture
def dummy_installed(dummy_site: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.syspath_prepend(str(dummy_site))
    importlib.invalidate_caches()
    yield dummy_site
    sys.modules.pop("tb_dummy_plugin", None)
    monkeypatch.undo()
    importlib.invalidate_caches()


def test_all_own_and_ompl_names_are_registered() -> None:
    names = available_planners()
    assert names == sorted(names)
    assert set(OWN) <= set(names)
    assert {n for n in names if n.startswith("ompl_")} == set(OMPL_PLANNERS)
    assert len(OMPL_PLANNERS) == 14
    assert planner_distribution("ompl_rrt_connect")[0] == "towerbench"


@pytest.mark.parametrize("name", sorted(OMPL_PLANNERS))
def test_ompl_plugins_load_to_planner_subclasses(name: str) -> None:
    cls = get_planner_class(name)
    assert isinstance(cls, type) and issubclass(cls, Planner)
    assert cls is OMPL_PLANNERS[name] and cls.name == name
    assert isinstance(make_planner(name), cls)


@pytest.mark.parametrize("name", OWN)
def test_own_planners_registered_and_load_if_importable(name: str) -> None:
    # written in parallel: registration is asserted always, the class whenever the module imports
    assert name in available_planners()
    try:
        cls = get_planner_class(name)
    except PlannerLoadError as err:
        assert name in str(err)
        return
    assert issubclass(cls, Planner)


def test_unknown_name_suggests_close_matches() -> None:
    with pytest.raises(UnknownPlannerError) as info:
        get_planner_class("ompl_rrtconnect")
    assert "ompl_rrt_connect" in str(info.value)
    assert "did you mean" in str(info.value)
    assert isinstance(info.value, KeyError)
    with pytest.raises(UnknownPlannerError, match="available: .*ompl_prm"):
        make_planner("zzzz")


def test_dummy_plugin_through_real_entry_points(dummy_installed: Path) -> None:
    names = available_planners()
    assert "dummy_straight" in names and "broken_plugin" in names
    dist = planner_distribution("dummy_straight")
    assert dist is not None and dist[0].replace("_", "-") == "tb-dummy-plugin" and dist[1] == "0.0.1"

    planner = make_planner("dummy_straight", label="x")
    # a plugin without params_spec: its spec is inferred from its defaults (a str here)
    with pytest.raises(ConfigError, match=r"planner dummy_straight: parameter label=3 has type int"):
        make_planner("dummy_straight", label=3)
    empty = ToyProblem(3)
    result = planner.solve(empty, Budget(time_limit=1.0), np.random.default_rng(0))
    assert result.success and result.status is Status.EXACT
    np.testing.assert_array_equal(result.path, np.stack([empty.start, empty.goal]))
    assert result.cost == pytest.approx(np.sqrt(3) * 0.8)
    blocked = planner.solve(ToyProblem.wall(3), Budget(time_limit=1.0), 0)
    assert not blocked.success and blocked.status is Status.TIMEOUT

    with pytest.raises(PlannerLoadError, match="broken_plugin.*tb_dummy_plugin_missing"):
        get_planner_class("broken_plugin")
    # the broken plugin takes nothing else down
    for name in OMPL_PLANNERS:
        assert issubclass(get_planner_class(name), Planner)
    assert get_planner_class("dummy_straight").__module__ == "tb_dummy_plugin"


def test_dummy_plugin_gone_after_teardown() -> None:
    # runs after the fixture above was torn down (module order): nothing leaked into the registry
    assert "dummy_straight" not in available_planners()
    with pytest.raises(UnknownPlannerError):
        get_planner_class("broken_plugin")
