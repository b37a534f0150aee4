"""Rigid transforms as 4×4 homogeneous matrices (numpy only: a leaf module every layer may import)."""

from __future__ import annotations

import numpy as np

from towerbench.types import FloatArray


def pose_matrix(pos: FloatArray, quat_xyzw: FloatArray) -> FloatArray:
    """4×4 homogeneous matrix from a position and an ``xyzw`` quaternion."""
    x, y, z, w = (float(v) for v in quat_xyzw)
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = np.asarray(pos, float)
    return t
