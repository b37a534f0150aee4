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
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from towerbench.tower.primitives import Box, Primitive
from towerbench.types import FloatArray

log = logging.getLogger(__name__)

#: Distance gate (m) of the correspondences behind the "before" RMSE (no MAD rule there).
BEFORE_GATE = 0.05
#: Default sampling step of the model surfaces (m).
MODEL_SPACING = 0.003


@dataclass
class ModelCloud:
    """Points on the digital-twin surfaces with their exact outward normals.

    Attributes:
        points: ``(m, 3)`` surface points (world frame).
        normals: ``(m, 3)`` unit outward normals.
        owner: ``(m,)`` owner id of each point.
    """

    points: FloatArray
    normals: FloatArray
    owner: np.ndarray
    _tree: cKDTree | None = field(default=None, repr=False)

    @property
    def tree(self) -> cKDTree:
        """KD-tree over :attr:`points` (built once)."""
        if self._tree is None:
            self._tree = cKDTree(self.points)
        return self._tree

    def subset(self, mask: np.ndarray) -> ModelCloud:
        """The points selected by ``mask``."""
        return ModelCloud(self.points[mask], self.normals[mask], self.owner[mask])


def _grid(n_u: int, n_v: int) -> tuple[FloatArray, FloatArray]:
    u = (np.arange(n_u) + 0.5) / n_u * 2.0 - 1.0
    v = (np.arange(n_v) + 0.5) / n_v * 2.0 - 1.0
    uu, vv = np.meshgrid(u, v)
    return uu.ravel(), vv.ravel()


def _box_faces(p: Box, spacing: float) -> tuple[FloatArray, FloatArray]:
    h = np.asarray(p.half_extents, float)
    pts, nrm = [], []
    for ax in range(3):
        a, b = [k for k in range(3) if k != ax]
        n_a = max(1, math.ceil(2 * h[a] / spacing))
        n_b = max(1, math.ceil(2 * h[b] / spacing))
        uu, vv = _grid(n_a, n_b)
        for sign in (-1.0, 1.0):
            loc = np.zeros((len(uu), 3))
            loc[:, a] = uu * h[a]
            loc[:, b] = vv * h[b]
            loc[:, ax] = sign * h[ax]
            n = np.zeros((len(uu), 3))
            n[:, ax] = sign
            pts.append(loc)
            nrm.append(n)
    return np.concatenate(pts), np.concatenate(nrm)


def _cylinder_faces(r: float, length: float, spacing: float) -> tuple[FloatArray, FloatArray]:
    n_c = max(8, math.ceil(2 * math.pi * r / spacing))
    n_l = max(1, math.ceil(length / spacing))
    ang = (np.arange(n_c) + 0.5) / n_c * 2 * math.pi
    zz = ((np.arange(n_l) + 0.5) / n_l - 0.5) * length
    aa, zg = np.meshgrid(ang, zz)
    side = np.column_stack([r * np.cos(aa.ravel()), r * np.sin(aa.ravel()), zg.ravel()])
    side_n = np.column_stack([np.cos(aa.ravel()), np.sin(aa.ravel()), np.zeros(aa.size)])
    n_r = max(1, math.ceil(r / spacing))
    caps, caps_n = [], []
    for k in range(n_r):
        rr = (k + 0.5) / n_r * r
        m = max(6, math.ceil(2 * math.pi * rr / spacing))
        a = (np.arange(m) + 0.5) / m * 2 * math.pi
        for sign in (-1.0, 1.0):
            caps.append(np.column_stack([rr * np.cos(a), rr * np.sin(a), np.full(m, sign * length / 2)]))
            caps_n.append(np.tile([0.0, 0.0, sign], (m, 1)))
    return np.concatenate([side, *caps]), np.concatenate([side_n, *caps_n])


def sample_model(
    primitives: Sequence[Primitive],
    spacing: float = MODEL_SPACING,
    crop: tuple[FloatArray, FloatArray] | None = None,
) -> ModelCloud:
    """Sample the primitives' surfaces at ``spacing`` with exact normals.

    Surface points inside another primitive of the same owner (the shared heel of an angle's two flange
    boxes) are removed, since no sensor can see them.

    Args:
        primitives: The digital-twin primitives (world frame).
        spacing: Sampling step (m).
        crop: Optional ``(lo, hi)`` world AABB; primitives and points outside it are skipped.
    """
    pts, nrm, own = [], [], []
    for p in primitives:
        if isinstance(p, Box):
            loc, n = _box_faces(p, spacing)
        else:
            loc, n = _cylinder_faces(p.radius, p.length, spacing)
        rot = p.rotation()
        w = loc @ rot.T + np.asarray(p.center)
        wn = n @ rot.T
        if crop is not None:
            keep = np.all((w >= crop[0]) & (w <= crop[1]), axis=1)
            w, wn = w[keep], wn[keep]
        pts.append(w)
        nrm.append(wn)
        own.append(np.full(len(w), p.member, dtype=object))
    points = np.concatenate(pts)
    normals = np.concatenate(nrm)
    owner = np.concatenate(own).astype(str)
    inside = np.zeros(len(points), bool)
    by_owner: dict[str, list[Primitive]] = {}
    for p in primitives:
        by_owner.setdefault(p.member, []).append(p)
    for name, group in by_owner.items():
        if len(group) < 2:
            continue
        idx = np.flatnonzero(owner == name)
        for p in group:
            inside[idx] |= _strictly_inside(p, points[idx], 1e-4)
    return ModelCloud(points[~inside], normals[~inside], owner[~inside])


def _strictly_inside(p: Primitive, pts: FloatArray, eps: float) -> np.ndarray:
    loc = (pts - np.asarray(p.center)) @ p.rotation()
    if isinstance(p, Box):
        return np.all(np.abs(loc) < np.asarray(p.half_extents) - eps, axis=1)
    return (np.hypot(loc[:, 0], loc[:, 1]) < p.radius - eps) & (np.abs(loc[:, 2]) < p.length / 2 - eps)


def surface_distance(primitives: Sequence[Primitive], pts: FloatArray) -> FloatArray:
    """Unsigned distance (m) from each point to the union of the primitives' surfaces (exact, analytic).

    Points inside a solid get their (positive) depth below its surface; used to evaluate a scan against
    the true as-built geometry without sampling error.
    """
    pts = np.asarray(pts, float)
    out = np.full(len(pts), np.inf)
    for p in primitives:
        loc = (pts - np.asarray(p.center)) @ p.rotation()
        if isinstance(p, Box):
            q = np.abs(loc) - np.asarray(p.half_extents)
        else:
            q = np.column_stack([np.hypot(loc[:, 0], loc[:, 1]) - p.radius, np.abs(loc[:, 2]) - p.length / 2])
        sdf = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
        out = np.minimum(out, np.abs(sdf))
    return out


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
                moved, model.points[corr.dst_index], model.normals[corr.dst_index], moved.mean(axis=0),
                scale=gate / 4.0 if robust else None, max_step=gate / 4.0 if robust else None,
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
                model.points, src, init_T_target_source=t, registration_type="GICP",
                downsampling_resolution=ds, max_correspondence_distance=gate, max_iterations=60, num_threads=2,
            )
            t = np.asarray(res.T_target_source, float)
        return t
    keep = voxel_downsample(src, COARSE_PARAMS.voxel)
    t, _, _ = point_to_plane_icp(
        src[keep], model, init, COARSE_PARAMS, None if origins is None else origins[keep]
    )
    return t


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


def voxel_downsample(points: FloatArray, voxel: float) -> np.ndarray:
    """Indices of one point per occupied ``voxel``-sized cell (the first in input order)."""
    if voxel <= 0:
        return np.arange(len(points))
    keys = np.floor(points / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.sort(first)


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
        rmse_before * 1e3, rmse_after * 1e3, rmse_refined * 1e3, iters, coarse,
    )
    return RegistrationResult(
        t, coarse_t, str(coarse), rmse_before, rmse_after, rmse_refined, len(before.residuals),
        len(corr.residuals), iters, corrections, kept, time.perf_counter() - t0,
    )


def corrected_model(model: ModelCloud, corrections: dict[str, FloatArray]) -> ModelCloud:
    """The model cloud with each owner moved by its correction."""
    pts = model.points.copy()
    nrm = model.normals.copy()
    for name, d in corrections.items():
        m = model.owner == name
        pts[m] = pts[m] @ d[:3, :3].T + d[:3, 3]
        nrm[m] = nrm[m] @ d[:3, :3].T
    return ModelCloud(pts, nrm, model.owner)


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
