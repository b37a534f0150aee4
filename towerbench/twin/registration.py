"""Registration of a scan of the physical tower to the digital twin (the paper's §3.1, "PL-ICP").

Pipeline:

1. **Model cloud.** The digital-twin (nominal) primitives are sampled on their surfaces at ``spacing``
   (3 mm), with their exact outward face normals, cropped to the scanned volume.
2. **Coarse initial transform.** small_gicp's GICP on 5 mm voxel-downsampled clouds, from the transform
   the robot believes (identity). Without small_gicp, the fine stage below is run with wide gates.
3. **Fine point-to-plane ICP** (own Gauss–Newton, the paper's objective). Each iteration takes, for every
   scan point ``P_i`` moved by the current ``(R, t)``, its nearest model point ``P_ji`` (scipy cKDTree);
   correspondences farther than ``max(k_mad · 1.4826 · MAD, min_gate)`` of the point-to-plane residuals,
   or beyond the iteration's distance gate, are removed ("points with large registration errors are
   removed"); then ``J = Σ (n_iᵀ(R P_i + t − P_ji))²`` is minimised by one linearised Gauss–Newton step,
   repeated to convergence.
4. **Per-owner refinement** (optional): with the global transform fixed, each member or plate with enough
   points gets its own small rigid correction (MAP: the same point-to-plane residuals plus a Gaussian
   prior of the fabrication tolerances), so the twin takes on the as-built member positions.

Normals and correspondences used for the RMSE: ``n_i`` is the exact unit normal of the model face that
holds ``P_ji`` (the paper attaches ``n_i`` to the physical cloud; at convergence the two coincide up to
the scan's normal-estimation noise, which the exact model normal avoids). The RMSE is
``sqrt(1/N Σ (n_iᵀ(R P_i + t − P_ji))²)`` over the N correspondences kept by the rejection rule. "Before"
is evaluated at the initial (believed, identity) transform over every correspondence inside a fixed
50 mm gate (no MAD rule: it would hide the misalignment); "after" at the final transform with the final
iteration's kept set (5 mm gate and the 3-sigma MAD rule, which also removes the simulated outliers).

The model cloud (step 1) is :mod:`towerbench.twin.model_cloud`, the ICP (steps 2 and 3)
:mod:`towerbench.twin.icp`; this module holds the refinement (step 4) and the whole pipeline.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from towerbench.tower.primitives import Primitive
from towerbench.twin.icp import (
    IcpParams,
    VisibleModel,
    coarse_align,
    find_correspondences,
    point_to_plane_icp,
    pose_error,
    voxel_downsample,
)
from towerbench.twin.model_cloud import MODEL_SPACING, ModelCloud, corrected_model, sample_model, surface_distance
from towerbench.types import FloatArray

log = logging.getLogger(__name__)

#: Distance gate (m) of the correspondences behind the "before" RMSE (no MAD rule there).
BEFORE_GATE = 0.05


# ---------------------------------------------------------------------- per-owner refinement
@dataclass(frozen=True)
class RefineParams:
    """Settings of the per-owner refinement (MAP with a fabrication-tolerance prior).

    Attributes:
        min_points: Owners with fewer kept correspondences keep the global transform.
        sigma_noise: Sensor noise along the normal (m) weighting the data term.
        prior_t: Prior standard deviation of an owner's translation (m).
        prior_r: Prior standard deviation of an owner's rotation (rad).
        iterations: Re-correspondence iterations.
        skip_kinds: Owner kinds that are not refined (bolts: too few points, fixed by their holes).
    """

    min_points: int = 300
    sigma_noise: float = 0.001
    prior_t: float = 0.003
    prior_r: float = math.radians(0.3)
    iterations: int = 8
    skip_kinds: tuple[str, ...] = ("bolt_head", "bolt_shank", "nut")


def refine_owners(
    points: FloatArray,
    model: ModelCloud,
    kinds: dict[str, str],
    icp: IcpParams,
    params: RefineParams | None = None,
    origins: FloatArray | None = None,
) -> dict[str, FloatArray]:
    """Per-owner rigid corrections ``D_m`` (model → as-built) for globally registered scan ``points``.

    Each refined owner's corrected model is ``D_m`` applied to its nominal primitives.
    """
    params = params or RefineParams()
    vis = None if origins is None else VisibleModel(model, origins)
    corr = find_correspondences(np.eye(4), points, model, icp.gates[-1], icp.k_mad, icp.min_gate, vis)
    seen = model.owner[corr.dst_index]
    names, counts = np.unique(seen, return_counts=True)
    prior = np.r_[np.full(3, 1.0 / params.prior_r**2), np.full(3, 1.0 / params.prior_t**2)] * params.sigma_noise**2
    out: dict[str, FloatArray] = {}
    for name, cnt in zip(names, counts, strict=True):
        if cnt < params.min_points or kinds.get(name) in params.skip_kinds:
            continue
        sub = model.subset(model.owner == name)
        sel = corr.src_index[seen == name]
        src = points[sel]
        sub_vis = None if origins is None else VisibleModel(sub, origins[sel])
        center = sub.points.mean(axis=0)
        e = np.eye(4)  # E = inv(D): moves the scan points onto the nominal owner
        for _ in range(params.iterations):
            c = find_correspondences(e, src, sub, icp.gates[-1], icp.k_mad, icp.min_gate, sub_vis)
            if len(c.src_index) < 6:
                break
            moved = src[c.src_index] @ e[:3, :3].T + e[:3, 3]
            # the prior acts on the total correction: linearise about the current one
            cur = np.r_[Rotation.from_matrix(e[:3, :3]).as_rotvec(), e[:3, 3] - (center - e[:3, :3] @ center)]
            step = _prior_step(moved, sub.points[c.dst_index], sub.normals[c.dst_index], center, prior, cur)
            e = step @ e
        out[str(name)] = np.linalg.inv(e)
    return out


def _prior_step(
    src: FloatArray, dst: FloatArray, normals: FloatArray, center: FloatArray, prior: FloatArray, cur: FloatArray
) -> FloatArray:
    pc = src - center
    a = np.column_stack([np.cross(pc, normals), normals])
    b = -np.einsum("ij,ij->i", normals, src - dst)
    h = a.T @ a + np.diag(prior)
    x = np.linalg.solve(h, a.T @ b - prior * cur)
    out = np.eye(4)
    out[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
    out[:3, 3] = center - out[:3, :3] @ center + x[3:]
    return out


# ---------------------------------------------------------------------- the whole thing
@dataclass
class RegistrationResult:
    """Outcome of :func:`register_scan` (all lengths in metres).

    Attributes:
        transform: 4×4 scan (believed frame) → model (world) transform; the corrected base pose is
            ``transform @ believed_base``.
        coarse: The coarse initial transform.
        coarse_method: Which coarse method ran.
        rmse_before: §3.1 RMSE at the initial transform (identity).
        rmse_after: §3.1 RMSE after the global PL-ICP, over its kept correspondences.
        rmse_refined: §3.1 RMSE after per-owner refinement (NaN if not run).
        n_before: Correspondences behind ``rmse_before``.
        n_after: Correspondences behind ``rmse_after``.
        iterations: Fine ICP iterations.
        owner_corrections: Owner id → 4×4 world-frame correction of its nominal primitives.
        kept: Indices of the scan points kept at the end.
        time_s: Wall time of coarse + fine (+ refinement).
    """

    transform: FloatArray
    coarse: FloatArray
    coarse_method: str
    rmse_before: float
    rmse_after: float
    rmse_refined: float
    n_before: int
    n_after: int
    iterations: int
    owner_corrections: dict[str, FloatArray]
    kept: np.ndarray
    time_s: float


def scan_crop(points: FloatArray, margin: float = 0.06) -> tuple[FloatArray, FloatArray]:
    """AABB of the scan (robust to far outliers: 0.5/99.5 percentiles) padded by ``margin``."""
    lo = np.percentile(points, 0.5, axis=0) - margin
    hi = np.percentile(points, 99.5, axis=0) + margin
    return lo, hi


def register_scan(
    points: FloatArray,
    primitives: Sequence[Primitive],
    init: FloatArray | None = None,
    params: IcpParams | None = None,
    refine: bool = True,
    refine_params: RefineParams | None = None,
    spacing: float = MODEL_SPACING,
    coarse: str | None = "pl-icp",
    origins: FloatArray | None = None,
) -> RegistrationResult:
    """Register a scan (in the robot's believed frame) to the digital twin's primitives.

    Args:
        points: Scan points ``(n, 3)``.
        primitives: Digital-twin primitives (nominal, world frame).
        init: Initial transform (default identity: what the robot believes).
        params: Fine ICP settings.
        refine: Also estimate per-owner corrections (as-built member positions).
        refine_params: Settings of the refinement.
        spacing: Model sampling step (m).
        coarse: Coarse method (see :func:`coarse_align`), or None to start the fine stage at ``init``.
        origins: Sensor position of each scan point (believed frame); enables the visibility rule.
    """
    params = params or IcpParams()
    t0 = time.perf_counter()
    model = sample_model(primitives, spacing, crop=scan_crop(points))
    init = np.eye(4) if init is None else np.asarray(init, float)
    vis = None if origins is None else VisibleModel(model, origins, init)
    before = find_correspondences(init, points, model, BEFORE_GATE, None, params.min_gate, vis)
    rmse_before = float(np.sqrt(np.mean(before.residuals**2)))
    coarse_t = init if coarse is None else coarse_align(points, model, init, origins, coarse)
    keep = voxel_downsample(points, params.voxel)
    t, _, iters = point_to_plane_icp(points[keep], model, coarse_t, params, None if origins is None else origins[keep])
    corr = find_correspondences(t, points, model, params.gates[-1], params.k_mad, params.min_gate, vis)
    rmse_after = float(np.sqrt(np.mean(corr.residuals**2)))
    corrections: dict[str, FloatArray] = {}
    rmse_refined = math.nan
    kept = corr.src_index
    if refine:
        moved = points @ t[:3, :3].T + t[:3, 3]
        moved_o = None if origins is None else origins @ t[:3, :3].T + t[:3, 3]
        kinds = {p.member: p.kind for p in primitives}
        corrections = refine_owners(moved, model, kinds, params, refine_params, moved_o)
        rmse_refined, kept = _refined_rmse(moved, model, corrections, params, moved_o)
    log.info(
        "registration: RMSE %.2f mm -> %.3f mm (refined %.3f mm), %d iterations, %s",
        rmse_before * 1e3,
        rmse_after * 1e3,
        rmse_refined * 1e3,
        iters,
        coarse,
    )
    return RegistrationResult(
        t,
        coarse_t,
        str(coarse),
        rmse_before,
        rmse_after,
        rmse_refined,
        len(before.residuals),
        len(corr.residuals),
        iters,
        corrections,
        kept,
        time.perf_counter() - t0,
    )


def _refined_rmse(
    moved: FloatArray,
    model: ModelCloud,
    corrections: dict[str, FloatArray],
    params: IcpParams,
    origins: FloatArray | None,
) -> tuple[float, np.ndarray]:
    cm = corrected_model(model, corrections)
    vis = None if origins is None else VisibleModel(cm, origins)
    c = find_correspondences(np.eye(4), moved, cm, params.gates[-1], params.k_mad, params.min_gate, vis)
    return float(np.sqrt(np.mean(c.residuals**2))), c.src_index


def evaluate_against_truth(
    result: RegistrationResult,
    clean_points: FloatArray,
    true_offset: FloatArray,
    nominal: Sequence[Primitive],
    as_built: Sequence[Primitive],
    corrected: Sequence[Primitive] | None = None,
    at: FloatArray | None = None,
) -> dict[str, float]:
    """Errors of a registration against the simulation's ground truth.

    Returns (metres / radians):
        ``t_err``, ``r_err``: pose error of the registered transform vs the true offset (translation of the
        point ``at``, e.g. the shoulder);
        ``clean_rmse_rigid``: RMS distance of the noise-free scan points (kept set), registered rigidly, to
        the nominal model surfaces (fabrication deviations remain in it);
        ``clean_rmse_refined``: the same to the corrected (per-owner refined) model;
        ``clean_rmse_truth``: the same points with the *true* offset to the true as-built surfaces
        (the floor of the evaluation itself: rendering/tessellation, ~0).
    """
    t = result.transform
    k = result.kept
    t_err, r_err = pose_error(t, true_offset, at)
    cp = clean_points[k] @ t[:3, :3].T + t[:3, 3]
    out = {"t_err": t_err, "r_err": r_err}
    out["clean_rmse_rigid"] = float(np.sqrt(np.mean(surface_distance(nominal, cp) ** 2)))
    if corrected is not None:
        out["clean_rmse_refined"] = float(np.sqrt(np.mean(surface_distance(corrected, cp) ** 2)))
    true_p = clean_points[k] @ true_offset[:3, :3].T + true_offset[:3, 3]
    out["clean_rmse_truth"] = float(np.sqrt(np.mean(surface_distance(as_built, true_p) ** 2)))
    return out
