"""Swept-motion bounds that let the environments skip provably free stretches of a commanded motion.

A step of the environment is a joint-space motion ``q0 → q1`` checked at the planners' resolution. The
per-link clearances measured at both ends, with bounds on how far each link can move, certify a stretch
next to each end as free, so only the middle has to be checked configuration by configuration.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from towerbench import robot as rb
from towerbench.types import FloatArray
from towerbench.world import World

N_JOINTS = 6
N_LINKS = len(rb.ARM_LINKS)
#: Cap (m) of the self-collision distance used to certify motions free.
SELF_DISTANCE_CAP = 0.1


def _link_extent(name: str) -> float:
    """Largest distance (m) of a point of link ``name``'s collision geometry from its frame origin."""
    ext = 0.0
    for prim in rb.LINK_GEOMETRY[name].primitives:
        if isinstance(prim, rb.Box):
            ext = max(ext, float(np.linalg.norm(prim.center) + np.linalg.norm(prim.half_extents)))
        else:
            ends = max(float(np.linalg.norm(prim.p0)), float(np.linalg.norm(prim.p1)))
            ext = max(ext, ends + float(prim.radius))
    return ext


def link_sweep_radii(slack: float = 0.01) -> FloatArray:
    """``R[k, j]``: bound on how far any point of arm link ``k`` (``ARM_LINKS``) is from joint axis ``j``.

    Link frames are the MDH frames (``tool`` at the TCP); joint ``j`` turns about the z axis of frame
    ``j + 1``, through its origin, so the bound is the chain length from that origin to the link's frame plus
    the link geometry's extent. Joints after a link do not move it (``R = 0``). Over a joint step ``Δq``, no
    point of link ``k`` moves more than ``(R @ |Δq|)[k]``.
    """
    seg = np.hypot(rb.MDH_A, rb.MDH_D)  # seg[m]: frame m -> frame m + 1
    radii = np.zeros((N_LINKS, N_JOINTS))
    for k, name in enumerate(rb.ARM_LINKS):
        frame = min(k + 1, N_JOINTS)  # link1..link6 -> frames 1..6; tool -> frame 6 plus the tool
        extra = rb.TOOL_LENGTH if name == "tool" else 0.0
        for j in range(frame):
            radii[k, j] = seg[j + 1 : frame].sum() + extra + _link_extent(name) + slack
    return radii


def pair_sweep_radii(link_radii: FloatArray, world: World) -> FloatArray:
    """``P[p, j]``: how far joint ``j`` moves self-collision pair ``p``'s links relative to each other.

    Joints before the lower link's frame move both links rigidly (no relative motion); the others move only
    the higher link, by at most ``link_radii`` per radian. Platform links are fixed (frame 0).
    """
    frame_of = {link: min(k + 1, N_JOINTS) for k, link in enumerate(world.arm_links)}
    arm_pos = {link: k for k, link in enumerate(world.arm_links)}
    out = np.zeros((len(world.self_pairs), N_JOINTS))
    for p, (a, b) in enumerate(world.self_pairs):
        fa, fb = frame_of.get(a, 0), frame_of.get(b, 0)
        lo, hi = (a, b) if fa <= fb else (b, a)
        if hi not in arm_pos:  # two fixed links
            continue
        start = frame_of.get(lo, 0)
        out[p, start:] = link_radii[arm_pos[hi], start:]
    return out


def self_distances(world: World, q: FloatArray) -> FloatArray:
    """Distance (m) of each of ``world``'s self-collision pairs at ``q``, capped at :data:`SELF_DISTANCE_CAP`."""
    world.set_joints(q)
    c = world.client
    out = np.full(len(world.self_pairs), SELF_DISTANCE_CAP)
    for k, (a, b) in enumerate(world.self_pairs):
        pts = c.getClosestPoints(world.robot_id, world.robot_id, SELF_DISTANCE_CAP, linkIndexA=a, linkIndexB=b)
        if pts:
            out[k] = min(SELF_DISTANCE_CAP, min(float(p[8]) for p in pts))
    return out


def free_fraction(
    state: Mapping[str, Any], link_sweep: FloatArray, pair_sweep: FloatArray, margin: float, self_margin: float
) -> float:
    """Fraction of the motion (from ``state``'s end) that no arm point can cover to reach a contact.

    Link ``k`` moves at most ``link_sweep[k]`` over the whole motion; against the fixed tower and platform
    that must stay below its clearance minus the margin; a self-collision pair approaches at most by
    ``pair_sweep`` (only the joints between its two links move them relative to each other).

    Args:
        state: A measured state with ``clearances`` (per link, m) and ``self_distances`` (per pair, m).
        link_sweep: Per-link bound on the motion's displacement (m).
        pair_sweep: Per-pair bound on the links' relative displacement (m).
        margin: The world's collision margin to the tower (m).
        self_margin: The world's self-collision margin (m).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        tower = np.where(link_sweep > 0, (state["clearances"] - margin) / link_sweep, np.inf)
        pair = np.where(pair_sweep > 0, (state["self_distances"] - self_margin) / pair_sweep, np.inf)
    frac = np.concatenate([tower, pair])
    return float(frac.min()) if len(frac) else math.inf


def unchecked_span(
    start: Mapping[str, Any],
    end: Mapping[str, Any],
    dq: FloatArray,
    n: int,
    link_radii: FloatArray,
    pair_radii: FloatArray,
    margin: float,
    self_margin: float,
) -> tuple[int, int]:
    """Indices ``first..last`` of the motion's ``n + 1`` configurations that the end states do not certify.

    Configuration ``i`` lies at fraction ``i / n`` of the motion (sweeps grow linearly in joint space).
    ``first > last`` means that nothing needs checking.

    Args:
        start: Measured state at the motion's start (free).
        end: Measured state at its target.
        dq: ``|target − start|`` per joint (rad).
        n: Number of segments of the checked motion.
        link_radii: :func:`link_sweep_radii`.
        pair_radii: :func:`pair_sweep_radii`.
        margin: The world's collision margin to the tower (m).
        self_margin: The world's self-collision margin (m).
    """
    link_sweep, pair_sweep = link_radii @ dq, pair_radii @ dq
    if not link_sweep.any():  # no motion: the target is the (free) start
        return 1, 0
    first = max(1, math.ceil(free_fraction(start, link_sweep, pair_sweep, margin, self_margin) * n))
    last = min(n, n - math.ceil(free_fraction(end, link_sweep, pair_sweep, margin, self_margin) * n))
    return first, last
