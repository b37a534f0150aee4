"""Forward/inverse kinematics, Jacobian and manipulability of the 6-DOF arm (MDH, see :mod:`.mdh`).

All functions are vectorised over arbitrary leading batch dimensions (numpy, float64) and never loop over
the batch in Python. Poses are 4x4 homogeneous matrices expressed in ``base_link`` (MDH frame 0); the
"end effector" is the tool tip (TCP), ``TOOL_LENGTH`` along ``+z6`` from the flange.

Analytic IK branches (``ik``) are indexed by three bits:

* bit 0, shoulder: 0 = wrist centre in front of axis 1 (``theta1 = atan2(y_w, x_w)``), 1 = behind
  (``theta1 + pi``, shoulder "flipped over");
* bit 1, elbow: 0 = ``theta3 >= 0``, 1 = ``theta3 < 0`` (``theta3`` wrapped to ``(-pi, pi]``);
* bit 2, wrist: 0 = ``theta5 >= 0``, 1 = ``theta5 < 0``.

:func:`branch_of` computes the same index from a configuration, so ``ik(fk(q))[..., branch_of(q), :]``
equals ``q`` (modulo 2 pi) away from singularities.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from towerbench.robot.mdh import (
    FOREARM,
    JOINT_LOWER,
    JOINT_UPPER,
    MDH_A,
    MDH_ALPHA,
    MDH_D,
    MDH_OFFSET,
    SHOULDER_HEIGHT,
    TOOL_LENGTH,
    UPPER_ARM,
    WRIST_TO_FLANGE,
)
from towerbench.types import BoolArray, FloatArray

N_BRANCHES = 8
_TWO_PI = 2.0 * np.pi
# Below this |sin| a wrist (theta5) or shoulder (r) configuration is treated as singular in the IK.
_SING_EPS = 1e-12


def _as_q(q: FloatArray) -> FloatArray:
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (6,):
        raise ValueError(f"joint vector must have last dimension 6, got shape {q.shape}")
    return q


def _mdh_transforms(q: FloatArray) -> FloatArray:
    """Link transforms ``T_{i-1,i}``, shape ``(..., 6, 4, 4)``."""
    th = q + MDH_OFFSET
    ct, st = np.cos(th), np.sin(th)
    ca, sa = np.cos(MDH_ALPHA), np.sin(MDH_ALPHA)
    t = np.zeros(q.shape[:-1] + (6, 4, 4))
    # RotX(alpha) TransX(a) RotZ(theta) TransZ(d), multiplied out.
    t[..., 0, 0] = ct
    t[..., 0, 1] = -st
    t[..., 0, 3] = MDH_A
    t[..., 1, 0] = st * ca
    t[..., 1, 1] = ct * ca
    t[..., 1, 2] = -sa
    t[..., 1, 3] = -sa * MDH_D
    t[..., 2, 0] = st * sa
    t[..., 2, 1] = ct * sa
    t[..., 2, 2] = ca
    t[..., 2, 3] = ca * MDH_D
    t[..., 3, 3] = 1.0
    return t


def fk_frames(q: FloatArray) -> FloatArray:
    """MDH frames 0..6 in base_link coordinates.

    Args:
        q: Joint angles, shape ``(..., 6)``.

    Returns:
        ``(..., 7, 4, 4)``; index 0 is the identity (base_link), index 6 the flange.
    """
    q = _as_q(q)
    links = _mdh_transforms(q)
    out = np.empty(q.shape[:-1] + (7, 4, 4))
    out[..., 0, :, :] = np.eye(4)
    for i in range(6):  # loop over the 6 joints, not over the batch
        out[..., i + 1, :, :] = out[..., i, :, :] @ links[..., i, :, :]
    return out


def _tool_offset(flange: FloatArray) -> FloatArray:
    tcp = flange.copy()
    tcp[..., :3, 3] += TOOL_LENGTH * flange[..., :3, 2]
    return tcp


def flange_pose(q: FloatArray) -> FloatArray:
    """Flange (MDH frame 6) pose in base_link, shape ``(..., 4, 4)``."""
    return fk_frames(q)[..., 6, :, :]


def fk(q: FloatArray) -> FloatArray:
    """Tool-tip (TCP) pose in base_link, shape ``(..., 4, 4)``: the flange moved ``TOOL_LENGTH`` along z6."""
    return _tool_offset(flange_pose(q))


def jacobian(q: FloatArray) -> FloatArray:
    """Geometric Jacobian of the TCP in base_link coordinates.

    Args:
        q: Joint angles, shape ``(..., 6)``.

    Returns:
        ``(..., 6, 6)`` with rows ``[v; omega]`` (linear velocity of the TCP, then angular velocity).
    """
    frames = fk_frames(q)
    z = frames[..., 1:, :3, 2]  # joint i axis = z of frame i, (..., 6, 3)
    o = frames[..., 1:, :3, 3]
    p = _tool_offset(frames[..., 6, :, :])[..., :3, 3]
    jv = np.cross(z, p[..., None, :] - o)
    return np.concatenate([np.swapaxes(jv, -1, -2), np.swapaxes(z, -1, -2)], axis=-2)


def manipulability(q: FloatArray) -> FloatArray:
    """Yoshikawa manipulability ``sqrt(det(J J^T))`` (= ``|det J|`` = product of singular values).

    It is independent of the reference point (tool length), since moving the point multiplies ``J`` by a
    unimodular matrix.
    """
    j = jacobian(q)
    return np.abs(np.linalg.det(j))


def manipulability_paper(q: FloatArray) -> FloatArray:
    """The paper's manipulability ``C(q) = det(J J^T)`` exactly as printed (no square root).

    This is the square of :func:`manipulability`; the paper's normalised constraint uses it as printed.
    """
    return manipulability(q) ** 2


def _neg_manip(x: FloatArray) -> float:
    return -float(manipulability(x))


def compute_c_max(n_starts: int = 64, seed: int = 0) -> float:
    """Maximum Yoshikawa manipulability over the joint limits (deterministic seeded multi-start L-BFGS-B).

    Args:
        n_starts: Number of uniformly drawn starts inside the limits.
        seed: Seed of the start generator.

    Returns:
        The best value found; :data:`C_MAX` stores it.
    """
    rng = np.random.default_rng(seed)
    starts = rng.uniform(JOINT_LOWER, JOINT_UPPER, size=(n_starts, 6))
    bounds = list(zip(JOINT_LOWER, JOINT_UPPER, strict=True))
    best = 0.0
    for x0 in starts:
        res = minimize(_neg_manip, x0, method="L-BFGS-B", bounds=bounds, options={"ftol": 1e-15, "gtol": 1e-12})
        best = max(best, -float(res.fun))
    return best


#: Maximum Yoshikawa manipulability over the joint limits, from :func:`compute_c_max` (m^3, since the
#: determinant mixes three linear and three angular rows). ``C_MAX ** 2`` normalises the paper's C(q).
#: Attained at theta2 = -58.6 deg, theta3 = -70.7 deg, theta5 = +-90 deg (theta1, theta4, theta6 free).
C_MAX = 0.01933225556420586


# ----------------------------------------------------------------------------------------------------------
# Inverse kinematics
# ----------------------------------------------------------------------------------------------------------


def _wrap(a: FloatArray) -> FloatArray:
    """Wrap angles to ``(-pi, pi]``."""
    return np.pi - np.mod(np.pi - a, _TWO_PI)


def _into_limits(q: FloatArray) -> FloatArray:
    """Shift each angle by a multiple of 2 pi into the joint limits, preferring the value nearest 0."""
    q = _wrap(q)
    for k in (1.0, -1.0):
        shifted = q + k * _TWO_PI
        out = (q < JOINT_LOWER) | (q > JOINT_UPPER)
        ok = (shifted >= JOINT_LOWER) & (shifted <= JOINT_UPPER)
        q = np.where(out & ok, shifted, q)
    return q


def within_limits(q: FloatArray, tol: float = 1e-12) -> BoolArray:
    """Whether every joint of ``q`` (shape ``(..., 6)``) is inside the position limits (and not NaN)."""
    q = np.asarray(q, dtype=np.float64)
    return np.all((q >= JOINT_LOWER - tol) & (q <= JOINT_UPPER + tol), axis=-1)


def _rot_x(a: float) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(th: FloatArray) -> FloatArray:
    c, s = np.cos(th), np.sin(th)
    out = np.zeros(np.shape(th) + (3, 3))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    return out


def _rot_03(q1: FloatArray, q2: FloatArray, q3: FloatArray) -> FloatArray:
    """R_03 = Π RotX(α_{i-1}) RotZ(θ_i + offset_i) over joints 1..3 (rotations only: cheap)."""
    r = _rot_x(MDH_ALPHA[0]) @ _rot_z(q1 + MDH_OFFSET[0])
    r = r @ _rot_x(MDH_ALPHA[1]) @ _rot_z(q2 + MDH_OFFSET[1])
    return r @ _rot_x(MDH_ALPHA[2]) @ _rot_z(q3 + MDH_OFFSET[2])


def ik(pose: FloatArray) -> tuple[FloatArray, BoolArray]:
    """Analytic inverse kinematics of the TCP pose, all 8 branches.

    Args:
        pose: TCP pose(s) in base_link, shape ``(..., 4, 4)``.

    Returns:
        ``(q, valid)``: ``q`` of shape ``(..., 8, 6)`` indexed by branch (module docstring), ``valid`` of
        shape ``(..., 8)``: the branch is reachable (not NaN) and inside the joint limits after shifting
        angles by 2 pi. Unreachable branches are NaN. At a wrist singularity ``theta4 = 0`` is chosen; at a
        shoulder singularity (wrist centre on axis 1) ``theta1 = 0``.
    """
    return _ik_branches(pose, np.arange(N_BRANCHES))


def _ik_branches(pose: FloatArray, bits: FloatArray) -> tuple[FloatArray, BoolArray]:
    """:func:`ik` restricted to the branch indices ``bits`` (shape ``(B,)``): ``(..., B, 6)``, ``(..., B)``."""
    pose = np.asarray(pose, dtype=np.float64)
    r06 = pose[..., :3, :3]
    pw = pose[..., :3, 3] - (WRIST_TO_FLANGE + TOOL_LENGTH) * r06[..., :, 2]
    b_sh = (bits & 1).astype(bool)
    b_el = (bits & 2).astype(bool)
    b_wr = (bits & 4).astype(bool)

    # Shoulder: theta1 from the wrist-centre azimuth; arm plane coordinates (x: horizontal, h: up).
    xw, yw, zw = pw[..., 0:1], pw[..., 1:2], pw[..., 2:3]
    rho = np.hypot(xw, yw)
    az = np.where(rho > _SING_EPS, np.arctan2(yw, xw), 0.0)
    q1 = az + np.where(b_sh, np.pi, 0.0)
    xp = np.where(b_sh, -rho, rho)
    hp = np.broadcast_to(zw - SHOULDER_HEIGHT, xp.shape)

    # Elbow: |p|^2 = L2^2 + L3^2 + 2 L2 L3 cos(theta3) (the +90 deg offset turns sin into cos).
    dd = (xp**2 + hp**2 - UPPER_ARM**2 - FOREARM**2) / (2.0 * UPPER_ARM * FOREARM)
    dd = np.where(np.abs(dd) <= 1.0 + 1e-12, np.clip(dd, -1.0, 1.0), np.nan)
    q3 = np.arccos(dd) * np.where(b_el, -1.0, 1.0)
    # In MDH frame 2 the wrist centre is (L2 + L3 cos q3, L3 sin q3) at angle q2 + 90 deg + phi.
    px2 = UPPER_ARM + FOREARM * np.cos(q3)
    py2 = FOREARM * np.sin(q3)
    q2 = np.arctan2(hp, xp) - np.arctan2(py2, px2) - MDH_OFFSET[1]

    # Wrist: R36 = R03^T R06 = [[., ., c4 s5], [s5 c6, -s5 s6, -c5], [., ., s4 s5]].
    r03 = _rot_03(q1, q2, q3)
    r36 = np.swapaxes(r03, -1, -2) @ r06[..., None, :, :]
    sgn = np.where(b_wr, -1.0, 1.0)
    s5 = sgn * np.hypot(r36[..., 0, 2], r36[..., 2, 2])
    c5 = -r36[..., 1, 2]
    q5 = np.arctan2(s5, c5)
    regular = np.abs(s5) > 1e-9
    ss = np.where(regular, sgn, 1.0)
    q4 = np.where(regular, np.arctan2(ss * r36[..., 2, 2], ss * r36[..., 0, 2]), 0.0)
    q6_reg = np.arctan2(-ss * r36[..., 1, 1], ss * r36[..., 1, 0])
    # Singular wrist (s5 = 0, c5 = +-1) with q4 = 0: R36[0, :2] = [c5 c6, -c5 s6].
    cs = np.sign(c5) + (c5 == 0)
    q6_sing = np.arctan2(-cs * r36[..., 0, 1], cs * r36[..., 0, 0])
    q6 = np.where(regular, q6_reg, q6_sing)

    q = np.stack([q1, q2, q3, q4, q5, q6], axis=-1)
    q = _into_limits(q)
    valid = ~np.any(np.isnan(q), axis=-1) & within_limits(q)
    return q, valid


def ik_branch(pose: FloatArray, branch: int) -> tuple[FloatArray, BoolArray]:
    """One analytic IK branch (0..7, see module docstring): ``(q (..., 6), ok (...))``."""
    if not 0 <= branch < N_BRANCHES:
        raise ValueError(f"branch must be in 0..7, got {branch}")
    q, valid = _ik_branches(pose, np.array([branch]))
    return q[..., 0, :], valid[..., 0]


def branch_of(q: FloatArray) -> FloatArray:
    """IK branch index (0..7) of configuration(s) ``q``; an int array of shape ``q.shape[:-1]``.

    Bit 0: wrist centre behind axis 1 (negative horizontal coordinate in the arm plane); bit 1:
    ``wrap(theta3) < 0``; bit 2: ``wrap(theta5) < 0``.
    """
    q = _as_q(q)
    q3 = _wrap(q[..., 2])
    # Horizontal coordinate of the wrist centre in the arm plane (frame 1 x-z plane).
    ang = q[..., 1] + MDH_OFFSET[1]
    px2 = UPPER_ARM + FOREARM * np.cos(q3)
    py2 = FOREARM * np.sin(q3)
    xp = np.cos(ang) * px2 - np.sin(ang) * py2
    sh = (xp < 0).astype(np.int64)
    el = (q3 < 0).astype(np.int64)
    wr = (_wrap(q[..., 4]) < 0).astype(np.int64)
    return sh | (el << 1) | (wr << 2)


def _nearest_equivalent(q: FloatArray, q_ref: FloatArray) -> FloatArray:
    """Shift each joint of ``q`` by a multiple of 2 pi towards ``q_ref``, staying inside the limits."""
    best = q.copy()
    for k in (-2.0, -1.0, 1.0, 2.0):
        cand = q + k * _TWO_PI
        inside = (cand >= JOINT_LOWER) & (cand <= JOINT_UPPER)
        closer = np.abs(cand - q_ref) < np.abs(best - q_ref)
        best = np.where(inside & closer, cand, best)
    return best


def ik_closest(pose: FloatArray, q_ref: FloatArray) -> tuple[FloatArray, BoolArray]:
    """The valid analytic IK solution nearest (Euclidean in joint space) to ``q_ref``.

    Angles are shifted by multiples of 2 pi towards ``q_ref`` where the limits allow (j6 spans two turns).

    Args:
        pose: TCP pose(s), ``(..., 4, 4)``.
        q_ref: Reference configuration(s), broadcastable to ``(..., 6)``.

    Returns:
        ``(q (..., 6), ok (...))``; where no branch is valid, ``q`` is ``q_ref`` and ``ok`` is False.
    """
    qs, valid = ik(pose)
    q_ref = np.broadcast_to(np.asarray(q_ref, dtype=np.float64), qs.shape[:-2] + (6,))
    qs = _nearest_equivalent(qs, q_ref[..., None, :])
    dist = np.where(valid, np.linalg.norm(qs - q_ref[..., None, :], axis=-1), np.inf)
    idx = np.argmin(dist, axis=-1)
    q = np.take_along_axis(qs, idx[..., None, None], axis=-2)[..., 0, :]
    ok = np.any(valid, axis=-1)
    return np.where(ok[..., None], q, q_ref), ok


def rotation_log(r: FloatArray) -> FloatArray:
    """SO(3) logarithm as a rotation vector, shape ``(..., 3)``; accurate near 0 and near pi."""
    r = np.asarray(r, dtype=np.float64)
    tr = np.trace(r, axis1=-2, axis2=-1)
    cos = np.clip((tr - 1.0) / 2.0, -1.0, 1.0)
    vee = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1)
    sin = 0.5 * np.linalg.norm(vee, axis=-1)
    ang = np.arctan2(sin, cos)
    small = ang < 1e-6
    scale = np.where(small, 0.5 + ang**2 / 12.0, ang / (2.0 * np.where(small, 1.0, np.sin(ang))))
    out = vee * scale[..., None]
    # Near pi the skew part vanishes: take the axis from the symmetric part, sign from vee.
    near_pi = cos < -0.99
    if np.any(near_pi):
        b = (r + np.swapaxes(r, -1, -2)) / 2.0 - cos[..., None, None] * np.eye(3)
        diag = np.diagonal(b, axis1=-2, axis2=-1)
        k = np.argmax(diag, axis=-1)
        col = np.take_along_axis(b, k[..., None, None], axis=-1)[..., 0]
        axis = col / np.linalg.norm(col, axis=-1, keepdims=True)
        sgn = np.sign(np.sum(axis * vee, axis=-1))
        sgn = np.where(sgn == 0, 1.0, sgn)
        out = np.where(near_pi[..., None], axis * (sgn * ang)[..., None], out)
    return out


def pose_error(current: FloatArray, target: FloatArray) -> FloatArray:
    """6-vector error ``[p_t - p_c; log(R_t R_c^T)]`` in base coordinates, shape ``(..., 6)``."""
    dp = target[..., :3, 3] - current[..., :3, 3]
    dr = rotation_log(target[..., :3, :3] @ np.swapaxes(current[..., :3, :3], -1, -2))
    return np.concatenate([dp, dr], axis=-1)


def ik_numeric(
    pose: FloatArray,
    q0: FloatArray,
    max_iter: int = 200,
    tol: float = 1e-10,
    damping: float = 1e-2,
) -> tuple[FloatArray, BoolArray]:
    """Damped-least-squares IK fallback, batched; iterates are clipped to the joint limits.

    Args:
        pose: Target TCP pose(s), ``(..., 4, 4)``.
        q0: Seed configuration(s), broadcastable to ``(..., 6)``.
        max_iter: Iteration cap.
        tol: Convergence threshold on the error norm (m and rad mixed).
        damping: DLS damping ``lambda`` (the step is ``J^T (J J^T + lambda^2 I)^-1 e``).

    Returns:
        ``(q (..., 6), ok (...))``; ``ok`` is True where the error norm dropped below ``tol``.
    """
    pose = np.asarray(pose, dtype=np.float64)
    q = np.array(np.broadcast_to(np.asarray(q0, dtype=np.float64), pose.shape[:-2] + (6,)))
    eye = np.eye(6)
    lam2 = damping**2
    for _ in range(max_iter):
        err = pose_error(fk(q), pose)
        norm = np.linalg.norm(err, axis=-1)
        active = norm >= tol
        if not np.any(active):
            break
        j = jacobian(q)
        # Shrink damping close to the target so the final convergence is quadratic.
        lam = np.minimum(lam2, norm**2)[..., None, None]
        jjt = j @ np.swapaxes(j, -1, -2) + lam * eye
        step = np.swapaxes(j, -1, -2) @ np.linalg.solve(jjt, err[..., None])
        q = np.where(active[..., None], np.clip(q + step[..., 0], JOINT_LOWER, JOINT_UPPER), q)
    ok = np.linalg.norm(pose_error(fk(q), pose), axis=-1) < tol
    return q, ok
