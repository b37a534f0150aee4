"""Collision/visual primitives of the tower: boxes and cylinders with an owner id.

Hex bolt heads and nuts are modelled as their circumscribed cylinders (radius = across-flats / sqrt(3)),
which is conservative for collision checking. Cylinders have their axis along the local z axis.
All fields are tuples so primitives are hashable and compare exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from towerbench.types import FloatArray

KINDS = ("leg", "strut", "brace", "plate", "bolt_head", "bolt_shank", "nut")

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@dataclass(frozen=True)
class Box:
    """An oriented box.

    Attributes:
        name: Unique primitive name.
        kind: One of :data:`KINDS`.
        member: Id of the owner (member, plate or bolt id).
        center: Centre in the world frame (m).
        quat_xyzw: Orientation of the box frame.
        half_extents: Half sizes along the box's local x, y, z (m).
    """

    name: str
    kind: str
    member: str
    center: Vec3
    quat_xyzw: Quat
    half_extents: Vec3

    def rotation(self) -> FloatArray:
        """3x3 rotation matrix (columns = local axes in world)."""
        return Rotation.from_quat(self.quat_xyzw).as_matrix()

    def distance(self, p: FloatArray) -> float:
        """Euclidean distance from point ``p`` to the box (0 inside)."""
        local = self.rotation().T @ (np.asarray(p, float) - np.asarray(self.center))
        d = np.maximum(np.abs(local) - np.asarray(self.half_extents), 0.0)
        return float(np.linalg.norm(d))


@dataclass(frozen=True)
class Cylinder:
    """A cylinder whose axis is the local z axis.

    Attributes:
        name: Unique primitive name.
        kind: One of :data:`KINDS`.
        member: Id of the owner (member, plate or bolt id).
        center: Centre in the world frame (m).
        quat_xyzw: Orientation of the cylinder frame.
        radius: Radius (m).
        length: Length along local z (m).
    """

    name: str
    kind: str
    member: str
    center: Vec3
    quat_xyzw: Quat
    radius: float
    length: float

    def rotation(self) -> FloatArray:
        """3x3 rotation matrix (columns = local axes in world)."""
        return Rotation.from_quat(self.quat_xyzw).as_matrix()

    def distance(self, p: FloatArray) -> float:
        """Euclidean distance from point ``p`` to the solid cylinder (0 inside)."""
        local = self.rotation().T @ (np.asarray(p, float) - np.asarray(self.center))
        dr = max(float(np.hypot(local[0], local[1])) - self.radius, 0.0)
        dz = max(abs(float(local[2])) - 0.5 * self.length, 0.0)
        return float(np.hypot(dr, dz))


Primitive = Box | Cylinder


def _tup(v: FloatArray) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def frame_quat(x: FloatArray, y: FloatArray, z: FloatArray) -> Quat:
    """Quaternion (xyzw) of the right-handed frame with the given orthonormal axes."""
    q = Rotation.from_matrix(np.column_stack([x, y, z])).as_quat()
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def box_from_corner(
    name: str,
    kind: str,
    member: str,
    corner: FloatArray,
    axes: tuple[FloatArray, FloatArray, FloatArray],
    lengths: tuple[float, float, float],
) -> Box:
    """Box spanning ``corner + [0, l_i] * axes[i]``; the axes need not be right-handed."""
    u, v, w = (np.asarray(a, float) for a in axes)
    center = np.asarray(corner, float) + 0.5 * (lengths[0] * u + lengths[1] * v + lengths[2] * w)
    if np.dot(np.cross(u, v), w) < 0:  # a box is symmetric: flipping one axis keeps it the same set
        v = -v
    return Box(
        name,
        kind,
        member,
        _tup(center),
        frame_quat(u, v, w),
        (0.5 * lengths[0], 0.5 * lengths[1], 0.5 * lengths[2]),
    )


def cylinder_along(
    name: str, kind: str, member: str, start: FloatArray, axis: FloatArray, length: float, radius: float
) -> Cylinder:
    """Cylinder from ``start`` along unit ``axis`` for ``length``."""
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    center = np.asarray(start, float) + 0.5 * length * z
    return Cylinder(name, kind, member, _tup(center), frame_quat(x, y, z), float(radius), float(length))
