"""Frames of the tower's legs and faces: the geometry every part of the generator is placed in.

Conventions (see :mod:`towerbench.tower.generator`): legs are numbered counter-clockwise from ``(+, +)``,
face ``f`` lies between legs ``f`` and ``f + 1`` (mod 4), the leg heels at the foot are at
``(+-base_width/2, +-base_width/2, 0)``.
"""

from __future__ import annotations

import numpy as np

from towerbench.tower.config import TowerConfig
from towerbench.types import FloatArray

#: Signs ``(x, y)`` of each leg's heel at the foot.
LEG_SIGNS = ((1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0))


def half_width(cfg: TowerConfig, z: float) -> float:
    return 0.5 * cfg.base_width + 0.5 * (cfg.top_width - cfg.base_width) * z / cfg.height


def heel_point(cfg: TowerConfig, leg: int, z: float) -> FloatArray:
    sx, sy = LEG_SIGNS[leg]
    h = half_width(cfg, z)
    return np.array([sx * h, sy * h, z])


def leg_axis(cfg: TowerConfig, leg: int) -> tuple[FloatArray, FloatArray]:
    foot = heel_point(cfg, leg, 0.0)
    d = heel_point(cfg, leg, cfg.height) - foot
    return foot, d / np.linalg.norm(d)


def unit(v: FloatArray) -> FloatArray:
    return v / np.linalg.norm(v)


def leg_dirs(cfg: TowerConfig, leg: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Inward frame x, y and the two flange directions of a leg."""
    _, z = leg_axis(cfg, leg)
    sx, sy = LEG_SIGNS[leg]
    x = np.array([-sx, -sy, 0.0])
    x = unit(x - np.dot(x, z) * z)
    y = np.cross(z, x)
    return x, y, unit(x + y), unit(x - y)


def face_normal(cfg: TowerConfig, face: int) -> FloatArray:
    """Inward unit normal of face ``face`` (plane through the heel lines of legs face, face+1)."""
    a, b = face, (face + 1) % 4
    foot_a, d = leg_axis(cfg, a)
    n = unit(np.cross(heel_point(cfg, b, 0.0) - foot_a, d))
    return n if np.dot(n, -foot_a) > 0 else -n


def in_face_dir(cfg: TowerConfig, leg: int, face: int) -> FloatArray:
    """Unit vector in face ``face``, perpendicular to leg ``leg``, pointing to the face's other leg."""
    other = face if leg == (face + 1) % 4 else (face + 1) % 4
    _, d = leg_axis(cfg, leg)
    m = unit(np.cross(face_normal(cfg, face), d))
    return m if np.dot(m, heel_point(cfg, other, 0.0) - heel_point(cfg, leg, 0.0)) > 0 else -m
