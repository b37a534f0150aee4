"""Step motion checks of the tower environments: the fast conservative checker, confirmed by the exact one.

A step of an environment is a joint-space motion ``q0 → q1`` sampled at the planners' resolution
(:meth:`towerbench.problem.PlanningProblem.edge_joints`: no arm point moves more than 2.5 mm between
consecutive configurations). :class:`MotionChecker` finds the first configuration of that motion in
collision under the world's exact checker (:meth:`towerbench.world.World.in_collision`, PyBullet) without
asking PyBullet about most of them:

* every configuration, in order along the motion, goes through the conservative numba checker
  (:class:`towerbench.collision.FastChecker`, ~1.5 µs each), whose sphere cover contains the arm, so a
  configuration it calls free is free for the exact checker too;
* a configuration it flags is re-screened by :class:`towerbench.collision.screen.MotionScreen` with the
  arm's exact capsules instead of the spheres: arm–arm pairs by the fast checker's own capsule test,
  arm–tower and arm–platform pairs by the capsule–primitive distance (a lower bound of PyBullet's), which
  removes most flags due to the cover's ≤ 2 mm inflation;
* only the configurations still flagged are asked of the exact checker, in order, until one is confirmed;
  flags the exact checker rejects are passed over, and the screen resumes after them.

The verdict is therefore the exact checker's — a reported collision is a real one and no real collision is
missed — at the fast checker's cost on the free stretches (``tests/envs/test_env_checker.py`` compares both on
random motions). ``mode="exact"`` asks the exact checker about every configuration (the reference).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from towerbench import robot as rb
from towerbench.collision.distance import LinkClearances
from towerbench.collision.screen import MotionScreen
from towerbench.errors import ConfigError
from towerbench.types import FloatArray
from towerbench.world import World

N_JOINTS = 6
N_LINKS = len(rb.ARM_LINKS)
#: Ways a step's motion can be checked: ``"fast"`` (fast checker, exact confirmation) or ``"exact"`` (every
#: configuration through PyBullet). Both give the same verdict; ``"exact"`` is the slow reference.
COLLISION_MODES = ("fast", "exact")


@dataclasses.dataclass(frozen=True)
class MotionVerdict:
    """Where a checked motion ends.

    Attributes:
        stop: Index of the configuration the arm ends at: the last one when the motion is free, else the
            one before the first configuration in collision (the arm's protective stop).
        collision: Whether a configuration of the motion is in collision (exact checker).
        n_checks: Configurations checked (screened in ``"fast"`` mode, up to the first collision; asked of
            PyBullet in ``"exact"`` mode, all of them).
        n_exact: Configurations asked of the exact (PyBullet) checker.
    """

    stop: int
    collision: bool
    n_checks: int
    n_exact: int


class MotionChecker:
    """The exact checker's verdict on a sampled motion, at the fast checker's cost where it is free.

    Args:
        world: The environment's world (its margins and geometry define what a collision is).
        mode: One of :data:`COLLISION_MODES`.
        clearances: The world's :class:`LinkClearances` to share (built here when ``None``).

    Raises:
        ConfigError: An unknown ``mode``.
    """

    def __init__(self, world: World, mode: str = "fast", clearances: LinkClearances | None = None) -> None:
        if mode not in COLLISION_MODES:
            raise ConfigError(f"unknown collision mode {mode!r}; choose one of {', '.join(COLLISION_MODES)}")
        self.world = world
        self.mode = mode
        # built once per world (a ~0.2 s broadphase grid); the numba kernels come from the on-disk cache
        self.fast = world.fast_checker() if mode == "fast" else None
        self.screen = (
            MotionScreen(self.fast, clearances if clearances is not None else LinkClearances(world))
            if self.fast is not None
            else None
        )

    def warm(self) -> None:
        """Compile (or load from numba's cache) the screen's kernel on a two-row motion (no PyBullet call)."""
        if self.screen is not None:
            qs = np.stack([rb.HOME_Q, rb.HOME_Q]).astype(np.float64)
            self.screen.first_flag(qs, 1)
            self.screen.n_checks = 0

    def in_collision(self, q: FloatArray) -> bool:
        """Whether ``q`` is in collision for the exact checker (asked only when the screen flags it)."""
        if self.screen is not None and self.screen.first_flag(np.asarray(q, float).reshape(1, 6)) < 0:
            return False
        return self.world.in_collision(q)

    def check(self, qs: FloatArray) -> MotionVerdict:
        """Check the motion through the rows of ``qs`` (``qs[0]``, the arm's current configuration, is free).

        Args:
            qs: ``(n, 6)`` configurations along the motion, in order.

        Returns:
            The :class:`MotionVerdict`.
        """
        qs = np.ascontiguousarray(qs, dtype=np.float64)
        last = len(qs) - 1
        if last < 1:
            return MotionVerdict(last, False, 0, 0)
        if self.screen is None:
            hits = np.flatnonzero(self.world.in_collision_batch(qs[1:]))
            if len(hits):
                return MotionVerdict(int(hits[0]), True, last, last)
            return MotionVerdict(last, False, last, last)
        n_exact = 0
        start = 1
        while True:  # in order along the motion: the first confirmed flag is the first collision
            i = self.screen.first_flag(qs, start)
            if i < 0:
                return MotionVerdict(last, False, last, n_exact)
            n_exact += 1
            if self.world.in_collision(qs[i]):
                return MotionVerdict(i - 1, True, i, n_exact)
            start = i + 1
