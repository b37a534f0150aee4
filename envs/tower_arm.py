"""``TowerArm-v0``: reach a query's goal with the tower-climbing robot's arm, inside the lattice tower.

The environment is the benchmark's world seen by a learning agent: the same :class:`towerbench.world.World`
(tower region, robot, collision checker) and the same frozen queries as the planners. One world is built per
environment instance in ``__init__`` and closed in :meth:`TowerArmEnv.close`; ``reset`` only moves the arm.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from towerbench import robot as rb
from towerbench.errors import ConfigError, InvalidStateError, QueryError
from towerbench.problem import DEFAULT_MAX_SWEEP, PlanningProblem, arm_reach
from towerbench.queries import Query, load_queries, load_query_file
from towerbench.types import FloatArray
from towerbench.world import World

log = logging.getLogger(__name__)

CONTROL_MODES = ("joint_velocity", "joint_delta")
REWARD_TYPES = ("dense", "sparse")
N_JOINTS = 6
N_LINKS = len(rb.ARM_LINKS)
#: Every ``HELD_OUT_EVERY``-th query (ids 3, 7, 11, …) is held out for evaluation (``queries="test"``).
HELD_OUT_EVERY = 4
#: Cap (m) of the self-collision distance used to certify motions free.
SELF_DISTANCE_CAP = 0.1


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see the ``Rewards`` section of :class:`TowerArmEnv`).

    Attributes:
        progress: Reward per metre the tool tip gets closer to the goal (dense).
        success: Bonus when the goal is reached (dense; the sparse reward is 1).
        collision: Penalty when the commanded motion hits the tower or the robot itself (sparse: 1).
        singularity: Largest per-step penalty near a singularity (dense).
        singularity_threshold: Normalized manipulability below which the singularity penalty grows linearly.
        action: Weight of the mean squared action (dense).
    """

    progress: float = 10.0
    success: float = 5.0
    collision: float = 5.0
    singularity: float = 0.1
    singularity_threshold: float = 0.1
    action: float = 0.01


def split_queries(queries: Sequence[Query], split: str) -> list[Query]:
    """The ``"train"``, ``"test"`` (held-out) or ``"all"`` part of a query set.

    Queries at positions 3, 7, 11, … (every fourth) are held out; a set of fewer than four keeps its last
    query held out, and a one-query set uses that query for both parts.
    """
    qs = list(queries)
    if split == "all":
        return qs
    held = set(range(HELD_OUT_EVERY - 1, len(qs), HELD_OUT_EVERY)) or {len(qs) - 1}
    if split == "test":
        return [q for i, q in enumerate(qs) if i in held]
    if split == "train":
        return [q for i, q in enumerate(qs) if i not in held] or qs
    raise ConfigError(f"unknown query split {split!r}; choose 'all', 'train' or 'test'")


def resolve_queries(
    region: int, queries: str | os.PathLike[str] | Sequence[int | Query] | None
) -> list[Query]:
    """The episode pool: the region's frozen set, a split of it, some of its indices, or given queries.

    Args:
        region: Region id (the frozen set's).
        queries: ``None``/``"all"``, ``"train"``, ``"test"``, a path to a query file, a sequence of indices
            into the frozen set, or a sequence of :class:`Query`.

    Raises:
        QueryError: An index out of range or an empty pool.
    """
    if queries is None or (isinstance(queries, str) and queries in ("all", "train", "test")):
        pool = split_queries(load_queries(region), "all" if queries is None else str(queries))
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
                if (
                    isinstance(k, bool)
                    or not isinstance(k, (int, np.integer))
                    or not 0 <= int(k) < len(frozen)
                ):
                    raise QueryError(
                        f"query {k!r} is not an index into region {region}'s 0..{len(frozen) - 1}"
                    )
                pool.append(frozen[int(k)])
    if not pool:
        raise QueryError(f"no queries to run episodes on (region {region}, queries={queries!r})")
    return pool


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


def _has_display() -> bool:
    """Whether a window can be opened (an interactive matplotlib backend and, on Linux, a display)."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return False
    import matplotlib
    from matplotlib import rcsetup

    backend = str(matplotlib.rcParams["backend"]).lower()
    return backend not in {b.lower() for b in rcsetup.non_interactive_bk}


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
    over a thin flange.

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
    15–21      signed clearance of link1…link6, tool to the tower (m), capped         ± clearance_cap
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
    query ``options={"query": k}`` (``k`` indexes :attr:`queries`). The pool is the region's frozen set,
    or the ``queries`` argument (``"train"``/``"test"`` split off every fourth query for held-out evaluation).

    ## Episode End
    * Termination: the tool tip is within ``goal_tolerance`` of the goal (``terminate_on_success``), or the
      commanded motion collided (``terminate_on_collision``).
    * Truncation: ``max_episode_steps`` steps (200 by default, 10 s at ``dt = 0.05``) through Gymnasium's
      ``TimeLimit`` wrapper: pass ``gym.make("TowerArm-v0", max_episode_steps=N)``.

    ``info`` (a fresh dict every step): ``is_success``, ``collision``, ``distance`` (m), ``clearance``
    (smallest link clearance, m), ``link_clearances`` (array, m), ``manipulability`` (normalized),
    ``query`` (pool index), ``query_id`` (the query's id), ``n_checks`` (configurations checked).

    ## Arguments
    ``gym.make("TowerArm-v0", region=2, control_mode="joint_velocity", reward_type="dense", margin=0.005,
    render_mode=None, max_episode_steps=200)`` and, passed to the constructor:

    * ``region``: region id or name (1, 2, 3);
    * ``control_mode``: ``"joint_velocity"`` or ``"joint_delta"`` (scaled by ``dt`` or ``max_delta``);
    * ``reward_type``: ``"dense"`` or ``"sparse"``; ``reward_weights``: a mapping overriding
      :class:`RewardWeights` fields;
    * ``margin``: collision margin to the tower (m), as in the benchmark;
    * ``queries``: ``None`` (all), ``"train"``, ``"test"``, indices, :class:`Query` objects or a query file;
    * ``goal_tolerance`` (m), ``clearance_cap`` (m), ``terminate_on_success``, ``terminate_on_collision``;
    * ``render_mode``: ``"rgb_array"`` returns an ``(height, width, 3)`` uint8 TinyRenderer image (no display
      needed; the goal is a red sphere); ``"human"`` shows the frames in a matplotlib window at every step.
      Without a display ``"human"`` logs a warning once and only keeps the latest frame in
      :attr:`last_frame`.

    :meth:`planning_problem` returns the episode's :class:`towerbench.problem.PlanningProblem` over the same
    world, so a planner can solve what the agent faces.

    ## Version History
    * v0: initial version.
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
        if control_mode not in CONTROL_MODES:
            raise ConfigError(f"unknown control_mode {control_mode!r}; choose one of {CONTROL_MODES}")
        if reward_type not in REWARD_TYPES:
            raise ConfigError(f"unknown reward_type {reward_type!r}; choose one of {REWARD_TYPES}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(
                f"unknown render_mode {render_mode!r}; choose one of {self.metadata['render_modes']}"
            )
        for name, value in (
            ("dt", dt),
            ("max_delta", max_delta),
            ("goal_tolerance", goal_tolerance),
            ("clearance_cap", clearance_cap),
        ):
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be a positive finite number, got {value}")
        try:
            self.weights = RewardWeights(**dict(reward_weights or {}))
        except TypeError as err:
            raise ConfigError(f"bad reward_weights {reward_weights!r}: {err}") from err
        self.control_mode = control_mode
        self.reward_type = reward_type
        self.render_mode = render_mode
        self.dt = float(dt)
        self.max_delta = float(max_delta)
        self.goal_tolerance = float(goal_tolerance)
        self.clearance_cap = float(clearance_cap)
        self.terminate_on_success = bool(terminate_on_success)
        self.terminate_on_collision = bool(terminate_on_collision)
        self.width, self.height = int(width), int(height)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}
        if control_mode == "joint_velocity":
            self._step_scale = np.asarray(rb.VELOCITY_LIMITS, float) * self.dt
        else:
            self._step_scale = np.full(N_JOINTS, self.max_delta)

        self.world = World(region, margin=margin)
        try:
            self.queries: list[Query] = resolve_queries(self.world.region.id, queries)
        except Exception:
            self.world.close()
            raise
        self._lower = np.asarray(rb.JOINT_LOWER, float)
        self._upper = np.asarray(rb.JOINT_UPPER, float)
        base = self.world.base_pose
        self._shoulder = base[:3, :3] @ np.array([0.0, 0.0, rb.MDH_D[0]]) + base[:3, 3]
        reach = arm_reach() + 0.01
        self._pos_low, self._pos_high = self._shoulder - reach, self._shoulder + reach
        self._rel_high = np.full(3, 2 * reach)
        self._link_radii = link_sweep_radii()
        self._pair_radii = pair_sweep_radii(self._link_radii, self.world)

        self.action_space = spaces.Box(-1.0, 1.0, shape=(N_JOINTS,), dtype=np.float32)
        self.observation_space = self._make_observation_space()

        self._q: FloatArray | None = None
        self._query_index = -1
        self._query: Query | None = None
        self._problem: PlanningProblem | None = None
        self._goal = np.zeros(3)
        self._state: dict[str, Any] = {}
        self._goal_marker: int | None = None
        self._viewer: Any = None
        self.last_frame: np.ndarray | None = None

    # ------------------------------------------------------------------ spaces
    def _make_observation_space(self) -> spaces.Space[Any]:
        cap = self.clearance_cap
        low = np.concatenate(
            [self._lower, self._pos_low, self._pos_low, -self._rel_high, np.full(N_LINKS, -cap), [0.0]]
        )
        high = np.concatenate(
            [self._upper, self._pos_high, self._pos_high, self._rel_high, np.full(N_LINKS, cap), [1.0]]
        )
        return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)

    # ------------------------------------------------------------------ state → observation
    def _measure(self, q: FloatArray) -> dict[str, Any]:
        """Everything observed at ``q`` (fresh arrays)."""
        tip = self.world.ee_position(q)
        clear = self.world.link_clearances(q, max_distance=self.clearance_cap)
        manip = float(np.clip(rb.manipulability(q) / rb.C_MAX, 0.0, 1.0))
        return {
            "q": np.array(q, float),
            "tip": np.asarray(tip, float).copy(),
            "clearances": np.clip(clear, -self.clearance_cap, self.clearance_cap),
            "manipulability": manip,
            "distance": float(np.linalg.norm(tip - self._goal)),
            "self_distances": self._self_distances(q),
        }

    def _observation(self) -> Any:
        s = self._state
        tip = np.clip(s["tip"], self._pos_low, self._pos_high)
        goal = np.clip(self._goal, self._pos_low, self._pos_high)
        rel = np.clip(self._goal - s["tip"], -self._rel_high, self._rel_high)
        obs = np.concatenate([s["q"], tip, goal, rel, s["clearances"], [s["manipulability"]]])
        return obs.astype(np.float32)

    def _info(self, collision: bool, n_checks: int) -> dict[str, Any]:
        s = self._state
        return {
            "is_success": bool(s["distance"] <= self.goal_tolerance),
            "collision": bool(collision),
            "distance": float(s["distance"]),
            "clearance": float(s["clearances"].min()),
            "link_clearances": s["clearances"].copy(),
            "manipulability": float(s["manipulability"]),
            "query": int(self._query_index),
            "query_id": int(self._query.id) if self._query is not None else -1,
            "n_checks": int(n_checks),
        }

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode at a query's start joints (random under the seed, or ``options["query"]``)."""
        super().reset(seed=seed)
        options = options or {}
        if "query" in options and options["query"] is not None:
            k = options["query"]
            if (
                isinstance(k, bool)
                or not isinstance(k, (int, np.integer))
                or not 0 <= int(k) < len(self.queries)
            ):
                raise QueryError(
                    f"options['query']={k!r} is not an index into this env's {len(self.queries)} queries"
                )
            k = int(k)
        else:
            k = int(self.np_random.integers(len(self.queries)))
        query = self.queries[k]
        problem = PlanningProblem(self.world, query, "joint")
        q0 = np.clip(problem.start, self._lower, self._upper)
        if self.world.in_collision(q0):
            raise InvalidStateError(
                "start", "collision", f"query {query.name or query.id} starts in collision"
            )
        self._query_index, self._query, self._problem = k, query, problem
        self._goal = np.asarray(query.goal_position, float).copy()
        self._q = q0
        self._state = self._measure(q0)
        if self.render_mode == "human":
            self._render_human()
        return self._observation(), self._info(False, 1)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Move by the scaled action, stopping before a collision; see the class docstring."""
        if self._q is None or self._problem is None:
            raise ResetNeeded("call reset() before step()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (N_JOINTS,):
            raise ValueError(f"action must have shape ({N_JOINTS},), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a.tolist()}")
        a = np.clip(a, -1.0, 1.0)
        q0 = self._q
        target = np.clip(q0 + a * self._step_scale, self._lower, self._upper)
        d0 = self._state["distance"]
        state = self._move(q0, target)
        self._q = state["q"]
        self._state = state
        info = self._info(state["collision"], state["n_checks"])
        reward = self._reward(d0, a, info)
        terminated = bool(
            (self.terminate_on_success and info["is_success"])
            or (self.terminate_on_collision and info["collision"])
        )
        if self.render_mode == "human":
            self._render_human()
        return self._observation(), reward, terminated, False, info

    def _self_distances(self, q: FloatArray) -> FloatArray:
        """Distance (m) of each of the world's self-collision pairs at ``q`` (capped)."""
        w = self.world
        w.set_joints(q)
        c = w.client
        out = np.full(len(w.self_pairs), SELF_DISTANCE_CAP)
        for k, (a, b) in enumerate(w.self_pairs):
            pts = c.getClosestPoints(w.robot_id, w.robot_id, SELF_DISTANCE_CAP, linkIndexA=a, linkIndexB=b)
            if pts:
                out[k] = min(SELF_DISTANCE_CAP, min(float(p[8]) for p in pts))
        return out

    def _free_fraction(self, state: dict[str, Any], link_sweep: FloatArray, pair_sweep: FloatArray) -> float:
        """Fraction of the motion (from ``state``'s end) that no arm point can cover to reach a contact.

        Link ``k`` moves at most ``link_sweep[k]`` over the whole motion; against the fixed tower and platform
        that must stay below its clearance minus the margin; a self-collision pair approaches at most by
        ``pair_sweep`` (only the joints between its two links move them relative to each other).
        """
        w = self.world
        with np.errstate(divide="ignore", invalid="ignore"):
            tower = np.where(link_sweep > 0, (state["clearances"] - w.margin) / link_sweep, np.inf)
            pair = np.where(pair_sweep > 0, (state["self_distances"] - w.self_margin) / pair_sweep, np.inf)
        frac = np.concatenate([tower, pair])
        return float(frac.min()) if len(frac) else math.inf

    def _move(self, q0: FloatArray, target: FloatArray) -> dict[str, Any]:
        """Check the joint-space motion q0→target; return the measured state where the arm ends.

        The motion is checked as the planners check an edge: configurations at most 2.5 mm of arm motion
        apart (:meth:`PlanningProblem.edge_joints`), each with :meth:`World.in_collision`. The per-link
        tower clearances and self-pair distances at both ends certify a stretch next to each end as free
        (no point of the link can cover its gap: a conservative, continuous test), so only the rest is
        checked configuration by configuration. A collision stops the arm at the last free configuration.
        """
        assert self._problem is not None
        s0 = self._state
        end = self._measure(target)
        qs = self._problem.edge_joints(q0, target, DEFAULT_MAX_SWEEP)
        assert qs is not None  # joint-space edges always exist
        n = len(qs) - 1
        dq = np.abs(target - q0)
        link_sweep, pair_sweep = self._link_radii @ dq, self._pair_radii @ dq
        if not link_sweep.any():  # no motion: the target is the (free) start
            first, last = 1, 0
        else:
            # configuration i lies at fraction i/n of the motion (sweeps grow linearly in joint space)
            first = max(1, math.ceil(self._free_fraction(s0, link_sweep, pair_sweep) * n))
            last = min(n, n - math.ceil(self._free_fraction(end, link_sweep, pair_sweep) * n))
        checks = 0
        for i in range(first, last + 1):
            checks += 1
            if self.world.in_collision(qs[i]):
                stop = self._measure(qs[i - 1])
                stop.update(collision=True, n_checks=checks)
                return stop
        end.update(collision=False, n_checks=checks)
        return end

    def _reward(self, d0: float, action: FloatArray, info: dict[str, Any]) -> float:
        w = self.weights
        success, collision = float(info["is_success"]), float(info["collision"])
        if self.reward_type == "sparse":
            return success - collision
        sing = max(0.0, 1.0 - info["manipulability"] / w.singularity_threshold)
        return float(
            w.progress * (d0 - info["distance"])
            + w.success * success
            - w.collision * collision
            - w.singularity * sing
            - w.action * float(np.mean(action**2))
        )

    # ------------------------------------------------------------------ planning
    def planning_problem(self, space: str = "task", from_current: bool = False) -> PlanningProblem:
        """The current episode as a :class:`PlanningProblem` over this env's world.

        Args:
            space: ``"task"`` or ``"joint"``.
            from_current: Start from the arm's current joints instead of the query's start (joint space
                only: task-space states carry the query's fixed tool orientation, which the arm has left).

        Raises:
            ResetNeeded: No episode yet. ConfigError: ``from_current`` in task space.
        """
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
        from towerbench.render import add_marker, camera_image

        if self._q is None:
            raise ResetNeeded("call reset() before render()")
        c = self.world.client
        if self._goal_marker is None:
            self._goal_marker = add_marker(self.world, self._goal, (0.9, 0.1, 0.1, 1.0))
        c.resetBasePositionAndOrientation(self._goal_marker, self._goal.tolist(), [0.0, 0.0, 0.0, 1.0])
        self.world.set_joints(self._q)
        target = (self._state["tip"] + self._goal) / 2
        return camera_image(self.world, target, distance=1.6, width=self.width, height=self.height)

    def render(self) -> np.ndarray | None:
        """An RGB frame (``rgb_array``), or show it (``human``); ``None`` without a render mode."""
        if self.render_mode == "rgb_array":
            return self._frame()
        if self.render_mode == "human":
            self._render_human()
        return None

    def _render_human(self) -> None:
        frame = self._frame()
        self.last_frame = frame
        if self._viewer is None:
            if not _has_display():
                # a logged warning, not warnings.warn: env checkers treat any Python warning as a failure
                log.warning(
                    "render_mode='human' found no display; frames are not shown, only kept in "
                    "env.unwrapped.last_frame (use render_mode='rgb_array' to record them)"
                )
                self._viewer = False
            else:
                import matplotlib.pyplot as plt

                plt.ion()
                fig, ax = plt.subplots()
                ax.axis("off")
                self._viewer = (fig, ax.imshow(frame))
        if self._viewer:
            import matplotlib.pyplot as plt

            fig, image = self._viewer
            image.set_data(frame)
            fig.canvas.draw_idle()
            plt.pause(1.0 / self.metadata["render_fps"])

    def close(self) -> None:
        """Close the viewer and the world's PyBullet client (idempotent)."""
        if self._viewer:
            import matplotlib.pyplot as plt

            plt.close(self._viewer[0])
        self._viewer = None
        world = getattr(self, "world", None)
        if world is not None:
            world.close()
        super().close()
