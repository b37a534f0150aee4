"""Conservative bounds on how far the arm's points move for a joint step (the motion-check resolution).

Motion checks sample configurations along an edge so that no point of the arm's collision geometry moves
more than ``max_sweep`` between consecutive samples. Two bounds, both rigorous:

* **global** (:func:`joint_sweep_radii`): a point moves at most ``S = Σ_i r_i |Δq_i|``, with ``r_i`` an upper
  bound on the distance of any arm point from joint ``i``'s frame origin (hence from its axis) over *all*
  configurations. No forward kinematics needed, but ~7× the true displacement on typical task-space edges
  (the joints' contributions are summed although they largely cancel when the tool moves in a line).
* **chord + curvature** (:func:`segment_sweep`), from forward kinematics at both ends of the linear joint
  step ``q_a → q_b``. A point ``p = R(q) u + o(q)`` of a capsule (segment ``s0 s1``, radius ``r``) on one link
  frame is displaced by ``(R_b − R_a) u + Δo``. Writing ``u = s + w`` (``s`` on the segment, ``|w| <= r``),
  the part in ``s`` is affine, so its norm is largest at an end point, and ``|(R_b − R_a) w| <= r ‖R_aᵀR_b − I‖
  = r sqrt(3 − tr R_aᵀR_b)``: the *chord* ``|p(1) − p(0)|`` of every capsule point is at most
  ``max(|Δs0|, |Δs1|) + r sqrt(3 − tr R_aᵀR_b)``. Along the step the point leaves the chord by at most
  ``sup|p̈| / 8``; with constant joint rates, differentiating ``ṗ = Σ_i q̇_i z_i × (p − o_i)`` once more and
  bounding every ``|p − o_i|`` by ``r_i`` gives ``|p̈| <= 3 |Δq|₁ S``. Hence no arm point moves more than

      max over capsules [max(|Δs0|, |Δs1|) + r sqrt(3 − tr R_aᵀR_b)] + (3/8) |Δq|₁ S

  from its position at ``q_a`` during the step. The curvature term is ~10⁻⁵ m at motion-check step
  sizes, so the bound is close to the true largest displacement.

Task-space edges (:mod:`towerbench.robot.ik_compiled`) use the chord bound; joint-space edges, sampled
uniformly without forward kinematics, use the global one.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from towerbench.errors import ConfigError
from towerbench.robot import geometry as geo
from towerbench.robot.fk_compiled import fk_into
from towerbench.robot.kinematics import fk_frames
from towerbench.robot.mdh import MDH_A, MDH_D, TOOL_LENGTH
from towerbench.types import FloatArray

#: Upper bound of the arm's collision radii (m); checked against the robot geometry in the tests.
MAX_LINK_RADIUS = 0.07
#: MDH frame (index into :func:`towerbench.robot.fk_frames`) that carries each arm link; the tool rides on
#: frame 6, offset ``TOOL_LENGTH`` along z6.
LINK_FRAME: dict[str, int] = {"link1": 1, "link2": 2, "link3": 3, "link4": 4, "link5": 5, "link6": 6, "tool": 6}


def joint_sweep_radii() -> FloatArray:
    """Conservative ``r_i``: an upper bound on the distance of any arm point from joint axis ``i``.

    It is the length of the kinematic chain beyond joint ``i`` (MDH offsets, the tool) plus the largest
    collision radius, with 2 cm slack for geometry that extends behind a joint.
    """
    seg = np.hypot(MDH_A, MDH_D)  # offset frame i-1 -> frame i
    # distance beyond joint i: offsets of frames i+1..6 plus the tool
    beyond = np.array([seg[i + 1 :].sum() for i in range(6)]) + TOOL_LENGTH
    return beyond + MAX_LINK_RADIUS + 0.02


def arm_capsules() -> tuple[np.ndarray, ...]:
    """The arm's capsules in MDH frames: ends ``p0``, ``p1``, radius, frame, per-link start offsets."""
    p0, p1, rad, frame, start = [], [], [], [], [0]
    for name in geo.ARM_LINKS:
        shift = np.array([0.0, 0.0, TOOL_LENGTH if name == "tool" else 0.0])
        for prim in geo.LINK_GEOMETRY[name].primitives:
            if not isinstance(prim, geo.Capsule):
                raise ConfigError(f"arm link {name} has a {type(prim).__name__}: only capsules are supported")
            p0.append(np.asarray(prim.p0, float) + shift)
            p1.append(np.asarray(prim.p1, float) + shift)
            rad.append(prim.radius)
            frame.append(LINK_FRAME[name])
        start.append(len(rad))
    return np.array(p0), np.array(p1), np.array(rad), np.array(frame, np.int64), np.array(start, np.int64)


@njit(cache=True)
def sample_geometry_into(
    q: np.ndarray,
    mdh: np.ndarray,
    cp0: np.ndarray,
    cp1: np.ndarray,
    cframe: np.ndarray,
    rr: np.ndarray,
    oo: np.ndarray,
    ends: np.ndarray,
) -> None:
    """Forward kinematics at ``q``: frames into ``rr``/``oo`` (7 frames) and the capsules' end points
    (base frame) into ``ends`` ``(n_capsules, 2, 3)``."""
    fk_into(q, mdh, rr, oo)
    for c in range(cframe.shape[0]):
        f = cframe[c]
        for r in range(3):
            ends[c, 0, r] = rr[f, r, 0] * cp0[c, 0] + rr[f, r, 1] * cp0[c, 1] + rr[f, r, 2] * cp0[c, 2] + oo[f, r]
            ends[c, 1, r] = rr[f, r, 0] * cp1[c, 0] + rr[f, r, 1] * cp1[c, 1] + rr[f, r, 2] * cp1[c, 2] + oo[f, r]


@njit(cache=True)
def segment_sweep(
    qa: np.ndarray,
    qb: np.ndarray,
    ends_a: np.ndarray,
    ends_b: np.ndarray,
    rot_a: np.ndarray,
    rot_b: np.ndarray,
    crad: np.ndarray,
    cframe: np.ndarray,
    radii: np.ndarray,
) -> float:
    """Bound on the displacement of any arm point over the linear joint step ``qa → qb`` (module docstring);
    ``ends_*``/``rot_*`` are :func:`sample_geometry_into`'s end points and frame rotations at each end."""
    l1 = 0.0
    s_glob = 0.0
    for i in range(6):
        dq = abs(qb[i] - qa[i])
        l1 += dq
        s_glob += radii[i] * dq
    best = 0.0
    for c in range(cframe.shape[0]):
        f = cframe[c]
        chord = 0.0
        for e in range(2):
            dx = ends_b[c, e, 0] - ends_a[c, e, 0]
            dy = ends_b[c, e, 1] - ends_a[c, e, 1]
            dz = ends_b[c, e, 2] - ends_a[c, e, 2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if d > chord:
                chord = d
        tr = 0.0  # trace of rot_aᵀ rot_b
        for r in range(3):
            for k in range(3):
                tr += rot_a[f, r, k] * rot_b[f, r, k]
        spin = 3.0 - tr
        if spin > 0.0:
            chord += crad[c] * math.sqrt(spin)
        if chord > best:
            best = chord
    return best + 0.375 * l1 * s_glob


def edge_sweeps(qs: FloatArray, radii: FloatArray | None = None) -> FloatArray:
    """The chord + curvature bound of each step between consecutive rows of ``qs`` (numpy, from
    :func:`towerbench.robot.fk_frames`; the reference of the compiled :func:`segment_sweep`)."""
    qs = np.atleast_2d(np.asarray(qs, float))
    r = joint_sweep_radii() if radii is None else np.asarray(radii, float)
    cp0, cp1, crad, cframe, _ = ARM_CAPSULES
    frames = fk_frames(qs)[:, cframe]  # (n, caps, 4, 4)
    ends = np.stack([np.einsum("ncij,cj->nci", frames[..., :3, :3], e) + frames[..., :3, 3] for e in (cp0, cp1)], 2)
    chord = np.linalg.norm(np.diff(ends, axis=0), axis=-1).max(axis=-1)  # (n-1, caps)
    rot = frames[..., :3, :3]
    tr = np.einsum("ncij,ncij->nc", rot[:-1], rot[1:])
    chord = chord + crad * np.sqrt(np.maximum(3.0 - tr, 0.0))
    dq = np.abs(np.diff(qs, axis=0))
    return chord.max(axis=1) + 0.375 * dq.sum(axis=1) * (dq @ r)


#: The packed capsules (module constant: the geometry is fixed).
ARM_CAPSULES = arm_capsules()
