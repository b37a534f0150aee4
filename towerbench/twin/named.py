"""The paper's two execution tests (§4.2) as named Region-1 queries, built from IK.

Geometry (leg-0 mount frame: ``x`` into the tower, ``z`` along the leg, origin on the heel line; heights
``dz`` are measured from the arm shoulder). The leg's two flanges run from the heel along ``(x ∓ y)/√2``
(flange A on the right, flange B on the left, seen from the robot), their outer faces looking back at the
robot along ``(−x ∓ y)/√2``. Joint 1's axis is parallel to the leg, 0.17 m outside the heel (``x = −0.17``).

* **test_a** — from the tower's outer edge (in front of the heel) to the right area (off flange A,
  farther along it, lower), the tool pointing into the tower (``+x``). Its straight segment is free (the
  motion check says so; :attr:`~towerbench.queries.Query.straight_line_free` is computed, never written).
* **test_b** — from the right side (off flange A's outer face) to the adjacent left side (off flange B's
  outer face): the straight segment passes through the thick L125×10 leg, so the tool has to go around the
  heel. Its tool orientation and endpoints come from :func:`towerbench.twin.named_search.search_test_b`
  (the search that made :data:`TEST_B` is ``python docs/twin_figures.py search``): the tool axis is tilted
  40° up, so that when the tip passes in front of the heel the forearm (joint 4's axis) lines up with the
  tool (joint 6's axis): the wrist singularity θ5 = 0. The shortest collision-free route therefore dips
  below the execution threshold, while a route that keeps its distance from it exists (a
  manipulability-aware A* finds one). Both queries run in the paper's task space (fixed orientation and IK
  branch): a task path on a fixed branch cannot cross a singular set (IK would jump: the motion check
  refuses it), but it can pass arbitrarily close to it, and that is what the shortest route does here.

Each query carries its computed difficulty label (``difficulty``: the screening's fields plus
``shortest_route_min_manipulability``, ``shortest_route_limiting_factor`` and ``space``, the tier to run it
in). Stored in ``assets/queries/named.json`` (query-set format) with the SHA-256 of its ``queries`` in
``assets/queries/named_index.json``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from towerbench import robot as rb
from towerbench.errors import AssetError, QueryError
from towerbench.queries import FORMAT, Query, parse_query_set, queries_hash
from towerbench.resources import asset_path
from towerbench.types import FloatArray
from towerbench.world import World

NAMED_FILE = "named.json"
NAMED_INDEX = "named_index.json"
REGION = 1
#: The tier both named queries run in (stored per query as ``difficulty["space"]``).
NAMED_SPACE = "task"


@dataclass(frozen=True)
class NamedSpec:
    """How a named query is built, in the leg-0 mount frame.

    Attributes:
        name: Query name.
        elevation_deg: Tool axis elevation out of the mount ``x``–``y`` plane, towards ``+z`` (up the leg).
        yaw_deg: Tool axis rotation about the mount ``z`` axis, from ``+x`` towards ``+y``.
        start: ``(x, y, dz)`` of the start tool tip (m; ``dz`` from the shoulder height).
        goal: ``(x, y, dz)`` of the goal tool tip (m).
    """

    name: str
    elevation_deg: float
    yaw_deg: float
    start: tuple[float, float, float]
    goal: tuple[float, float, float]


def flange_point(side: int, along: float, off: float) -> tuple[float, float]:
    """Mount-frame ``(x, y)`` of a point ``off`` metres out of a leg flange's outer face, ``along`` it from the heel.

    Args:
        side: ``+1`` for flange A (the right side, ``y < 0``), ``-1`` for flange B (the left side).
        along: Distance along the flange from the heel line (m).
        off: Distance out of the flange's outer face plane through the heel line (m).
    """
    r = math.sqrt(0.5)
    return (along * r - off * r, -side * along * r - side * off * r)


#: Test A: the outer edge of the tower (7 cm in front of the heel) to the right area (off flange A).
TEST_A = NamedSpec("test_a", 0.0, 0.0, (-0.07, 0.0, 0.255), (0.05, -0.22, 0.225))
#: Test B, as found by ``python docs/twin_figures.py search`` (:func:`~towerbench.twin.named_search.search_test_b`,
#: the first kept candidate in its order whose baselines dip below the threshold in at least 4 of 5 seeds): tool
#: axis tilted 40° up, tips 12 cm along and 5 cm out of each flange's outer face, 40 cm above the shoulder.
TEST_B = NamedSpec("test_b", 40.0, 0.0, (*flange_point(1, 0.12, 0.05), 0.4), (*flange_point(-1, 0.12, 0.05), 0.4))
NAMED_SPECS = (TEST_A, TEST_B)


def tool_rotation(world: World, elevation_deg: float, yaw_deg: float) -> FloatArray:
    """World tool rotation whose ``z`` axis has the given elevation and yaw in the mount frame.

    The tool ``x`` axis is the leg direction (mount ``z``) made perpendicular to the tool axis.
    """
    m = world.mount_pose[:3, :3]
    a, b = math.radians(elevation_deg), math.radians(yaw_deg)
    d = m @ np.array([math.cos(a) * math.cos(b), math.cos(a) * math.sin(b), math.sin(a)])
    x = m[:, 2] - float(np.dot(m[:, 2], d)) * d
    if np.linalg.norm(x) < 1e-6:
        raise QueryError(f"tool axis along the leg (elevation {elevation_deg}°): no tool x axis")
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(d, x), d])


def mount_point(world: World, x: float, y: float, dz: float) -> FloatArray:
    """World position of mount-frame ``(x, y)`` at ``dz`` above the arm shoulder's height along the leg."""
    m = world.mount_pose
    h = float(np.dot(np.asarray(world.region.shoulder, float) - m[:3, 3], m[:3, 2]))
    return m[:3, 3] + x * m[:3, 0] + y * m[:3, 1] + (h + dz) * m[:3, 2]


def ik_common(world: World, rot: FloatArray, points: list[FloatArray]) -> tuple[int, list[FloatArray]]:
    """The collision-free IK branch valid at every point whose configurations are closest to ``HOME_Q``.

    Raises:
        QueryError: No branch is valid and collision-free at every point.
    """
    best: tuple[float, int, list[FloatArray]] | None = None
    for branch in range(rb.N_BRANCHES):
        qs = []
        for p in points:
            t = np.eye(4)
            t[:3, :3] = world.base_pose[:3, :3].T @ rot
            t[:3, 3] = world.base_pose[:3, :3].T @ (p - world.base_pose[:3, 3])
            q, ok = rb.ik_branch(t[None], branch)
            if not bool(np.asarray(ok).ravel()[0]) or world.in_collision(np.asarray(q)[0]):
                break
            qs.append(np.asarray(q)[0])
        else:
            score = -sum(float(np.linalg.norm(q - rb.HOME_Q)) for q in qs)
            if best is None or score > best[0]:
                best = (score, branch, qs)
    if best is None:
        raise QueryError("no common collision-free IK branch for the named query")
    return best[1], best[2]


def spec_query(world: World, spec: NamedSpec, query_id: int = 0) -> Query:
    """The query of ``spec`` (no difficulty label; ``straight_line_free`` computed with the motion check)."""
    from towerbench.problem import PlanningProblem

    rot = tool_rotation(world, spec.elevation_deg, spec.yaw_deg)
    a, b = mount_point(world, *spec.start), mount_point(world, *spec.goal)
    branch, (qa, qb) = ik_common(world, rot, [a, b])
    q = Query(query_id, spec.name, rot, branch, a, b, qa, qb)
    problem = PlanningProblem(world, q, NAMED_SPACE)
    free = bool(problem.is_motion_valid(problem.start, problem.goal))
    return Query(query_id, spec.name, rot, branch, a, b, qa, qb, straight_line_free=free)


def named_difficulty(world: World, query: Query) -> dict[str, Any]:
    """The computed difficulty label of a named query (see the module docstring)."""
    from towerbench.bench.screening import DEFAULT_ORACLES, label_query
    from towerbench.problem import PlanningProblem
    from towerbench.twin.named_search import route_profile, shortest_route

    problem = PlanningProblem(world, query, NAMED_SPACE)
    label = label_query(problem, DEFAULT_ORACLES[NAMED_SPACE])
    if label is None:
        raise QueryError(f"named query {query.name!r}: no oracle solves it")
    route = shortest_route(problem)
    if route is None:
        raise QueryError(f"named query {query.name!r}: A* finds no route")
    prof = route_profile(problem, route)
    return {
        **label.to_dict(),
        "shortest_route_min_manipulability": round(prof.min_fraction, 4),
        "shortest_route_limiting_factor": prof.limiting_factor,
    }


def build_named_queries(world: World | None = None) -> list[Query]:
    """Construct test_a and test_b in Region 1 (deterministic: IK, the motion check and A* only)."""
    own = world is None
    world = world or World(REGION)
    try:
        out = []
        for k, spec in enumerate(NAMED_SPECS):
            q = spec_query(world, spec, 100 + k)
            out.append(
                Query(
                    q.id,
                    q.name,
                    q.tool_rotation,
                    q.branch,
                    q.start_position,
                    q.goal_position,
                    q.start_joints,
                    q.goal_joints,
                    q.straight_line_free,
                    named_difficulty(world, q),
                )
            )
        return out
    finally:
        if own:
            world.close()


def save_named_queries(queries: list[Query], directory: Path | None = None) -> Path:
    """Write ``named.json`` and its own hash index ``named_index.json``."""
    directory = Path(directory) if directory is not None else asset_path("queries")
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / NAMED_FILE
    items = [q.to_dict() for q in queries]
    path.write_text(json.dumps({"format": FORMAT, "region": REGION, "queries": items}, indent=1) + "\n")
    digest = queries_hash(json.loads(path.read_text())["queries"])
    (directory / NAMED_INDEX).write_text(json.dumps({NAMED_FILE: digest}, indent=1) + "\n")
    return path


def load_named_queries(directory: Path | None = None) -> dict[str, Query]:
    """The named queries by name, hash-checked against ``named_index.json``."""
    directory = Path(directory) if directory is not None else asset_path("queries")
    path = directory / NAMED_FILE
    try:
        doc = json.loads(path.read_text())
        index = json.loads((directory / NAMED_INDEX).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise AssetError(f"named queries unreadable at {path}: {err}") from err
    if index.get(NAMED_FILE) != queries_hash(doc.get("queries", [])):
        raise AssetError(f"named queries {path} do not match {NAMED_INDEX}")
    return {q.name: q for q in parse_query_set(doc, str(path))}


def get_named_query(name: str) -> Query:
    """One named query (``test_a`` or ``test_b``)."""
    qs = load_named_queries()
    if name not in qs:
        raise QueryError(f"unknown named query {name!r}; available: {sorted(qs)}")
    return qs[name]
