"""Sphere covers of the arm's collision geometry (conservative by construction).

Every sphere set returned here *contains* the primitive it covers, so a sphere-based distance is a lower
bound of the true distance and a sphere-based check never misses a collision the exact geometry has.

Spacing is chosen from an inflation bound rather than a fixed fraction of the radius: for a capsule of
radius ``r`` and spheres ``h`` apart along its segment, the covering radius is ``sqrt(r² + (h/2)²)``, so
``h = 2 sqrt((r + δ)² - r²)`` makes every sphere stick out at most ``δ`` beyond the capsule (``δ`` =
``max_inflation``). For ``δ = 2 mm`` that is ``h ≈ 31 mm`` on the 60 mm column and ``h ≈ 14 mm`` on the
12 mm tool, instead of inflating thick links by ``0.12 r`` (7 mm) as ``h = r`` would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from towerbench import robot as rb
from towerbench.robot.geometry import Box, Capsule, Cylinder, Primitive, rpy_matrix
from towerbench.robot.sweep import LINK_FRAME
from towerbench.types import FloatArray

#: Default bound on how far a covering sphere sticks out of the covered capsule (m).
DEFAULT_MAX_INFLATION = 0.002
#: Added to every covering radius against floating-point round-off (m).
COVER_EPS = 1e-6


def capsule_spheres(
    p0: FloatArray,
    p1: FloatArray,
    radius: float,
    max_inflation: float = DEFAULT_MAX_INFLATION,
    eps: float = COVER_EPS,
) -> tuple[FloatArray, FloatArray]:
    """Spheres covering the solid capsule of ``radius`` around segment ``p0``-``p1``.

    Centres ``c_k = p0 + k/n (p1 - p0)``, ``k = 0..n``, spacing ``h = L/n <= s`` with
    ``s = 2 sqrt((r + δ)² - r²)`` and ``n = ceil(L / s)``; every radius is ``R = sqrt(r² + (h/2)²) + eps``.

    Proof of coverage: take any point ``x`` of the capsule and its nearest point ``c`` on the segment, so
    ``|x - c| <= r``. If ``c`` is an end point, it is a centre (``c_0`` or ``c_n``) and ``|x - c| <= r < R``.
    Otherwise ``x - c`` is perpendicular to the segment, and ``c`` lies within ``h/2`` (along the segment)
    of some centre ``c_k``; by Pythagoras ``|x - c_k|² = |x - c|² + |c - c_k|² <= r² + (h/2)² < R²``.
    Hence the union of the spheres contains the capsule, and ``R - r <= δ + eps``.

    Args:
        p0: Segment start (3,).
        p1: Segment end (3,).
        radius: Capsule radius ``r`` (m).
        max_inflation: ``δ``, the largest amount a sphere may exceed the capsule radius (m, > 0).
        eps: Round-off guard added to every radius (m).

    Returns:
        ``(centres (n+1, 3), radii (n+1,))``.
    """
    if not max_inflation > 0:
        raise ValueError(f"max_inflation must be positive, got {max_inflation}")
    p0 = np.asarray(p0, float)
    p1 = np.asarray(p1, float)
    length = float(np.linalg.norm(p1 - p0))
    s = 2.0 * math.sqrt((radius + max_inflation) ** 2 - radius**2)
    n = max(1, math.ceil(length / s)) if length > 0 else 0
    if n == 0:
        return p0[None].copy(), np.array([radius + eps])
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    h = length / n
    r_cov = math.sqrt(radius**2 + (h / 2.0) ** 2) + eps
    return p0 + t * (p1 - p0), np.full(n + 1, r_cov)


def cylinder_spheres(
    p0: FloatArray,
    p1: FloatArray,
    radius: float,
    max_inflation: float = DEFAULT_MAX_INFLATION,
    eps: float = COVER_EPS,
) -> tuple[FloatArray, FloatArray]:
    """Spheres covering a solid cylinder: the cover of the capsule on the same axis (which contains it)."""
    return capsule_spheres(p0, p1, radius, max_inflation, eps)


def box_spheres(
    center: FloatArray,
    half_extents: FloatArray,
    rpy: FloatArray = (0.0, 0.0, 0.0),
    cell: float = 0.02,
    eps: float = COVER_EPS,
) -> tuple[FloatArray, FloatArray]:
    """Spheres covering a solid box: one per cell of an ``n_x × n_y × n_z`` grid over it.

    Each cell (half sizes ``e_i = h_i / n_i`` with ``n_i = ceil(2 h_i / cell)``) lies inside the sphere at
    its centre of radius ``|e| + eps`` (its half diagonal), and the cells tile the box: the union covers it.
    """
    h = np.asarray(half_extents, float)
    n = np.maximum(1, np.ceil(2.0 * h / cell)).astype(int)
    e = h / n
    axes = [(-h[i] + e[i] * (2 * np.arange(n[i]) + 1)) for i in range(3)]
    local = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    centres = local @ rpy_matrix(tuple(rpy)).T + np.asarray(center, float)
    return centres, np.full(len(centres), float(np.linalg.norm(e)) + eps)


def primitive_spheres(
    prim: Primitive, max_inflation: float = DEFAULT_MAX_INFLATION, eps: float = COVER_EPS
) -> tuple[FloatArray, FloatArray]:
    """Sphere cover of any robot primitive (capsule, cylinder, box) in its link frame."""
    if isinstance(prim, Capsule):
        return capsule_spheres(prim.p0, prim.p1, prim.radius, max_inflation, eps)
    if isinstance(prim, Cylinder):
        return cylinder_spheres(prim.p0, prim.p1, prim.radius, max_inflation, eps)
    if isinstance(prim, Box):
        # cell chosen so the half diagonal of a cell exceeds no more than ~δ the thinnest half extent
        cell = max(2.0 * min(prim.half_extents), 4.0 * max_inflation)
        return box_spheres(prim.center, prim.half_extents, prim.rpy, cell, eps)
    raise TypeError(f"unsupported primitive {type(prim).__name__}")


@dataclass(frozen=True)
class ArmSpheres:
    """The arm's sphere cover, expressed in MDH frames (so the tool rides on frame 6).

    Attributes:
        centers: ``(m, 3)`` sphere centres in the frame ``frame[i]``.
        radii: ``(m,)`` radii (m).
        frame: ``(m,)`` MDH frame index 1..6 of each sphere.
        link: ``(m,)`` index into ``link_names`` of each sphere; spheres of a link are contiguous.
        link_names: The covered links (``robot.ARM_LINKS`` order).
        max_inflation: The ``δ`` used.
    """

    centers: FloatArray
    radii: FloatArray
    frame: np.ndarray
    link: np.ndarray
    link_names: tuple[str, ...]
    max_inflation: float

    def counts(self) -> dict[str, int]:
        """Number of spheres per link."""
        return {name: int(np.sum(self.link == k)) for k, name in enumerate(self.link_names)}

    def link_frame_spheres(self, name: str) -> tuple[FloatArray, FloatArray]:
        """Centres (in the link's own URDF frame) and radii of one link's spheres."""
        k = self.link_names.index(name)
        c = self.centers[self.link == k].copy()
        if name == "tool":
            c[:, 2] -= rb.TOOL_LENGTH
        return c, self.radii[self.link == k].copy()


def arm_spheres(max_inflation: float = DEFAULT_MAX_INFLATION, eps: float = COVER_EPS) -> ArmSpheres:
    """Sphere cover of every link of ``robot.ARM_LINKS`` (see :func:`capsule_spheres` for the proof)."""
    centers, radii, frame, link = [], [], [], []
    for k, name in enumerate(rb.ARM_LINKS):
        for prim in rb.LINK_GEOMETRY[name].primitives:
            c, r = primitive_spheres(prim, max_inflation, eps)
            if name == "tool":  # tool frame = frame 6 shifted TOOL_LENGTH along z6, same rotation
                c = c + np.array([0.0, 0.0, rb.TOOL_LENGTH])
            centers.append(c)
            radii.append(r)
            frame.append(np.full(len(r), LINK_FRAME[name]))
            link.append(np.full(len(r), k))
    return ArmSpheres(
        np.concatenate(centers),
        np.concatenate(radii),
        np.concatenate(frame).astype(np.int64),
        np.concatenate(link).astype(np.int64),
        tuple(rb.ARM_LINKS),
        float(max_inflation),
    )
