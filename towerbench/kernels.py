"""The compiled (numba) kernels behind the problem API, and their warm-up outside any timed trial.

Every kernel is ``cache=True``: the first process on a machine compiles it (seconds each, ~tens of
seconds in all), later processes load it from numba's cache. Either way the first call pays, so a
benchmark calls :func:`warm_up` once per process before its first timed trial: it calls each kernel
through the same Python entry points the problem uses (:class:`~towerbench.collision.FastChecker`,
:class:`~towerbench.robot.ik_compiled.TaskEdge`, :class:`~towerbench.robot.task_free_compiled.TaskFreeEdge`,
:func:`~towerbench.robot.ik_compiled.ik_branch_compiled`,
:func:`~towerbench.robot.fk_compiled.manipulability_compiled`) on tiny inputs of the real dtypes and
layouts, so a later real call finds its signature compiled and never compiles again.

Numpy and numba only: no PyBullet, no world, so worker processes and planners may import it.
"""

from __future__ import annotations

import logging
import time
from types import ModuleType

import numpy as np
from numba.core.dispatcher import Dispatcher

from towerbench.collision import compiled as collision_compiled
from towerbench.collision import distance as collision_distance
from towerbench.collision import screen as collision_screen
from towerbench.collision.fast import FastChecker, SceneData
from towerbench.robot import fk_compiled, ik_compiled, sweep, task_free_compiled
from towerbench.robot.fk_compiled import manipulability_compiled
from towerbench.robot.ik_compiled import TaskEdge, ik_branch_compiled
from towerbench.robot.kinematics import branch_of, fk
from towerbench.robot.mdh import HOME_Q
from towerbench.robot.sweep import joint_sweep_radii
from towerbench.robot.task_free_compiled import TaskFreeEdge, tilted_rotation
from towerbench.tower.primitives import Box, Cylinder

log = logging.getLogger(__name__)

#: The modules that define the kernels :func:`warm_up` covers.
KERNEL_MODULES: tuple[ModuleType, ...] = (collision_compiled, fk_compiled, sweep, ik_compiled, task_free_compiled)
KERNEL_MODULES += (collision_distance, collision_screen)  # the environments' clearances and motion screen


def dispatchers() -> dict[str, Dispatcher]:
    """Every numba dispatcher of :data:`KERNEL_MODULES`, keyed ``"module:function"``.

    Kernels declared ``inline="always"`` are included; they are inlined into their callers and never
    gain a signature of their own.
    """
    out: dict[str, Dispatcher] = {}
    for mod in KERNEL_MODULES:
        for name, obj in vars(mod).items():
            if isinstance(obj, Dispatcher) and obj.__module__ == mod.__name__:
                out[f"{mod.__name__}:{name}"] = obj
    return out


def _tiny_scene() -> SceneData:
    """One box and one cylinder (both primitive kinds), arm base at the origin."""
    box = Box("warm/box", "leg", "warm_box", (0.3, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0), (0.02, 0.02, 0.02))
    cyl = Cylinder("warm/cyl", "bolt_shank", "warm_cyl", (-0.3, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0), 0.01, 0.05)
    return SceneData([box, cyl], np.eye(4))


def warm_up() -> float:
    """Compile (or load from numba's cache) every kernel the problem API reaches; returns the seconds spent.

    Idempotent: a second call in the same process only runs the tiny calls (milliseconds).
    """
    t0 = time.perf_counter()
    # the fast checker: grid fill (constructor), batch, edge, distance and sphere FK kernels
    checker = FastChecker(_tiny_scene())
    qs = np.stack([HOME_Q, HOME_Q + 0.01, HOME_Q + 0.02])
    checker.in_collision_batch(qs)
    checker.edge_free(qs)
    checker.min_distance_batch(qs)
    checker.sphere_centers(qs[0])
    # the environments' link clearances, tool tip and two-stage motion screen
    clearances = collision_distance.LinkClearances(_tiny_scene())
    clearances(qs[0])
    clearances.batch(qs)
    clearances.tool_tip(qs[0])
    clearances.observe(qs[0])
    collision_screen.MotionScreen(checker, clearances).first_flag(qs, 1)
    # task-space IK and edges, through the same calls :class:`towerbench.problem.PlanningProblem` makes
    tcp = fk(HOME_Q)
    branch = int(branch_of(HOME_Q))
    edge = TaskEdge(tcp[:3, :3], np.eye(4), branch, joint_sweep_radii())
    a = tcp[:3, 3].copy()
    b = a + np.array([0.0, 0.0, 0.01])
    edge.ik(a)
    t, coarse, _ = edge.coarse(a, b, 0.0025)
    edge.refine(a, b, t, coarse, 0.0025)
    edge.joints(a, b, 0.0025)
    # the task_free space's edges (5-D states: position and the tilt of the tool axis times its lever)
    free = TaskFreeEdge(tcp[:3, :3], np.eye(4), branch, joint_sweep_radii())
    a5, b5 = np.r_[a, 0.0, 0.0], np.r_[b, 0.01, -0.01]
    free.ik(a5)
    free.ik_batch(np.stack([a5, b5]))
    t, coarse, _ = free.coarse(a5, b5, 0.0025)
    free.refine(a5, b5, t, coarse, 0.0025)
    free.joints(a5, b5, 0.0025)
    free.joints(a5, b5, 0.0025, coarse[0])
    tilted_rotation(tcp[:3, :3], 0.01, 0.0)
    ik_branch_compiled(tcp[None], branch)
    manipulability_compiled(HOME_Q)
    elapsed = time.perf_counter() - t0
    log.info("compiled kernels ready in %.2f s", elapsed)
    return elapsed
