"""The as-built tower and robot: what the real scene looks like, as opposed to the digital model.

Two kinds of deviation separate the physical scene from the nominal digital twin:

* **Fabrication and erection tolerances.** Every owner (angle member, plate, bolt) of the region is
  displaced by its own small rigid motion: a translation drawn per axis from ``N(0, sigma_t)`` clipped
  to ``max_t`` (a few millimetres; GB 50205-style assembly tolerances) and a rotation about a random
  axis through the owner's centroid drawn from ``N(0, sigma_r)``. Bolts get a smaller translation
  (hole clearance) and no rotation.
* **The robot-to-tower pose.** The climbing platform never grips the leg exactly where the model
  says: the true mount pose is the nominal one composed with an unknown rigid offset of a few
  centimetres and degrees (the quantity the registration must recover).

All randomness comes from the :class:`numpy.random.Generator` passed in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from towerbench.tower.primitives import Primitive
from towerbench.types import FloatArray


@dataclass(frozen=True)
class Tolerances:
    """Size of the as-built deviations (SI units).

    Attributes:
        sigma_t: Standard deviation of an owner's translation per axis (m).
        max_t: Clip of each translation component (m).
        sigma_r: Standard deviation of an owner's rotation angle (rad).
        bolt_sigma_t: Standard deviation of a bolt's translation per axis (m).
        offset_t: Magnitude of the robot-to-tower translation offset (m).
        offset_r: Magnitude of the robot-to-tower rotation offset (rad).
    """

    sigma_t: float = 0.001
    max_t: float = 0.003
    sigma_r: float = np.deg2rad(0.05)
    bolt_sigma_t: float = 0.0005
    offset_t: float = 0.025
    offset_r: float = np.deg2rad(1.5)


@dataclass(frozen=True)
class AsBuilt:
    """An as-built region: perturbed primitives and the true robot mount pose.

    Attributes:
        primitives: The as-built collision primitives (same names and owners as the nominal ones).
        owner_motion: Owner id → 4×4 world-frame rigid motion applied to its nominal primitives.
        nominal_mount: 4×4 nominal mount pose (what the digital twin assumes).
        true_mount: 4×4 true mount pose of the robot in the world.
        offset: 4×4 ``true_mount @ inv(nominal_mount)``: the world-frame error of the nominal pose.
    """

    primitives: list[Primitive]
    owner_motion: dict[str, FloatArray]
    nominal_mount: FloatArray
    true_mount: FloatArray
    offset: FloatArray = field(repr=False)


def rigid(rotvec: FloatArray, t: FloatArray, about: FloatArray | None = None) -> FloatArray:
    """4×4 rigid motion: rotation ``rotvec`` about point ``about`` (default origin), then translation ``t``."""
    out = np.eye(4)
    out[:3, :3] = Rotation.from_rotvec(np.asarray(rotvec, float)).as_matrix()
    c = np.zeros(3) if about is None else np.asarray(about, float)
    out[:3, 3] = c - out[:3, :3] @ c + np.asarray(t, float)
    return out


def transform_primitive(prim: Primitive, motion: FloatArray) -> Primitive:
    """The primitive moved rigidly by the 4×4 world-frame ``motion``."""
    rot = motion[:3, :3]
    center = rot @ np.asarray(prim.center, float) + motion[:3, 3]
    quat = (Rotation.from_matrix(rot) * Rotation.from_quat(prim.quat_xyzw)).as_quat()
    return replace(prim, center=tuple(float(v) for v in center), quat_xyzw=tuple(float(v) for v in quat))


def owner_centroids(primitives: Sequence[Primitive]) -> dict[str, FloatArray]:
    """Mean primitive centre of each owner id."""
    acc: dict[str, list[FloatArray]] = {}
    for p in primitives:
        acc.setdefault(p.member, []).append(np.asarray(p.center, float))
    return {k: np.mean(v, axis=0) for k, v in acc.items()}


def _random_unit(rng: np.random.Generator) -> FloatArray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def random_offset(rng: np.random.Generator, magnitude_t: float, magnitude_r: float, about: FloatArray) -> FloatArray:
    """A rigid motion with exactly the given translation and rotation magnitudes, random directions."""
    return rigid(magnitude_r * _random_unit(rng), magnitude_t * _random_unit(rng), about=about)


def make_as_built(
    primitives: Sequence[Primitive],
    nominal_mount: FloatArray,
    rng: np.random.Generator,
    tol: Tolerances | None = None,
    pivot: FloatArray | None = None,
) -> AsBuilt:
    """Draw an as-built scene from the nominal primitives and mount pose.

    Args:
        primitives: Nominal region primitives (e.g. ``World.primitives``).
        nominal_mount: Nominal 4×4 robot mount pose (``World.mount_pose``).
        rng: Source of all randomness.
        tol: Deviation sizes (default :class:`Tolerances`).
        pivot: World point about which the robot's pose offset rotates (default the mount origin); pass the
            arm base or shoulder so ``offset_t`` is the displacement there.

    Returns:
        The :class:`AsBuilt` scene.
    """
    tol = tol or Tolerances()
    kinds = {p.member: p.kind for p in primitives}
    motions: dict[str, FloatArray] = {}
    for owner, c in owner_centroids(primitives).items():
        if kinds[owner] in ("bolt_head", "bolt_shank", "nut"):
            t = np.clip(rng.normal(0.0, tol.bolt_sigma_t, 3), -tol.max_t, tol.max_t)
            motions[owner] = rigid(np.zeros(3), t)
        else:
            t = np.clip(rng.normal(0.0, tol.sigma_t, 3), -tol.max_t, tol.max_t)
            motions[owner] = rigid(rng.normal(0.0, tol.sigma_r) * _random_unit(rng), t, about=c)
    moved = [transform_primitive(p, motions[p.member]) for p in primitives]
    nominal_mount = np.asarray(nominal_mount, float)
    about = nominal_mount[:3, 3] if pivot is None else np.asarray(pivot, float)
    offset = random_offset(rng, tol.offset_t, tol.offset_r, about=about)
    return AsBuilt(moved, motions, nominal_mount, offset @ nominal_mount, offset)
