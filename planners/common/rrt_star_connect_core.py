"""Bidirectional RRT* Connect core with the BBI-RRT* Connect switches (seed paper §3.2–3.5, Alg. 1).

One core, three switches, three registered planners (see :mod:`towerbench.planners.bbirrt`; the
learned sampler, :mod:`towerbench.planners.learned`, and Informed RRT* reuse it too):

* ``bas``: bidirectional beetle antennae search (:mod:`~towerbench.planners.common.bas`) supplies the
  sampling candidates in the early phase;
* ``multi_constraint``: node selection by the §3.3 objective (:mod:`~towerbench.planners.common.objective`)
  instead of the plain nearest neighbour;
* ``informed``: after the first connection, samples come from the informed ellipsoid of the current
  best path (:mod:`~towerbench.planners.common.informed`) and trees are pruned.

One iteration (Algorithm 1, lines 6–15), with trees A and B swapping roles every iteration:

1. Candidate ``x_rand``: in the BAS phase (no solution yet and fewer than ``bas_phase_iterations``
   iterations) tree A's beetle takes one BAS step and its best position is the candidate; otherwise a
   uniform sample of the bounds (the other root with probability ``goal_bias``;
   the overridable ``_free_sampler`` hook draws the non-goal samples), or after the first
   solution (``informed``) a uniform sample of the informed ellipsoid.
2. Node selection: the node of A minimizing O(x) among its ``objective_k`` nearest to ``x_rand``
   (``multi_constraint``), or A's nearest node.
3. RRT* extend: steer by ``step_size``; motion check; choose-parent among the nodes within
   ``r = min(rewire_radius, gamma·(log n / n)^(1/d))``; rewire the near nodes through the new node.
   If the extension toward a BAS candidate collides, the node is discarded and a uniform sample is
   tried instead in the same iteration (Algorithm 1, line 9, "discard node and resample").
4. Connect: tree B extends greedily toward A's new node (each step an RRT* extend); reaching it
   records a connection. The best cost is the minimum over all recorded connections, re-evaluated
   every iteration so rewiring improvements show up.

Choices where the seed is silent or ambiguous (documented here, tested in tests/):

* Beetle targets: the start beetle aims at the goal, the goal beetle at the start (the fixed roots,
  the seed's "X_target"; the alternative "other tree's newest node" chases a moving target).
* BAS step vs. antenna spacing: see :mod:`~towerbench.planners.common.bas` (``d0`` defaults to ``L_step``).
* The objective, read two ways (``objective_cost``): by default (``false``) it chooses only the node to
  expand from, and choose-parent, rewiring, Connect and the reported cost use path length (the seed's
  "update parent nodes" as standard RRT*); with ``objective_cost: true`` choose-parent and rewiring
  minimise the edge cost ``d·(1 + αR̄ + (1 − α)M̄)`` (:meth:`RRTStarOps.set_objective_cost`), so the tree
  minimises the multi-constraint term; the returned path is the minimum of that cost, and the progress
  curve and reported cost stay path length. The ablations ``bbirrt_no_objective`` and
  ``bbirrt_no_informed`` switch one ingredient off each. The objective is
  evaluated over the ``objective_k`` nearest nodes rather than all nodes (``objective_k: 0`` = all,
  the seed's literal "traverses all nodes"): over all nodes the position term always picks the node
  nearest the goal, which removes RRT's Voronoi bias and stalls at obstacles.
* Normalization of P̄, the joint vectors of would-be nodes: see :mod:`~towerbench.planners.common.objective`.
* Connect uses the plain nearest node (it aims at one given state).
* Pruning after an improvement of more than ``prune_threshold`` (relative): nodes with
  ``g(x) + ‖x − other root‖ > c_best`` and their subtrees are removed.
* Stop rule (the paper gives no ``iter_max``): ``iter_max`` caps all iterations (default none), and
  ``refine_iterations`` caps the iterations after the first connection (default 10), so the search runs
  until it connects (or the run's Budget ends) and then refines for a fixed number of iterations —
  deterministic for a seed, and the same for the three switch settings.
* Auto parameters (``null`` in the configs): ``step_size`` = 5 % of the bounds' diagonal,
  ``L_step`` = ``step_size``, ``rewire_radius`` = 2·``step_size``, ``gamma`` = the RRT* constant
  2(1 + 1/d)^(1/d)(μ(bounds)/ζ_d)^(1/d).

Stopping: every loop polls the :class:`~towerbench.planner.Deadline` — the iteration loop, Connect's
greedy steps, choose-parent and rewiring, the beetle's direction redraws and the informed sampler's
rejection loop — and an extension that would not move (a step below the floating-point resolution of
the state) adds nothing, so Connect cannot spin in place.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np
from towerbench.planners.common import objective
from towerbench.planners.common.bas import Beetle
from towerbench.planners.common.informed import InformedSampler, prunable, unit_ball_volume
from towerbench.planners.common.paths import join_trees, path_length
from towerbench.planners.common.tree import Tree

from towerbench.planner import Deadline, Param, Planner, PlanResult, Status
from towerbench.problem_api import SPACES, ProblemAPI
from towerbench.types import FloatArray, ProgressCallback, State

_EPS = 1e-12

#: Specs shared by the RRT* planners (this core, Informed RRT*).
ITER_MAX = Param(int, low=1, nullable=True, doc="cap on all iterations; null = none")
STEP_SIZE = Param(
    float, low=0.0, low_inclusive=False, nullable=True, doc="steering step; null = 5 % of the bounds' diagonal"
)
GOAL_BIAS = Param(float, low=0.0, high=1.0, doc="probability of sampling the other root / the goal")
REWIRE_RADIUS = Param(float, low=0.0, nullable=True, doc="cap of the choose-parent/rewire radius; null = 2·step")
GAMMA = Param(float, low=0.0, low_inclusive=False, nullable=True, doc="RRT* radius constant; null = the RRT* bound")
PRUNE_THRESHOLD = Param(float, low=0.0, high=1.0, doc="relative cost drop that triggers pruning")


def auto_step(problem: ProblemAPI, step_size: float | None) -> float:
    """``step_size`` or 5 % of the bounds' diagonal."""
    if step_size is not None:
        return float(step_size)
    return 0.05 * float(np.linalg.norm(np.asarray(problem.upper) - np.asarray(problem.lower)))


def auto_gamma(problem: ProblemAPI, gamma: float | None) -> float:
    """``gamma`` or the RRT* constant 2(1 + 1/d)^(1/d) (μ(bounds)/ζ_d)^(1/d)."""
    if gamma is not None:
        return float(gamma)
    d = int(problem.dim)
    vol = float(np.prod(np.asarray(problem.upper) - np.asarray(problem.lower)))
    return 2.0 * (1.0 + 1.0 / d) ** (1.0 / d) * (vol / unit_ball_volume(d)) ** (1.0 / d)


def make_ops(
    problem: ProblemAPI, params: dict[str, Any], kinematics: bool, deadline: Deadline | None = None
) -> RRTStarOps:
    """The RRT* operations for a planner's ``step_size`` / ``rewire_radius`` / ``gamma`` parameters."""
    step = auto_step(problem, params["step_size"])
    radius_cap = 2.0 * step if params["rewire_radius"] is None else float(params["rewire_radius"])
    gamma = auto_gamma(problem, params["gamma"])
    ops = RRTStarOps(problem, step, radius_cap, gamma, kinematics=kinematics, deadline=deadline)
    if params.get("objective_cost"):
        ops.set_objective_cost(float(params["alpha"]), float(problem.manipulability_max))
    return ops


class RRTStarOps:
    """RRT* extend / choose-parent / rewire on a :class:`Tree`, shared by the RRT* planners.

    Args:
        problem: The planning problem.
        step: Steering step.
        radius_cap: Upper bound of the rewiring radius.
        gamma: RRT* radius constant.
        kinematics: Cache ``q`` and ``C(q)`` per node (needed by the multi-constraint objective);
            a state without IK is then rejected.
        deadline: Polled by the choose-parent, rewire and Connect loops (``None``: never expires).
    """

    def __init__(
        self,
        problem: ProblemAPI,
        step: float,
        radius_cap: float,
        gamma: float,
        kinematics: bool,
        deadline: Deadline | None = None,
    ) -> None:
        self.problem = problem
        self.deadline = deadline
        self.step = float(step)
        self.radius_cap = float(radius_cap)
        self.gamma = float(gamma)
        self.kinematics = kinematics
        self.inv_dim = 1.0 / int(problem.dim)
        self.rewires = 0
        #: ``(alpha, C_max)`` when the tree minimises the objective-weighted cost (:meth:`set_objective_cost`).
        self.objective: tuple[float, float] | None = None

    def set_objective_cost(self, alpha: float, c_max: float) -> None:
        """Make choose-parent and rewiring minimise the multi-constraint cost instead of path length.

        The cost of an edge ``p → c`` of length ``d`` is ``d · (1 + α R̄ + (1 − α) M̄)`` with the §3.3 terms of
        the edge: ``R̄ = ‖q_c − q_p‖² / 6π`` (smoothness) and ``M̄ = 1 − C(q_c)/C_max`` (operability), both
        clipped to [0, 1]. The factor lies in [1, 2], so the cost never undercuts the length (the informed
        ellipsoid of a cost stays admissible) and is scale-free. Needs ``kinematics`` (q, C per node).
        """
        if not self.kinematics:
            raise ValueError("the objective cost needs the per-node kinematics (kinematics=True)")
        self.objective = (float(alpha), max(float(c_max), 1e-300))

    def edge_factor(self, q_from: FloatArray, q_to: FloatArray, c_to: FloatArray) -> FloatArray:
        """The objective's factor on edge lengths (1 with the plain length cost); broadcasts over rows."""
        if self.objective is None:
            return np.ones(np.shape(c_to))
        alpha, c_max = self.objective
        dq = np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float)
        r_bar = np.clip(np.sum(dq * dq, axis=-1) / objective.R_MAX, 0.0, 1.0)
        m_bar = np.clip(1.0 - np.asarray(c_to, dtype=float) / c_max, 0.0, 1.0)
        return 1.0 + alpha * r_bar + (1.0 - alpha) * m_bar

    def radius(self, n: int) -> float:
        """Rewiring radius for a tree of ``n`` nodes."""
        if n < 2:
            return self.radius_cap
        return min(self.radius_cap, self.gamma * (math.log(n) / n) ** self.inv_dim)

    def kin(self, x: State) -> tuple[FloatArray | None, float] | None:
        """``(q, C(q))`` of ``x`` (``(None, 0)`` when not tracked), or None when IK fails."""
        if not self.kinematics:
            return None, 0.0
        q = self.problem.to_joints(x)
        if q is None:
            return None
        return np.asarray(q, dtype=float), float(self.problem.manipulability(q))

    def expired(self) -> bool:
        """Whether the search's deadline has passed."""
        return self.deadline is not None and self.deadline.expired()

    def extend(self, tree: Tree, i_from: int, x_target: State) -> tuple[int, bool]:
        """Steer from node ``i_from`` toward ``x_target`` and insert the new node RRT*-style.

        Returns:
            ``(index, reached)``: the new node (-1 if none was added) and whether it is ``x_target``.
            ``(-1, True)`` means node ``i_from`` already is ``x_target``.
        """
        x_from = tree.x[i_from]
        diff = np.asarray(x_target, dtype=float) - x_from
        d = float(np.sqrt(diff @ diff))
        if d < _EPS:
            return -1, True
        reached = d <= self.step
        x_new = np.array(x_target, dtype=float) if reached else x_from + diff * (self.step / d)
        if not reached and bool((x_new == x_from).all()):
            return -1, False  # the step is below the state's floating-point resolution: no progress
        # the motion check first: most rejected steps collide, and a valid motion has IK at its end, so
        # the node's kinematics (IK and manipulability) are only computed for a node that is added
        if not self.problem.is_motion_valid(x_from, x_new):
            return -1, False
        kin = self.kin(x_new)
        if kin is None:
            return -1, False
        q, c = kin
        # choose parent: cheapest near node with a valid motion, checked lazily in cost order
        sq = tree.sq_dists(x_new)
        r = self.radius(tree.n + 1)
        near = np.flatnonzero(sq <= r * r)
        dists = np.sqrt(sq[near])
        best_parent = int(i_from)
        if self.objective is None:
            costs = tree.cost[near] + dists
            best_cost = float(tree.cost[i_from]) + min(d, self.step)
            out_factor = np.ones(len(near))
        else:  # the edge costs into x_new from each near node, and out of it (for rewiring)
            costs = tree.cost[near] + dists * self.edge_factor(tree.q[near], q, np.full(len(near), c))
            best_cost = float(tree.cost[i_from]) + min(d, self.step) * float(self.edge_factor(tree.q[i_from], q, c))
            out_factor = self.edge_factor(np.asarray(q)[None], tree.q[near], tree.manip[near])
        for k in np.argsort(costs, kind="stable"):
            if costs[k] >= best_cost - _EPS or self.expired():
                break  # (at the deadline the steering parent, already checked, stays)
            j = int(near[k])
            if j != i_from and self.problem.is_motion_valid(tree.x[j], x_new):
                best_parent, best_cost = j, float(costs[k])
                break
        new = tree.add(x_new, best_parent, best_cost, q, c)
        # rewire: near nodes that get cheaper through the new node
        through = dists * out_factor
        better = (best_cost + through < tree.cost[near] - _EPS) & (near != best_parent)
        if np.any(better):
            cand = near[better]
            cand_d = through[better]
            ok = self.problem.is_motion_valid_batch(np.repeat(x_new[None], len(cand), axis=0), tree.x[cand])
            for j, dj, valid in zip(cand, cand_d, ok, strict=True):
                if self.expired():
                    break  # skipping rewires leaves a consistent (if less improved) tree
                new_cost = best_cost + float(dj)
                if valid and new_cost < tree.cost[j] - _EPS:  # an earlier rewire may have lowered it
                    tree.rewire(int(j), new, new_cost)
                    self.rewires += 1
        return new, bool(reached)

    def connect(self, tree: Tree, x_target: State) -> int:
        """Greedy RRT-Connect extension of ``tree`` toward ``x_target``.

        Returns:
            The index of the node at ``x_target`` when reached, else -1 (also at the deadline).
        """
        i = tree.nearest(x_target)
        while True:
            if self.expired():
                return -1
            new, reached = self.extend(tree, i, x_target)
            if new < 0:
                return i if reached else -1
            if reached:
                return new
            i = new


class RRTStarConnectCore(Planner):
    """Bidirectional RRT* Connect with the BAS / multi-constraint / informed switches.

    Not registered itself; :mod:`towerbench.planners.bbirrt` registers the configurations. Their
    ``defaults`` are the ``planner=<name>`` configs (``towerbench run --cfg job planner=<name>`` shows them;
    ``null`` is "automatic"); each parameter's ``doc`` in :attr:`params_spec` says what it does, and
    ``docs/planners.md`` maps them to the paper (§3.2 BAS: ``L_step``, ``eta``, ``d0``; §3.3 objective:
    ``alpha``, ``objective_k``; §3.4 informed: ``prune_threshold``; Alg. 1: ``iter_max``).
    """

    params_spec: ClassVar[dict[str, Param]] = {
        "iter_max": ITER_MAX,
        "refine_iterations": Param(
            int, low=0, nullable=True, doc="iterations after the first connection; null = only iter_max/Budget"
        ),
        "step_size": STEP_SIZE,
        "L_step": Param(float, low=0.0, low_inclusive=False, nullable=True, doc="initial BAS step; null = step_size"),
        "eta": Param(float, low=0.0, doc="BAS attenuation η: step = L_step·exp(−η t), t = non-improving updates"),
        "d0": Param(float, low=0.0, low_inclusive=False, nullable=True, doc="initial antenna spacing; null = L_step"),
        "alpha": Param(float, low=0.0, high=1.0, doc="weight α of smoothness vs. operability in O"),
        "goal_bias": GOAL_BIAS,
        "bas_phase_iterations": Param(int, low=0, doc="iterations of the BAS-guided phase"),
        "bas_max_redraws": Param(int, low=0, doc="BAS direction redraws after an invalid move"),
        "rewire_radius": REWIRE_RADIUS,
        "gamma": GAMMA,
        "objective_k": Param(int, low=0, doc="objective over the k nearest nodes (0 = all nodes)"),
        "objective_fallback": Param(bool, doc="extend from the nearest node when the objective's node is blocked"),
        "prune_threshold": PRUNE_THRESHOLD,
        "max_probes": Param(int, low=0, doc="cap on recorded BAS probe points"),
        "bas": Param(bool, doc="switch: beetle antennae search in the early phase"),
        "multi_constraint": Param(bool, doc="switch: node selection by the multi-constraint objective"),
        "informed": Param(bool, doc="switch: informed sampling and pruning after the first solution"),
        "objective_cost": Param(
            bool,
            doc="switch: choose-parent and rewiring minimise the multi-constraint cost (the cost the tree "
            "minimises) instead of path length; off = the objective only picks the node to expand",
        ),
    }

    defaults: ClassVar[dict[str, Any]] = {
        # the paper gives no iter_max; the search runs until the first connection (or the Budget), then
        # refine_iterations more iterations (the informed phase): docs/planners.md gives the measurements
        "iter_max": None,
        "refine_iterations": 10,
        "step_size": None,
        "L_step": None,
        "eta": 0.05,
        "d0": None,
        "alpha": 0.5,
        "goal_bias": 0.05,
        "bas_phase_iterations": 100,
        "bas_max_redraws": 10,
        "rewire_radius": None,
        "gamma": None,
        "objective_k": 10,
        "objective_fallback": True,
        "prune_threshold": 0.05,
        "max_probes": 4000,
        "bas": True,
        "multi_constraint": True,
        "informed": True,
        "objective_cost": False,
    }
    #: Generic in the dimension: the 5-D ``task_free`` space is Euclidean in metres like ``task``.
    spaces: ClassVar[tuple[str, ...]] = SPACES
    name: ClassVar[str] = "rrt_star_connect_core"

    def _free_sampler(self, problem: ProblemAPI, deadline: Deadline) -> Callable[[np.random.Generator], State]:
        """The sampling hook: draws the samples that are neither goal-biased nor informed.

        The default is uniform over the bounds. Subclasses override it to change only the sampling
        distribution (e.g. :mod:`towerbench.planners.learned`); the goal bias, the informed phase and the
        rest of the search stay the same.

        Args:
            problem: The planning problem of this search (called once per :meth:`_solve`).
            deadline: The search's deadline; a sampler with a loop of its own (rejection) polls it.

        Returns:
            A function of the search's random generator returning one state.
        """
        del deadline  # one draw, no loop
        lower = np.asarray(problem.lower, dtype=float)
        upper = np.asarray(problem.upper, dtype=float)
        return lambda rng: rng.uniform(lower, upper)

    def _solve(
        self,
        problem: ProblemAPI,
        deadline: Deadline,
        rng: np.random.Generator,
        progress: ProgressCallback | None,
    ) -> PlanResult:
        p = self.params
        budget = deadline.budget
        start = np.asarray(problem.start, dtype=float)
        goal = np.asarray(problem.goal, dtype=float)
        lower = np.asarray(problem.lower, dtype=float)
        upper = np.asarray(problem.upper, dtype=float)
        use_bas, use_obj, use_inf = bool(p["bas"]), bool(p["multi_constraint"]), bool(p["informed"])
        use_obj_cost = bool(p["objective_cost"])
        ops = make_ops(problem, p, kinematics=use_obj or use_obj_cost, deadline=deadline)
        step = ops.step
        l_step = step if p["L_step"] is None else float(p["L_step"])

        roots = []
        for x in (start, goal):
            kin = ops.kin(x)
            roots.append((None, 0.0) if kin is None else kin)
        q_dim = 6 if roots[0][0] is None else len(roots[0][0])
        trees = [
            Tree(start, target=goal, q_dim=q_dim, root_q=roots[0][0], root_manip=roots[0][1]),
            Tree(goal, target=start, q_dim=q_dim, root_q=roots[1][0], root_manip=roots[1][1]),
        ]
        beetles = []
        if use_bas:
            for x0, tgt in ((start, goal), (goal, start)):
                beetles.append(Beetle(x0, tgt, l_step, p["eta"], p["d0"], lower, upper, p["bas_max_redraws"]))
        sampler = InformedSampler(start, goal, lower, upper, deadline=deadline)
        c_max = float(problem.manipulability_max) if use_obj or use_obj_cost else 1.0
        k_obj = int(p["objective_k"])
        fallback = bool(p["objective_fallback"])
        goal_bias = float(p["goal_bias"])
        bas_iters = int(p["bas_phase_iterations"])
        max_probes = int(p["max_probes"])
        probes: list[FloatArray] = []
        free_sample = self._free_sampler(problem, deadline)

        max_iter = budget.iteration_cap(p["iter_max"])
        refine = None if p["refine_iterations"] is None else int(p["refine_iterations"])
        solved_at: int | None = None  # iteration of the first connection
        pairs_s: list[int] = []  # connection node indices in the start tree
        pairs_g: list[int] = []  # … and in the goal tree
        best_cost = math.inf
        best_pair = (-1, -1)
        last_prune_cost = math.inf
        first_time: float | None = None
        progress_log: list[tuple[float, float]] = []
        ellipsoid: dict[str, Any] | None = None
        it = 0
        a = 0  # index of tree A (the one extended by sampling)

        def uniform(other_root: State) -> State:
            if goal_bias > 0.0 and rng.random() < goal_bias:
                return np.array(other_root, dtype=float)
            return free_sample(rng)

        def expand(tree: Tree, x_rand: State) -> int:
            sq = tree.sq_dists(x_rand)
            if use_obj:
                kin = ops.kin(x_rand)
                q_r, c_r = (None, None) if kin is None else kin
                i_near = objective.select(tree, x_rand, step, l_step, p["alpha"], c_max, q_r, c_r, k_obj, sq)
            else:
                i_near = int(np.argmin(sq))
            new, _ = ops.extend(tree, i_near, x_rand)
            if new < 0 and use_obj and fallback:
                # the objective's node is blocked toward this sample: the nearest node may not be
                i_nn = int(np.argmin(sq))
                if i_nn != i_near:
                    new, _ = ops.extend(tree, i_nn, x_rand)
            return new

        while True:
            if max_iter is not None and it >= max_iter:
                break
            if refine is not None and solved_at is not None and it - solved_at >= refine:
                break
            if deadline.expired():
                break
            it += 1
            tree_a, tree_b = trees[a], trees[1 - a]
            other_root = tree_b.x[0]
            solved = math.isfinite(best_cost)
            if use_inf and solved:
                x_rand = sampler.sample(best_cost, rng)
                ellipsoid = sampler.describe(best_cost)
                new = expand(tree_a, x_rand)
            elif use_bas and not solved and it <= bas_iters:
                beetle = beetles[a]
                rec = probes if len(probes) < max_probes else None
                beetle.update(rng, problem.is_valid, rec, deadline=deadline)
                new = expand(tree_a, beetle.x_best.copy())
                if new < 0:  # collision (or nothing to add): discard and resample
                    new = expand(tree_a, uniform(other_root))
            else:
                new = expand(tree_a, uniform(other_root))
            if new >= 0:
                j = ops.connect(tree_b, tree_a.x[new])
                if j >= 0:
                    s_idx, g_idx = (new, j) if a == 0 else (j, new)
                    pairs_s.append(s_idx)
                    pairs_g.append(g_idx)
            a = 1 - a
            if pairs_s:
                ps, pg = np.asarray(pairs_s), np.asarray(pairs_g)
                gap = np.linalg.norm(trees[0].x[ps] - trees[1].x[pg], axis=1)
                total = trees[0].cost[ps] + trees[1].cost[pg] + gap
                k = int(np.argmin(total))
                if total[k] < best_cost - _EPS:
                    best_cost = float(total[k])
                    best_pair = (int(ps[k]), int(pg[k]))
                    elapsed = deadline.elapsed()
                    if first_time is None:
                        first_time = elapsed
                        solved_at = it
                    # the curve is path length in both readings (the matched-budget tables compare it)
                    shown = best_cost
                    if use_obj_cost:
                        shown = path_length(join_trees(trees[0], best_pair[0], trees[1], best_pair[1]))
                    progress_log.append((elapsed, shown))
                    if progress is not None:
                        progress(elapsed, shown)
                    if budget.stop_at_first:
                        break
                    if use_inf and best_cost < last_prune_cost * (1.0 - float(p["prune_threshold"])):
                        last_prune_cost = best_cost
                        pairs_s, pairs_g, best_pair = _prune(trees, start, goal, best_cost, ps, pg, k)

        extra: dict[str, Any] = {
            "trees": [(t.nodes.copy(), t.parents.copy()) for t in trees],
            "bas_probes": [np.asarray(x) for x in probes[:max_probes]],
            "ellipsoid": ellipsoid,
            "rewires": ops.rewires,
            "step_size": step,
            "connections": len(pairs_s),
        }
        if use_bas:
            extra["beetles"] = [b.x_best.copy() for b in beetles]
        result = PlanResult(
            success=False,
            status=Status.TIMEOUT,
            iterations=it,
            tree_sizes=[len(t) for t in trees],
            first_solution_time_s=first_time,
            progress=progress_log,
            extra=extra,
        )
        if math.isfinite(best_cost):
            path = join_trees(trees[0], best_pair[0], trees[1], best_pair[1])
            result.status = Status.EXACT
            result.success = True
            result.path = path
            result.cost = path_length(path)
        return result


def _prune(
    trees: list[Tree],
    start: State,
    goal: State,
    c_best: float,
    ps: np.ndarray,
    pg: np.ndarray,
    k_best: int,
) -> tuple[list[int], list[int], tuple[int, int]]:
    """Prune both trees to the nodes that can still improve ``c_best``; remap the connections."""
    maps = []
    for tree, other in ((trees[0], goal), (trees[1], start)):
        keep = ~prunable(tree.nodes, tree.costs, other, c_best)
        maps.append(tree.compact(keep))
    ns, ng = maps[0][ps], maps[1][pg]
    best = (int(ns[k_best]), int(ng[k_best]))
    alive = (ns >= 0) & (ng >= 0)
    return ns[alive].tolist(), ng[alive].tolist(), best
