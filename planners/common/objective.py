"""The multi-constraint node-selection objective of §3.3 of the seed paper.

For each candidate tree node ``i`` and a sample ``x_rand``, the would-be new node is
``X_new,i = steer(x_i, x_rand)``. With ``X_goal`` the tree's target (the goal for the start tree,
the start for the goal tree) and the j ancestors of ``X_new,i`` being the branch root … i:

* position cost ``P = ‖X_new − X_goal‖ + Σ_ancestors ‖X(k) − X_goal‖`` (O(1) per node from the tree's
  cumulative ``sum_goal``);
* optimization (smoothness) cost ``R = Σ_joints (θ_new − θ_parent)²``;
* operability ``M = (C(q_new) + Σ_ancestors C(q(k))) / (j + 1)``, the mean manipulability along the
  branch (O(1) from ``sum_manip`` and ``depth``);
* ``O = P̄ + α·R̄ + (1 − α)·M̄`` minimized over the candidates.

Normalization, where the seed cannot hold as written:

* The seed's ``P̄ = (P − P_min)/(P_max − P_min)`` with ``P_min = Σ_ancestors`` and
  ``P_max = L_step + P_min`` equals ``‖X_new − X_goal‖ / L_step``, which exceeds 1 farther than one step
  from the goal. We keep the seed's per-node subtraction of the ancestor sum and replace the fixed
  denominator ``L_step`` by ``max(L_step, max over the candidates of ‖X_new − X_goal‖)``: a min–max
  style scaling over the candidate set that is guaranteed to lie in [0, 1] and equals the seed's
  formula exactly once every candidate is within ``L_step`` of the goal.
* ``R̄ = R / (6π)`` (``R_min = 0``, ``R_max = 6π`` as in the seed), clipped to [0, 1].
* ``M̄ = 1 − M / C_max`` clipped to [0, 1] (``C_max`` = ``problem.manipulability_max``; clipping
  protects against a C_max estimate that a configuration exceeds).

Joint vectors of the would-be nodes: an exact evaluation needs IK and a Jacobian per candidate per
iteration. We compute ``q`` and ``C`` once for the sample (one IK call per iteration; identity in
joint space) and interpolate linearly, ``q_new,i = q_i + t_i (q_rand − q_i)`` and
``C_new,i = C_i + t_i (C_rand − C_i)`` with ``t_i = min(1, step/‖x_rand − x_i‖)`` — exact for
``q`` in joint space and a first-order approximation in task space. If the sample has no IK solution,
``q_new,i = q_i`` and ``C_new,i = C_i``. The node actually added is then evaluated exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from towerbench.planners.common.tree import Tree

from towerbench.types import FloatArray, State

R_MAX = 6.0 * math.pi


@dataclass
class ObjectiveTerms:
    """Raw and normalized terms for a candidate set (all arrays of the candidates' length).

    Attributes:
        candidates: Tree indices of the candidates.
        x_new: ``(k, dim)`` would-be new nodes.
        P: Position cost (raw).
        R: Smoothness cost (raw, rad²).
        M: Mean manipulability along the would-be branch.
        P_bar: Normalized position cost in [0, 1].
        R_bar: Normalized smoothness cost in [0, 1].
        M_bar: Normalized operability cost in [0, 1].
        O: Total objective.
    """

    candidates: np.ndarray
    x_new: FloatArray
    P: FloatArray
    R: FloatArray
    M: FloatArray
    P_bar: FloatArray
    R_bar: FloatArray
    M_bar: FloatArray
    O: FloatArray  # noqa: E741 (the paper's symbol)


def evaluate(
    tree: Tree,
    candidates: np.ndarray,
    x_rand: State,
    step: float,
    L_step: float,
    alpha: float,
    c_max: float,
    q_rand: FloatArray | None,
    c_rand: float | None,
) -> ObjectiveTerms:
    """Evaluate O for expanding each candidate node toward ``x_rand`` (see the module docstring).

    Args:
        tree: The tree (its ``target`` is X_goal).
        candidates: Node indices to evaluate.
        x_rand: The sample the tree expands toward.
        step: Steering step.
        L_step: The seed's L_step (the floor of P's denominator).
        alpha: Weight α ∈ [0, 1].
        c_max: C_max, the maximum manipulability.
        q_rand: Joint vector of the sample, or None (no IK).
        c_rand: Manipulability of ``q_rand``.
    """
    idx = np.asarray(candidates, dtype=np.int64)
    xi = tree.x[idx]
    diff = np.asarray(x_rand, dtype=float) - xi
    d = np.sqrt(np.einsum("ij,ij->i", diff, diff))
    t = np.minimum(step / np.maximum(d, 1e-300), 1.0)  # = step/d beyond one step, else 1
    x_new = xi + t[:, None] * diff
    g = x_new - tree.target
    dist_goal = np.sqrt(np.einsum("ij,ij->i", g, g))
    P = dist_goal + tree.sum_goal[idx]
    denom = max(float(L_step), float(dist_goal.max(initial=0.0)), 1e-300)
    P_bar = _unit(dist_goal / denom)
    qi = tree.q[idx]
    ci = tree.manip[idx]
    if q_rand is None:
        R = np.zeros(len(idx))
        c_new = ci
    else:
        dq = np.asarray(q_rand, dtype=float) - qi
        R = t * t * np.einsum("ij,ij->i", dq, dq)
        c_new = ci + t * (float(c_rand) - ci)
    M = (c_new + tree.sum_manip[idx]) / (tree.depth[idx] + 2.0)
    R_bar = _unit(R / R_MAX)
    M_bar = _unit(1.0 - M / max(float(c_max), 1e-300))
    O = P_bar + alpha * R_bar + (1.0 - alpha) * M_bar  # noqa: E741
    return ObjectiveTerms(idx, x_new, P, R, M, P_bar, R_bar, M_bar, O)


def _unit(x: FloatArray) -> FloatArray:
    """``np.clip(x, 0, 1)`` through the ufuncs (the same values, without ``clip``'s per-call overhead)."""
    return np.minimum(np.maximum(x, 0.0), 1.0)


def select(
    tree: Tree,
    x_rand: State,
    step: float,
    L_step: float,
    alpha: float,
    c_max: float,
    q_rand: FloatArray | None,
    c_rand: float | None,
    k: int = 0,
    sq: FloatArray | None = None,
) -> int:
    """The node minimizing O among the ``k`` nearest to ``x_rand`` (all nodes for ``k <= 0``).

    Ties go to the lowest objective index (deterministic).
    """
    cand = tree.k_nearest(x_rand, k, sq)
    terms = evaluate(tree, cand, x_rand, step, L_step, alpha, c_max, q_rand, c_rand)
    return int(cand[int(np.argmin(terms.O))])
