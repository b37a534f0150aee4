"""Point-to-plane ICP (the paper's §3.1 objective, own Gauss–Newton) and its metrics.

The fine and coarse alignment stages of :mod:`towerbench.twin.registration`: correspondences gated by
distance and by the MAD of the point-to-plane residuals, optionally restricted to the model faces each
view can see (:class:`VisibleModel`), and one linearised Gauss–Newton step per iteration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from towerbench.twin.model_cloud import ModelCloud
from towerbench.types import FloatArray


# ---------------------------------------------------------------------- metrics
def point_to_plane_residuals(
    transform: FloatArray, src: FloatArray, dst: FloatArray, normals: FloatArray
) -> FloatArray:
    """``n_iᵀ(R P_i + t − P_ji)`` for corresponding rows."""
    moved = src @ transform[:3, :3].T + transform[:3, 3]
    return np.einsum("ij,ij->i", normals, moved - dst)


def point_to_plane_rmse(transform: FloatArray, src: FloatArray, dst: FloatArray, normals: FloatArray) -> float:
    """The paper's §3.1 RMSE: ``sqrt(1/N Σ (n_iᵀ(R P_i + t − P_ji))²)`` over the given correspondences."""
    r = point_to_plane_residuals(transform, src, dst, normals)
    return float(np.sqrt(np.mean(r * r))) if len(r) else math.nan


def pose_error(estimate: FloatArray, truth: FloatArray, at: FloatArray | None = None) -> tuple[float, float]:
    """(translation error (m) of point ``at`` (default the origin), rotation error (rad)) vs ``truth``."""
    d = np.linalg.inv(truth) @ estimate
    ang = float(np.linalg.norm(Rotation.from_matrix(d[:3, :3]).as_rotvec()))
    p = np.zeros(3) if at is None else np.asarray(at, float)
    diff = (estimate[:3, :3] - truth[:3, :3]) @ p + estimate[:3, 3] - truth[:3, 3]
    return float(np.linalg.norm(diff)), ang


# ---------------------------------------------------------------------- ICP
@dataclass(frozen=True)
class IcpParams:
    """Settings of the fine point-to-plane ICP.

    Attributes:
        gates: Distance gates (m) of the successive stages; the last is used until convergence.
        k_mad: Residuals beyond ``k_mad`` robust sigmas (1.4826 · MAD) are rejected.
        mad_below: The MAD rule applies only in stages whose gate is at most this (m): early, wide stages
            keep the large residuals that pull the scan into place (bolt heads, member edges).
        min_gate: The MAD gate never drops below this (m), so a clean scan keeps its noise tail.
        max_iterations: Iterations per stage.
        tol: Convergence when a step moves no scan point more than this (m).
        voxel: The scan is voxel-downsampled to this size (m) for the iterations (one point per voxel);
            the reported RMSE uses every scan point.
    """

    gates: tuple[float, ...] = (0.08, 0.04, 0.02, 0.01, 0.005)
    k_mad: float = 3.0
    mad_below: float = 0.0101
    min_gate: float = 0.002
    max_iterations: int = 30
    tol: float = 1e-6
    voxel: float = 0.004


@dataclass
class Correspondences:
    """Kept correspondences of one ICP evaluation."""

    src_index: np.ndarray
    dst_index: np.ndarray
    residuals: FloatArray


class VisibleModel:
    """Per-view front-facing subsets of a model cloud, each with its own KD-tree.

    A depth camera never sees a back face; matching only front faces (``nᵀ(o − q) > 0`` for the view's
    sensor position ``o``) removes the flange-thickness ambiguity of thin plates (a scan of one face shifted
    by the thickness lies on the other face's plane). Visibility is decided once, at the pose the sensor
    origins are given in (the believed pose); a few-centimetre pose error only changes faces seen at
    grazing angles, which hold almost no scan points.

    Args:
        model: The model cloud.
        origins: Sensor position of each scan point (scan frame).
        transform: Pose at which visibility is evaluated.
    """

    def __init__(self, model: ModelCloud, origins: FloatArray, transform: FloatArray | None = None) -> None:
        t = np.eye(4) if transform is None else transform
        o = origins @ t[:3, :3].T + t[:3, 3]
        eyes, self.view_of = np.unique(np.round(o, 9), axis=0, return_inverse=True)
        self.model = model
        self.subsets: list[np.ndarray] = []
        self.trees: list[cKDTree] = []
        for e in eyes:
            idx = np.flatnonzero(np.einsum("ij,ij->i", model.normals, e - model.points) > 0)
            self.subsets.append(idx)
            self.trees.append(cKDTree(model.points[idx]))

    def query(self, moved: FloatArray, gate: float) -> tuple[FloatArray, np.ndarray]:
        """Distance and model index of the nearest visible model point of each moved scan point."""
        dist = np.full(len(moved), np.inf)
        idx = np.zeros(len(moved), dtype=np.int64)
        for v, (sub, tree) in enumerate(zip(self.subsets, self.trees, strict=True)):
            rows = np.flatnonzero(self.view_of == v)
            if len(rows) == 0 or len(sub) == 0:
                continue
            d, i = tree.query(moved[rows], distance_upper_bound=gate, workers=-1)
            ok = np.isfinite(d)
            dist[rows[ok]] = d[ok]
            idx[rows[ok]] = sub[i[ok]]
        return dist, idx


def find_correspondences(
    transform: FloatArray,
    src: FloatArray,
    model: ModelCloud,
    gate: float,
    k_mad: float | None,
    min_gate: float,
    visible: VisibleModel | None = None,
) -> Correspondences:
    """Nearest (visible) model point of each moved scan point, gated by distance and the MAD of residuals.

    Args:
        transform: Current scan → model transform.
        src: Scan points.
        model: Model cloud.
        gate: Correspondences farther than this (m) are dropped.
        k_mad: Residuals beyond ``k_mad`` robust sigmas are dropped; None disables the rule (coarse stages).
        min_gate: The MAD gate never drops below this (m).
        visible: Per-view visible model (its scan-point order must match ``src``); None searches all points.
    """
    moved = src @ transform[:3, :3].T + transform[:3, 3]
    if visible is None:
        dist, idx = model.tree.query(moved, distance_upper_bound=gate, workers=-1)
    else:
        dist, idx = visible.query(moved, gate)
    ok = np.isfinite(dist)
    si, di = np.flatnonzero(ok), idx[ok]
    r = np.einsum("ij,ij->i", model.normals[di], moved[si] - model.points[di])
    if len(r) and k_mad is not None:
        mad = 1.4826 * float(np.median(np.abs(r - np.median(r))))
        keep = np.abs(r) <= max(k_mad * mad, min_gate)
        si, di, r = si[keep], di[keep], r[keep]
    return Correspondences(si, di, r)


def _gauss_newton_step(
    src: FloatArray,
    dst: FloatArray,
    normals: FloatArray,
    center: FloatArray,
    scale: float | None = None,
    max_step: float | None = None,
) -> FloatArray:
    """Linearised minimiser of ``Σ w_i (nᵀ(p + ω×(p−c) + τ − q))²`` as a 4×4 motion.

    Args:
        src: Moved scan points.
        dst: Their model points.
        normals: Model normals.
        center: Rotation centre (the points' centroid: decouples rotation from translation).
        scale: Cauchy kernel width (m), weights ``1/(1 + (r/scale)²)``; None for plain least squares
            (the paper's J, used once outliers are rejected).
        max_step: Trust region: the step is scaled so no point within the cloud moves more than this.
    """
    pc = src - center
    a = np.column_stack([np.cross(pc, normals), normals])  # d r / d (ω, τ)
    r = np.einsum("ij,ij->i", normals, src - dst)
    w = np.ones(len(r)) if scale is None else 1.0 / (1.0 + (r / scale) ** 2)
    h = (a * w[:, None]).T @ a
    # Levenberg damping keeps unobservable directions (e.g. sliding along a lone leg) near zero
    h = h + np.eye(6) * 1e-6 * max(float(np.trace(h)) / 6.0, 1e-12)
    x = np.linalg.solve(h, -(a * w[:, None]).T @ r)
    if max_step is not None:
        reach = float(np.max(np.linalg.norm(pc, axis=1)))
        move = float(np.linalg.norm(x[3:]) + np.linalg.norm(x[:3]) * reach)
        if move > max_step:
            x *= max_step / move
    out = np.eye(4)
    out[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
    out[:3, 3] = center - out[:3, :3] @ center + x[3:]
    return out


def point_to_plane_icp(
    src: FloatArray,
    model: ModelCloud,
    init: FloatArray | None = None,
    params: IcpParams | None = None,
    origins: FloatArray | None = None,
) -> tuple[FloatArray, Correspondences, int]:
    """Point-to-plane ICP of scan ``src`` onto ``model`` (the paper's objective J).

    Args:
        src: Scan points.
        model: Model cloud.
        init: Initial transform.
        params: Settings.
        origins: Sensor position of each scan point (enables the visibility rule).

    Returns:
        The transform (scan → model), the final kept correspondences, and the iteration count.
    """
    params = params or IcpParams()
    t = np.eye(4) if init is None else np.asarray(init, float).copy()
    center = src.mean(axis=0)
    reach = float(np.max(np.linalg.norm(src - center, axis=1)))
    vis = None if origins is None else VisibleModel(model, origins, t)
    iters = 0
    for gate in params.gates:
        k_mad = params.k_mad if gate <= params.mad_below else None
        for _ in range(params.max_iterations):
            corr = find_correspondences(t, src, model, gate, k_mad, params.min_gate, vis)
            if len(corr.src_index) < 6:
                break
            moved = src[corr.src_index] @ t[:3, :3].T + t[:3, 3]
            robust = k_mad is None
            step = _gauss_newton_step(
                moved,
                model.points[corr.dst_index],
                model.normals[corr.dst_index],
                moved.mean(axis=0),
                scale=gate / 4.0 if robust else None,
                max_step=gate / 4.0 if robust else None,
            )
            t = step @ t
            iters += 1
            ang = float(np.linalg.norm(Rotation.from_matrix(step[:3, :3]).as_rotvec()))
            if np.linalg.norm(step[:3, 3]) + ang * reach < params.tol:
                break
    corr = find_correspondences(t, src, model, params.gates[-1], params.k_mad, params.min_gate, vis)
    return t, corr, iters


#: Coarse stage of the own pipeline: 1 cm voxels, wide gates, no MAD rule.
COARSE_PARAMS = IcpParams(gates=(0.12, 0.08, 0.05, 0.03), max_iterations=20, tol=1e-5, voxel=0.01)


def coarse_align(
    src: FloatArray,
    model: ModelCloud,
    init: FloatArray | None = None,
    origins: FloatArray | None = None,
    method: str = "pl-icp",
) -> FloatArray:
    """The coarse initial transform from the believed pose.

    Args:
        src: Scan points.
        model: Model cloud.
        init: Start (default identity).
        origins: Sensor positions (visibility rule; own method only).
        method: ``"pl-icp"`` (own point-to-plane with visibility on 1 cm voxels and wide gates) or
            ``"small_gicp"`` (small_gicp's multi-resolution GICP, 2 cm → 5 mm voxels; kept for comparison:
            without visibility it falls into flange-thickness minima on thin members).
    """
    init = np.eye(4) if init is None else np.asarray(init, float)
    if method == "small_gicp":
        import small_gicp  # optional dependency

        t = init
        for ds, gate in ((0.02, 0.15), (0.01, 0.06), (0.005, 0.03)):
            res = small_gicp.align(
                model.points,
                src,
                init_T_target_source=t,
                registration_type="GICP",
                downsampling_resolution=ds,
                max_correspondence_distance=gate,
                max_iterations=60,
                num_threads=2,
            )
            t = np.asarray(res.T_target_source, float)
        return t
    keep = voxel_downsample(src, COARSE_PARAMS.voxel)
    t, _, _ = point_to_plane_icp(src[keep], model, init, COARSE_PARAMS, None if origins is None else origins[keep])
    return t


def voxel_downsample(points: FloatArray, voxel: float) -> np.ndarray:
    """Indices of one point per occupied ``voxel``-sized cell (the first in input order)."""
    if voxel <= 0:
        return np.arange(len(points))
    keys = np.floor(points / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.sort(first)
