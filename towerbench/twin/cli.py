"""``towerbench register`` and ``towerbench execute``: the digital-twin workflow of the paper's §3.1 / §4.2.

``towerbench register region=1 [seed=0] [views=8] [out=DIR]`` draws an as-built scene (fabrication
tolerances, unknown robot pose), scans it from the end effector, registers the scan to the digital twin and
reports the §3.1 RMSE before and after. With ``out`` it writes ``registration.json`` (transform, corrected
mount and base poses, per-owner corrections, RMSEs, ground-truth errors) and a ``scene.json`` export of the
corrected twin (``tower.urdf`` with the refined as-built member positions, ``robot.urdf``, the robot at the
corrected mount pose) that :func:`towerbench.export.load_scene` loads. Planning on the corrected twin is
``World(region, mount_pose=corrected_mount, tower_urdf=DIR/tower.urdf)`` (or ``load_scene``).

``towerbench execute region=1 query=test_b planner=bbirrt [time=10] [seed=0]`` plans the named query (or a
query index of the region's frozen set) and executes the path in simulation.
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from towerbench.tower import write_tower_urdf
from towerbench.tower.primitives import Primitive
from towerbench.twin import registration as rg
from towerbench.twin.as_built import AsBuilt, Tolerances, make_as_built, transform_primitive
from towerbench.twin.scan import Camera, Scan, TowerScanner, default_viewpoints
from towerbench.types import FloatArray
from towerbench.world import World


@dataclass
class RegistrationReport:
    """Everything one simulated registration produced."""

    region: int
    as_built: AsBuilt
    scan: Scan
    result: rg.RegistrationResult
    corrected_mount: FloatArray
    corrected_base: FloatArray
    corrected_primitives: list[Primitive]
    truth: dict[str, float]
    noise_floor: float

    def summary(self) -> dict[str, Any]:
        """JSON-ready numbers (mm and degrees for readability, as named)."""
        r = self.result
        return {
            "region": self.region,
            "points": int(len(self.scan.points)),
            "coarse_method": r.coarse_method,
            "rmse_before_mm": r.rmse_before * 1e3,
            "rmse_after_mm": r.rmse_after * 1e3,
            "rmse_refined_mm": r.rmse_refined * 1e3,
            "noise_floor_mm": self.noise_floor * 1e3,
            "n_before": r.n_before,
            "n_after": r.n_after,
            "translation_error_mm": self.truth["t_err"] * 1e3,
            "rotation_error_deg": math.degrees(self.truth["r_err"]),
            "clean_rmse_rigid_mm": self.truth["clean_rmse_rigid"] * 1e3,
            "clean_rmse_refined_mm": self.truth.get("clean_rmse_refined", math.nan) * 1e3,
            "clean_rmse_truth_mm": self.truth["clean_rmse_truth"] * 1e3,
            "time_s": r.time_s,
        }


def simulate_registration(
    region: int | str,
    seed: int = 0,
    views: int = 8,
    tol: Tolerances | None = None,
    camera: Camera | None = None,
    refine: bool = True,
    world: World | None = None,
) -> RegistrationReport:
    """As-built scene → scan → registration → corrected twin, with ground-truth errors.

    Args:
        region: Region id.
        seed: Seed of the as-built draw and the sensor noise.
        views: Number of scan viewpoints.
        tol: As-built tolerances.
        camera: Sensor model.
        refine: Run the per-owner refinement.
        world: Reuse this nominal world.
    """
    own = world is None
    world = world or World(region)
    try:
        rng = np.random.default_rng(seed)
        shoulder = np.asarray(world.region.shoulder, float)
        ab = make_as_built(world.primitives, world.mount_pose, rng, tol, pivot=shoulder)
        vp = default_viewpoints(world.base_pose, world.mount_pose, views)
        with TowerScanner(ab.primitives, camera) as scanner:
            scan = scanner.scan(vp, ab.offset @ world.base_pose, world.base_pose, rng)
        res = rg.register_scan(scan.points, world.primitives, refine=refine, origins=scan.origins)
        corrected = [transform_primitive(p, res.owner_corrections.get(p.member, np.eye(4))) for p in world.primitives]
        truth = rg.evaluate_against_truth(
            res, scan.clean, ab.offset, world.primitives, ab.primitives, corrected if refine else None, at=shoulder
        )
        # what 1 sensor sigma along the ray contributes along the normal, over the kept points
        ray = scan.points - scan.origins
        ray /= np.linalg.norm(ray, axis=1, keepdims=True)
        model = rg.sample_model(world.primitives, crop=rg.scan_crop(scan.points))
        moved = scan.points[res.kept] @ res.transform[:3, :3].T + res.transform[:3, 3]
        _, j = model.tree.query(moved)
        cos = np.einsum("ij,ij->i", ray[res.kept] @ res.transform[:3, :3].T, model.normals[j])
        sigma = (camera or Camera()).sigma
        floor = float(sigma * np.sqrt(np.mean(cos**2)))
        return RegistrationReport(
            int(world.region.id),
            ab,
            scan,
            res,
            res.transform @ world.mount_pose,
            res.transform @ world.base_pose,
            corrected,
            truth,
            floor,
        )
    finally:
        if own:
            world.close()


def write_corrected_scene(report: RegistrationReport, out: str | Path) -> Path:
    """Write ``registration.json`` and a loadable corrected ``scene.json`` (+ URDFs) into ``out``."""
    from towerbench.export import scene_dict
    from towerbench.queries.model import load_queries

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_tower_urdf(out / "tower.urdf", report.corrected_primitives)
    with World(report.region, mount_pose=report.corrected_mount, tower_urdf=out / "tower.urdf") as world:
        shutil.copyfile(world.spec.robot_urdf, out / "robot.urdf")
        try:
            queries = load_queries(world.region.id)
        except Exception:  # noqa: BLE001 - the frozen set may not exist yet; the scene is still useful
            queries = []
        doc = scene_dict(world, queries)
    doc["registration"] = "registration.json"
    (out / "scene.json").write_text(json.dumps(doc, indent=1) + "\n")
    reg = {
        "format": "towerbench-registration/1",
        "transform": report.result.transform.tolist(),
        "corrected_mount_pose": report.corrected_mount.tolist(),
        "corrected_base_pose": report.corrected_base.tolist(),
        "owner_corrections": {k: v.tolist() for k, v in report.result.owner_corrections.items()},
        "summary": report.summary(),
        "true_offset": report.as_built.offset.tolist(),
    }
    (out / "registration.json").write_text(json.dumps(reg, indent=1) + "\n")
    return out / "scene.json"


def register_main(argv: Sequence[str]) -> int:
    """``towerbench register region=N [seed=S] [views=K] [refine=true] [out=DIR]``."""
    from towerbench.args import parse_overrides

    o = parse_overrides(argv, {"region": 1, "seed": 0, "views": 8, "refine": True, "out": None})
    rep = simulate_registration(int(o["region"]), int(o["seed"]), int(o["views"]), refine=bool(o["refine"]))
    s = rep.summary()
    print(
        f"region {s['region']}: {s['points']} scan points; RMSE before {s['rmse_before_mm']:.2f} mm, "
        f"after PL-ICP {s['rmse_after_mm']:.3f} mm, after per-member refinement {s['rmse_refined_mm']:.3f} mm "
        f"(sensor-noise floor {s['noise_floor_mm']:.3f} mm)"
    )
    print(
        f"  vs ground truth: pose error {s['translation_error_mm']:.2f} mm at the shoulder, "
        f"{s['rotation_error_deg']:.3f} deg; noise-free RMSE rigid {s['clean_rmse_rigid_mm']:.3f} mm, "
        f"refined {s['clean_rmse_refined_mm']:.3f} mm (evaluation floor {s['clean_rmse_truth_mm']:.3f} mm); "
        f"{s['time_s']:.1f} s"
    )
    if o["out"]:
        path = write_corrected_scene(rep, o["out"])
        print(f"wrote {path} and {path.parent / 'registration.json'}")
    return 0


def execute_main(argv: Sequence[str]) -> int:
    """``towerbench execute region=1 query=test_b planner=bbirrt [time=10] [seed=0] [space=task]``.

    The plan is one :func:`~towerbench.experiment.trial.run_trials` trial, run 0 of the query numbered as
    ``towerbench run`` numbers it (a named query by its place in the named file, else the index), so it is
    seeded as that run's trial 0 with the same ``seed`` and region.
    """
    from towerbench.args import parse_overrides
    from towerbench.errors import ConfigError
    from towerbench.execution import execute_path
    from towerbench.experiment.trial import fixed, run_trials
    from towerbench.planner import Budget, make_planner
    from towerbench.problem import make_problem
    from towerbench.queries.named import get_named_query, load_named_queries

    o = parse_overrides(
        argv, {"region": 1, "query": "test_b", "planner": "bbirrt", "time": 10.0, "seed": 0, "space": "task"}
    )
    query = o["query"]
    q = get_named_query(query) if isinstance(query, str) else int(query)
    index = list(load_named_queries()).index(query) if isinstance(query, str) else int(query)
    name = str(o["planner"])
    with World(int(o["region"])) as world:
        problem = make_problem(world.region.id, q, str(o["space"]), world=world)
        (trial,) = run_trials(
            {name: lambda: make_planner(name)},
            {index: fixed(problem)},
            1,
            budget=Budget(time_limit=float(o["time"])),
            seed=int(o["seed"]),
            region=int(world.region.id),
        )
        out, res = trial.outcome, trial.outcome.result
        if not out.success or res is None:
            crash = f" ({out.error})" if out.error else ""
            raise ConfigError(f"planning failed: {out.status} after {out.time_s:.2f} s{crash}")
        joints = problem.path_joints(res.path)
        ex = execute_path(world, joints)
    print(
        f"planned in {res.time_s:.2f} s, {len(res.path)} waypoints, {len(joints)} dense configurations; "
        f"execution: {ex.reason} (duration {ex.duration:.2f} s, max tracking error {ex.max_tracking_error:.4f} rad, "
        f"min manipulability {ex.min_manipulability:.4g} = {ex.min_manipulability / rg_cmax():.2f} C_MAX, "
        f"final error {ex.final_error:.2e} rad)"
    )
    if ex.contact:
        print(f"  first contact: {ex.contact[0]} with {ex.contact[1]} at t = {ex.fail_time:.2f} s")
    return 0 if ex.success else 1


def rg_cmax() -> float:
    """``C_MAX`` (kept here so the CLI module imports the robot lazily)."""
    from towerbench.robot import C_MAX

    return float(C_MAX)
