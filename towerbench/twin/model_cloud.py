"""The digital twin's surfaces as a point cloud with exact normals, and exact distances to them.

The model side of registration (:mod:`towerbench.twin.registration`): the nominal primitives sampled on
their surfaces (:func:`sample_model`), moved per owner (:func:`corrected_model`), and the analytic
point-to-surface distance used to evaluate a scan against the true geometry (:func:`surface_distance`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from towerbench.tower.primitives import Box, Primitive
from towerbench.types import FloatArray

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


def corrected_model(model: ModelCloud, corrections: dict[str, FloatArray]) -> ModelCloud:
    """The model cloud with each owner moved by its correction."""
    pts = model.points.copy()
    nrm = model.normals.copy()
    for name, d in corrections.items():
        m = model.owner == name
        pts[m] = pts[m] @ d[:3, :3].T + d[:3, 3]
        nrm[m] = nrm[m] @ d[:3, :3].T
    return ModelCloud(pts, nrm, model.owner)
