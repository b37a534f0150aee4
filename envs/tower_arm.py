"""``TowerArm-v0``: reach a query's goal with the tower-climbing robot's arm, inside the lattice tower.

The environment is the benchmark's world seen by a learning agent: the same :class:`towerbench.world.World`
(tower region, robot, collision checker) and the same frozen queries as the planners. One world is built per
environment instance in ``__init__`` and closed in :meth:`TowerArmEnv.close`; ``reset`` only moves the arm.

The pieces live next to this module: reward terms in :mod:`towerbench.envs.rewards`, observation building in
:mod:`towerbench.envs.observation`, the step motion check in :mod:`towerbench.envs.motion` and frames in
:mod:`towerbench.envs.rendering`; the train/test split of the query sets is
:func:`towerbench.queries.model.episode_pool`.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ClosedEnvironmentError, ResetNeeded
from towerbench.envs.motion import COLLISION_MODES, N_JOINTS, N_LINKS, MotionChecker
from towerbench.envs.observation import CLEARANCE_MODES, Measurer, ObservationBounds, step_info
from towerbench.envs.rendering import FrameRenderer, check_frame_size
from towerbench.envs.rewards import REWARD_TYPES, RewardWeights, step_reward

from towerbench import robot as rb
from towerbench.errors import ConfigError, InvalidStateError, QueryError, TowerbenchError
from towerbench.problem import DEFAULT_MAX_SWEEP, PlanningProblem
from towerbench.queries.model import EPISODE_POOLS, Query, episode_pool, load_queries, load_query_file
from towerbench.types import FloatArray
from towerbench.world import World

__all__ = [
    "CLEARANCE_MODES",
    "COLLISION_MODES",
    "CONTROL_MODES",
    "N_JOINTS",
    "N_LINKS",
    "RESET_OPTIONS",
    "REWARD_TYPES",
    "ClosedEnvError",
    "RewardWeights",
    "TowerArmEnv",
    "resolve_queries",
]

CONTROL_MODES = ("joint_velocity", "joint_delta")
#: The keys ``reset(options=...)`` accepts.
RESET_OPTIONS = ("query",)


class ClosedEnvError(TowerbenchError, ClosedEnvironmentError):
    """An environment used after :meth:`TowerArmEnv.close` (its PyBullet world is gone)."""


def resolve_queries(region: int, queries: str | os.PathLike[str] | Sequence[int | Query] | None) -> list[Query]:
    """The episode pool: the region's frozen set, a split of it, some of its indices, or given queries.

    Args:
        region: Region id (the frozen set's).
        queries: ``None``/``"all"``, ``"train"``, ``"test"`` (:func:`towerbench.queries.model.episode_pool`), a
            path to a query file, a sequence of indices into the frozen set, or a sequence of :class:`Query`.

    Raises:
        QueryError: An index out of range or an empty pool.
    """
    if queries is None or (isinstance(queries, str) and queries in EPISODE_POOLS):
        pool = episode_pool(load_queries(region), "all" if queries is None else str(queries))
    elif isinstance(queries, (str, os.PathLike)):
        pool = load_query_file(Path(queries))
    else:
        items = list(queries)
        if all(isinstance(q, Query) for q in items):
            pool = items
        else:
            frozen = load_queries(region)
            pool = []
            for k in items:
                if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= int(k) < len(frozen):
                    raise QueryError(f"query {k!r} is not an index into region {region}'s 0..{len(frozen) - 1}")
                pool.append(frozen[int(k)])
    if not pool:
        raise QueryError(f"no queries to run episodes on (region {region}, queries={queries!r})")
    return pool


def _positive_finite(name: str, value: Any) -> float:
    """``value`` as a float, or a :class:`ConfigError` naming ``name`` unless it is a positive finite number."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{name} must be a positive finite number, got {value!r}")
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


class TowerArmEnv(gym.Env[np.ndarray, np.ndarray]):
    """Move the 6-DOF arm's tool tip to a goal inside an angle-steel lattice tower without touching it.

    ## Description
    The climbing robot stands on a tower leg in one region of the benchmark's tower. Each episode is one
    frozen start/goal query of that region (the planners' queries): the arm starts at the query's start
    joints and must bring its tool tip within ``goal_tolerance`` (1 cm) of the query's goal tool-tip
    position — position only, the query's tool orientation is not required. Every commanded motion is
    collision-checked against the tower, the platform and the arm itself with the world's checker and
    margin, at the planners' resolution: consecutive checked configurations move no arm point more than
    2.5 mm (:meth:`towerbench.problem.PlanningProblem.edge_joints` in joint space), so a motion cannot step
    over a thin flange. The verdict is the exact (PyBullet) checker's; by default
    (``collision="fast"``) the conservative numba checker screens every configuration and PyBullet only
    confirms what it flags (:class:`towerbench.envs.motion.MotionChecker`), which gives the same verdict
    several times faster.

    ## Action Space
    ``Box(-1, 1, (6,), float32)``, one value per joint, clipped to [-1, 1]:

    * ``control_mode="joint_velocity"`` (default): joint velocity ``a × VELOCITY_LIMITS`` held for ``dt``
      (0.05 s), i.e. a step ``Δq = a × VELOCITY_LIMITS × dt`` (at most 0.10–0.15 rad);
    * ``control_mode="joint_delta"``: ``Δq = a × max_delta`` (default 0.05 rad).

    The target ``q + Δq`` is clipped to the joint limits. If the motion to it collides, the arm stops at the
    last collision-free checked configuration (a protective stop). Non-finite actions raise ``ValueError``
    and leave the state unchanged.

    ## Observation Space
    ``Box((23,), float32)``, world frame, SI units:

    =========  =====================================================================  ==================
    index      field                                                                  bounds
    =========  =====================================================================  ==================
    0–5        joint angles q1…q6 (rad)                                               joint limits
    6–8        tool-tip position (m)                                                  shoulder ± reach
    9–11       goal tool-tip position (m)                                             shoulder ± reach
    12–14      goal − tool tip (m)                                                    ± 2 reach
    15–21      clearance of link1…link6, tool to the tower (m, see ``clearance``)     ± clearance_cap
    22         manipulability / C_MAX (Yoshikawa, normalized by the arm's maximum)    [0, 1]
    =========  =====================================================================  ==================

    (reach = 0.7185 m from the shoulder; ``clearance_cap`` defaults to 0.2 m.)

    ## Rewards
    With ``d`` the tool-tip–goal distance before (``d₀``) and after (``d₁``) the step, ``m`` the normalized
    manipulability after it and ``a`` the clipped action (weights: :class:`RewardWeights`):

    * ``reward_type="dense"`` (default): ``10 (d₀ − d₁) + 5·success − 5·collision
      − 0.1·max(0, 1 − m / 0.1) − 0.01·mean(a²)`` — progress toward the goal, a success bonus, a collision
      penalty, a near-singularity penalty and an action cost;
    * ``reward_type="sparse"``: ``1`` on success, ``−1`` on collision, ``0`` otherwise.

    ## Starting State
    The start joints of a query drawn uniformly from the pool with the environment's seeded generator, or the
    query ``reset(options={"query": k})`` (``k`` indexes :attr:`queries`; ``None`` draws one). The pool is
    the region's frozen set, or the ``queries`` argument (``"train"``/``"test"`` split off every fourth query
    for held-out evaluation). ``"query"`` is the only option (:data:`RESET_OPTIONS`); any other key raises
    :class:`towerbench.errors.ConfigError`. The region, margin and pool are fixed when the world is built:
    to change them, make a new environment.

    ## Episode End
    * Termination: the tool tip is within ``goal_tolerance`` of the goal (``terminate_on_success``), or the
      commanded motion collided (``terminate_on_collision``).
    * Truncation: ``max_episode_steps`` steps (200 by default, 10 s at ``dt = 0.05``) through Gymnasium's
      ``TimeLimit`` wrapper: pass ``gym.make("TowerArm-v0", max_episode_steps=N)``.

    After :meth:`close`, ``reset``, ``step``, ``render`` and :meth:`planning_problem` raise
    :class:`ClosedEnvError` (a :class:`gymnasium.error.ClosedEnvironmentError`); ``close`` may be called again.

    ## Arguments
    ``gym.make("TowerArm-v0", region=2, control_mode="joint_velocity", reward_type="dense", margin=0.005,
    render_mode=None, max_episode_steps=200)`` and, passed to the constructor:

    * ``region``: region id or name (1, 2, 3);
    * ``control_mode``: ``"joint_velocity"`` or ``"joint_delta"`` (scaled by ``dt`` or ``max_delta``);
    * ``reward_type``: ``"dense"`` or ``"sparse"``; ``reward_weights``: a mapping overriding
      :class:`RewardWeights` fields (finite, ≥ 0);
    * ``margin``: collision margin to the tower (m), as in the benchmark;
    * ``collision``: ``"fast"`` (default: fast checker, PyBullet confirms its flags) or ``"exact"`` (PyBullet
      for every configuration; the same verdicts, slower — a reference);
    * ``clearance``: how observation indices 15–21 are computed. ``"fast"`` (default): the compiled
      distance from each link's capsules to the tower primitives
      (:class:`towerbench.collision.distance.LinkClearances`), a lower bound of PyBullet's closest-point
      distance that is at most ~1 mm low (cylinders are padded to contain PyBullet's); ``"exact"``:
      PyBullet's ``getClosestPoints`` per link (~10× slower per step). Collision verdicts never use it;
    * ``queries``: ``None`` (all), ``"train"``, ``"test"``, indices, :class:`Query` objects or a query file;
    * ``dt`` (s), ``max_delta`` (rad), ``goal_tolerance`` (m), ``clearance_cap`` (m): positive and finite;
      ``terminate_on_success``, ``terminate_on_collision``;
    * ``render_mode``: ``"rgb_array"`` returns an ``(height, width, 3)`` uint8 TinyRenderer image (no display
      needed; the goal is a red sphere); ``"human"`` shows the frames in a matplotlib window at every step.
      Without a display ``"human"`` logs a warning once and only keeps the latest frame in
      :attr:`last_frame`; ``width`` and ``height`` (pixels, positive integers; default 320 × 240).

    Invalid arguments raise :class:`towerbench.errors.ConfigError` naming the argument, before the world is
    built. :meth:`planning_problem` returns the episode's :class:`towerbench.problem.PlanningProblem` over
    the same world, so a planner can solve what the agent faces.

    ## Info
    A fresh dict every ``reset`` and ``step``: ``is_success``, ``collision``, ``distance`` (m), ``clearance``
    (smallest link clearance, m), ``link_clearances`` (array, m), ``manipulability`` (normalized),
    ``query`` (pool index), ``query_id`` (the query's id), ``n_checks`` (configurations of the step's
    motion checked), ``n_exact_checks`` (of those, asked of PyBullet; 0 after ``reset``).

    ## Version History
    * v0: initial version. Within v0, the link clearances (indices 15–21) became the compiled capsule
      distance by default (``clearance="fast"``, ≤ 1 mm below the former PyBullet values, which
      ``clearance="exact"`` still gives); seeded rollouts made before that differ by those amounts.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"], "render_fps": 20}

    def __init__(
        self,
        region: int | str = 2,
        control_mode: str = "joint_velocity",
        reward_type: str = "dense",
        margin: float = 0.005,
        render_mode: str | None = None,
        queries: str | os.PathLike[str] | Sequence[int | Query] | None = None,
        collision: str = "fast",
        clearance: str = "fast",
        dt: float = 0.05,
        max_delta: float = 0.05,
        goal_tolerance: float = 0.01,
        clearance_cap: float = 0.2,
        terminate_on_success: bool = True,
        terminate_on_collision: bool = True,
        reward_weights: Mapping[str, float] | None = None,
        width: int = 320,
        height: int = 240,
    ) -> None:
        self._closed = False
        if control_mode not in CONTROL_MODES:
            raise ConfigError(f"unknown control_mode {control_mode!r}; choose one of {CONTROL_MODES}")
        if reward_type not in REWARD_TYPES:
            raise ConfigError(f"unknown reward_type {reward_type!r}; choose one of {REWARD_TYPES}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"unknown render_mode {render_mode!r}; choose one of {self.metadata['render_modes']}")
        if collision not in COLLISION_MODES:
            raise ConfigError(f"unknown collision {collision!r}; choose one of {COLLISION_MODES}")
        if clearance not in CLEARANCE_MODES:
            raise ConfigError(f"unknown clearance {clearance!r}; choose one of {CLEARANCE_MODES}")
        self.dt = _positive_finite("dt", dt)
        self.max_delta = _positive_finite("max_delta", max_delta)
        self.goal_tolerance = _positive_finite("goal_tolerance", goal_tolerance)
        self.clearance_cap = _positive_finite("clearance_cap", clearance_cap)
        self.weights = RewardWeights.from_mapping(reward_weights)
        self.control_mode = control_mode
        self.reward_type = reward_type
        self.render_mode = render_mode
        self.terminate_on_success = bool(terminate_on_success)
        self.terminate_on_collision = bool(terminate_on_collision)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}
        if control_mode == "joint_velocity":
            self._step_scale = np.asarray(rb.VELOCITY_LIMITS, float) * self.dt
        else:
            self._step_scale = np.full(N_JOINTS, self.max_delta)
        # checked before the world exists: a bad size fails fast and opens no PyBullet client
        self.width, self.height = check_frame_size(width, height)

        self.world = World(region, margin=margin)
        try:
            self.queries: list[Query] = resolve_queries(self.world.region.id, queries)
        except Exception:
            self.world.close()
            raise
        self._bounds = ObservationBounds.for_world(self.world, self.clearance_cap)
        self._renderer = FrameRenderer(self.world, self.width, self.height)
        self.collision = collision
        self.clearance = clearance
        self._measurer = Measurer(self.world, self.clearance_cap, clearance)
        self._checker = MotionChecker(self.world, collision, self._measurer.fast)
        # compile (or load from numba's cache) the step's kernels now, not in the first timed step
        self._measurer.warm()
        self._checker.warm()

        self.action_space = spaces.Box(-1.0, 1.0, shape=(N_JOINTS,), dtype=np.float32)
        self.observation_space = self._make_observation_space()

        self._q: FloatArray | None = None
        self._query_index = -1
        self._query: Query | None = None
        self._problem: PlanningProblem | None = None
        self._goal = np.zeros(3)
        self._state: dict[str, Any] = {}
        self.last_frame: np.ndarray | None = None

    # ------------------------------------------------------------------ spaces and observations
    def _make_observation_space(self) -> spaces.Space[Any]:
        return self._bounds.box_space()

    def _measure(self, q: FloatArray) -> dict[str, Any]:
        """Everything observed at ``q`` (fresh arrays; see :class:`towerbench.envs.observation.Measurer`)."""
        return self._measurer(q, self._goal)

    def _observation(self) -> Any:
        return self._bounds.box_observation(self._state, self._goal)

    def _info(self, collision: bool, n_checks: int, n_exact: int) -> dict[str, Any]:
        query_id = int(self._query.id) if self._query is not None else -1
        info = step_info(self._state, self.goal_tolerance, collision, n_checks, self._query_index, query_id)
        info["n_exact_checks"] = int(n_exact)
        return info

    def _require_open(self, method: str) -> None:
        if self._closed:
            raise ClosedEnvError(f"{method}() called on a closed {type(self).__name__}; make a new environment")

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Start an episode at a query's start joints (random under the seed, or ``options["query"]``).

        Raises:
            ClosedEnvError: After :meth:`close`.
            ConfigError: ``options`` not a mapping, or a key other than :data:`RESET_OPTIONS`.
            QueryError: ``options["query"]`` not an index into :attr:`queries`.
            InvalidStateError: The query's start is in collision.
        """
        self._require_open("reset")
        k = self._query_option(options)
        super().reset(seed=seed)
        if k is None:
            k = int(self.np_random.integers(len(self.queries)))
        query = self.queries[k]
        problem = PlanningProblem(self.world, query, "joint")
        q0 = np.clip(problem.start, self._bounds.lower, self._bounds.upper)
        if self._checker.in_collision(q0):
            raise InvalidStateError("start", "collision", f"query {query.name or query.id} starts in collision")
        self._query_index, self._query, self._problem = k, query, problem
        self._goal = np.asarray(query.goal_position, float).copy()
        self._q = q0
        self._state = self._measure(q0)
        if self.render_mode == "human":
            self._render_human()
        return self._observation(), self._info(False, 1, 0)

    def _query_option(self, options: Mapping[str, Any] | None) -> int | None:
        """The pool index asked for by ``reset(options=...)`` (``None``: draw one), validated."""
        if options is None:
            return None
        if not isinstance(options, Mapping):
            raise ConfigError(f"reset options must be a dict, got {options!r}")
        unknown = sorted(str(key) for key in options if key not in RESET_OPTIONS)
        if unknown:
            why = (
                "; the region is fixed when the world is built: make a new env, "
                f"gym.make({self.spec.id if self.spec else 'TowerArm-v0'!r}, region=...)"
                if "region" in unknown
                else ""
            )
            raise ConfigError(f"unknown reset option(s) {unknown}; supported: {', '.join(RESET_OPTIONS)}{why}")
        k = options.get("query")
        if k is None:
            return None
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= int(k) < len(self.queries):
            raise QueryError(f"options['query']={k!r} is not an index into this env's {len(self.queries)} queries")
        return int(k)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Move by the scaled action, stopping before a collision; see the class docstring.

        Raises:
            ClosedEnvError: After :meth:`close`.
            ResetNeeded: Before the first :meth:`reset`.
            ValueError: An action of the wrong shape or with a non-finite value (the state is unchanged).
        """
        self._require_open("step")
        if self._q is None or self._problem is None:
            raise ResetNeeded("call reset() before step()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (N_JOINTS,):
            raise ValueError(f"action must have shape ({N_JOINTS},), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a.tolist()}")
        a = np.clip(a, -1.0, 1.0)
        q0 = self._q
        target = np.clip(q0 + a * self._step_scale, self._bounds.lower, self._bounds.upper)
        d0 = self._state["distance"]
        state = self._move(q0, target)
        self._q = state["q"]
        self._state = state
        info = self._info(state["collision"], state["n_checks"], state["n_exact"])
        reward = step_reward(self.reward_type, self.weights, d0, a, info)
        terminated = bool(
            (self.terminate_on_success and info["is_success"]) or (self.terminate_on_collision and info["collision"])
        )
        if self.render_mode == "human":
            self._render_human()
        return self._observation(), reward, terminated, False, info

    def _move(self, q0: FloatArray, target: FloatArray) -> dict[str, Any]:
        """Check the joint-space motion q0→target; return the measured state where the arm ends.

        The motion is sampled as the planners sample an edge (configurations at most 2.5 mm of arm motion
        apart, :meth:`PlanningProblem.edge_joints`) and checked by :class:`MotionChecker`: the exact
        checker's verdict. A collision stops the arm at the last free configuration before it.
        """
        assert self._problem is not None
        qs = self._problem.edge_joints(q0, target, DEFAULT_MAX_SWEEP)
        assert qs is not None  # joint-space edges always exist
        verdict = self._checker.check(qs)
        state = self._measure(qs[verdict.stop] if verdict.collision else target)
        state.update(collision=verdict.collision, n_checks=verdict.n_checks, n_exact=verdict.n_exact)
        return state

    # ------------------------------------------------------------------ planning
    def planning_problem(self, space: str = "task", from_current: bool = False) -> PlanningProblem:
        """The current episode as a :class:`PlanningProblem` over this env's world.

        Args:
            space: ``"task"`` or ``"joint"``.
            from_current: Start from the arm's current joints instead of the query's start (joint space
                only: task-space states carry the query's fixed tool orientation, which the arm has left).

        Raises:
            ClosedEnvError: After :meth:`close`. ResetNeeded: No episode yet. ConfigError: ``from_current``
                in task space.
        """
        self._require_open("planning_problem")
        if self._query is None or self._q is None:
            raise ResetNeeded("call reset() before planning_problem()")
        query = self._query
        if from_current:
            if space != "joint":
                raise ConfigError("from_current=True needs space='joint'")
            query = dataclasses.replace(
                query, start_joints=self._q.copy(), start_position=self.world.ee_position(self._q)
            )
        return PlanningProblem(self.world, query, space)

    @property
    def joints(self) -> FloatArray:
        """The arm's current joint vector (a copy)."""
        if self._q is None:
            raise ResetNeeded("call reset() first")
        return self._q.copy()

    @property
    def goal(self) -> FloatArray:
        """The current goal tool-tip position (world frame, m; a copy)."""
        return self._goal.copy()

    # ------------------------------------------------------------------ rendering
    def _frame(self) -> np.ndarray:
        if self._q is None:
            raise ResetNeeded("call reset() before render()")
        return self._renderer.frame(self._q, self._state["tip"], self._goal)

    def render(self) -> np.ndarray | None:
        """An RGB frame (``rgb_array``), or show it (``human``); ``None`` without a render mode.

        Raises:
            ClosedEnvError: After :meth:`close`. ResetNeeded: Before the first :meth:`reset`.
        """
        self._require_open("render")
        if self.render_mode == "rgb_array":
            return self._frame()
        if self.render_mode == "human":
            self._render_human()
        return None

    def _render_human(self) -> None:
        frame = self._frame()
        self.last_frame = frame
        self._renderer.show(frame, self.metadata["render_fps"])

    def close(self) -> None:
        """Close the viewer and the world's PyBullet client (idempotent); the env is unusable afterwards."""
        renderer = getattr(self, "_renderer", None)
        if renderer is not None:
            renderer.close()
        world = getattr(self, "world", None)
        if world is not None:
            world.close()
        self._closed = True
        super().close()
