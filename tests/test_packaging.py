"""The distributions: ``python -m build`` gives a wheel and an sdist, and the wheel runs outside the checkout.

The wheel is installed with ``pip install --no-deps --target`` into a temporary directory that goes first on
``PYTHONPATH`` (its dependencies come from this environment), and every check runs from a directory outside
the checkout, so the configs, query sets, page assets and entry points must come from the wheel itself.
"""

from __future__ import annotations

import email
import json
import os
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]

#: Run with the wheel's directory on PYTHONPATH: where everything resolves from, and a composed config.
PROBE = """
import importlib.metadata as md, json, sys
from pathlib import Path
import towerbench
from hydra import compose, initialize_config_module
from towerbench.experiment import app
from towerbench.report import site
from towerbench.experiment.config import register_configs, validate
from towerbench.queries.model import load_queries

register_configs()
with initialize_config_module(app.CONFIG_MODULE, version_base=app.VERSION_BASE):
    spec = validate(compose(app.CONFIG_NAME, overrides=["planner=bbirrt", "region=2"]))
dist = md.distribution("towerbench")
eps = sorted(e.name for e in md.entry_points(group="towerbench.planners"))
print(json.dumps({
    "file": towerbench.__file__,
    "dist": str(dist.locate_file("")),
    "queries": len(load_queries(2)),
    "planner": spec.planner,
    "region": spec.region,
    "site_js": len(site.asset_text("site.js")),
    "entry_points": eps,
}))
"""


def _run(args: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: int = 600) -> str:
    r = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{args[:4]} failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r.stdout


@pytest.fixture(scope="module")
def dists(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """``(wheel, sdist)`` built from the checkout."""
    out = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "build", "--outdir", str(out), str(REPO)], cwd=out)
    wheels, sdists = sorted(out.glob("*.whl")), sorted(out.glob("*.tar.gz"))
    assert len(wheels) == 1 and len(sdists) == 1, sorted(p.name for p in out.iterdir())
    return wheels[0], sdists[0]


def test_sdist_has_license_and_citation(dists: tuple[Path, Path]) -> None:
    _, sdist = dists
    with tarfile.open(sdist) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    assert {"LICENSE", "CITATION.cff", "pyproject.toml", "README.md"} <= names
    assert "towerbench/report/site_assets/site.js" in names


def test_wheel_metadata(dists: tuple[Path, Path]) -> None:
    wheel, _ = dists
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        meta_name = next(n for n in names if n.endswith(".dist-info/METADATA"))
        meta = email.message_from_bytes(zf.read(meta_name))
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert {"towerbench/report/site_assets/site.js", "towerbench/report/site_assets/site.css"} <= names
    assert "towerbench/conf/run.yaml" in names and "towerbench/assets/queries/region2.json" in names
    assert meta["License-Expression"] == "MIT"
    assert meta["Author"] and meta["Keywords"] and "benchmark" in meta["Keywords"]
    assert "Intended Audience :: Science/Research" in meta.get_all("Classifier")
    assert any(u.startswith("Paper, https://doi.org/10.3390/act15060285") for u in meta.get_all("Project-URL"))


def test_wheel_installs_and_runs_outside_the_checkout(dists: tuple[Path, Path], tmp_path: Path) -> None:
    wheel, _ = dists
    target = tmp_path / "site"
    _run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(wheel)], tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PYTHONPATH"] = str(target)
    probe = json.loads(_run([sys.executable, "-c", PROBE], elsewhere, env).strip().splitlines()[-1])
    assert Path(probe["file"]).resolve().is_relative_to(target.resolve()), probe
    assert Path(probe["dist"]).resolve() == target.resolve(), probe  # entry points from the wheel's dist-info
    from towerbench.queries.model import load_queries

    assert (probe["queries"], probe["planner"], probe["region"]) == (len(load_queries(2)), "bbirrt", 2)
    assert probe["site_js"] > 1000 and "bbirrt" in probe["entry_points"]
    out = tmp_path / "out"
    args = ["planner=bbirrt", "region=2", "queries=[0]", "runs=1", "time_limit=2", "record=false", "progress=false"]
    _run([sys.executable, "-m", "towerbench.cli", "run", *args, f"hydra.run.dir={out}"], elsewhere, env)
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines() if line.strip()]
    assert [(r["planner"], r["region"], r["query"]) for r in records] == [("bbirrt", 2, 0)]
    assert records[0]["executable"], records[0]["status"]
    assert sorted(p.name for p in elsewhere.iterdir()) == []  # nothing written into the working directory
