"""The paper's two execution tests (§4.2) as named Region-1 queries: their specs and packaged file.

Geometry (leg-0 mount frame: ``x`` into the tower, ``z`` along the leg, origin on the heel line; heights
``dz`` are measured from the arm shoulder). The leg's two flanges run from the heel along ``(x ∓ y)/√2``
(flange A on the right, flange B on the left, seen from the robot), their outer faces looking back at the
robot along ``(−x ∓ y)/√2``. Joint 1's axis is parallel to the leg, 0.17 m outside the heel (``x = −0.17``).

* **test_a** — from the tower's outer edge (in front of the heel) to the right area (off flange A,
  farther along it, lower), the tool pointing into the tower (``+x``). Its straight segment is free (the
  motion check says so; :attr:`~towerbench.queries.model.Query.straight_line_free` is computed, never written).
* **test_b** — from the right side (off flange A's outer face) to the adjacent left side (off flange B's
  outer face): the straight segment passes through the thick L125×10 leg, so the tool has to go around the
  heel. Its tool orientation and endpoints come from :func:`towerbench.queries.named_search.search_test_b`
  (the search that made :data:`TEST_B` is ``python docs/twin_figures.py search``): the tool axis is tilted
  40° up, so that when the tip passes in front of the heel the forearm (joint 4's axis) lines up with the
  tool (joint 6's axis): the wrist singularity θ5 = 0. The shortest collision-free route therefore dips
  below the execution threshold, while a route that keeps its distance from it exists (a
  manipulability-aware A* finds one). Both queries run in the paper's task space (fixed orientation and IK
  branch): a task path on a fixed branch cannot cross a singular set (IK would jump: the motion check
  refuses it), but it can pass arbitrarily close to it, and that is what the shortest route does here.

Each query carries its computed difficulty label (``difficulty``: the screening's fields plus
``shortest_route_min_manipulability``, ``shortest_route_limiting_factor`` and ``space``, the planning space to
run it in). Stored in ``assets/queries/named.json`` (query-set format) with the SHA-256 of its ``queries`` in
``assets/queries/named_index.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from towerbench.errors import QueryError
from towerbench.queries.model import FORMAT, Query, parse_query_set, read_verified, write_indexed
from towerbench.resources import asset_path

NAMED_FILE = "named.json"
NAMED_INDEX = "named_index.json"
REGION = 1
#: The planning space both named queries run in (stored per query as ``difficulty["space"]``).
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
#: Test B, as found by ``python docs/twin_figures.py search`` (:func:`~towerbench.queries.named_search.search_test_b`,
#: the first kept candidate in its order whose baselines dip below the threshold in at least 4 of 5 seeds): tool
#: axis tilted 40° up, tips 12 cm along and 5 cm out of each flange's outer face, 40 cm above the shoulder.
TEST_B = NamedSpec("test_b", 40.0, 0.0, (*flange_point(1, 0.12, 0.05), 0.4), (*flange_point(-1, 0.12, 0.05), 0.4))
NAMED_SPECS = (TEST_A, TEST_B)


def save_named_queries(queries: list[Query], directory: Path | None = None) -> Path:
    """Write ``named.json`` and its own hash index ``named_index.json``."""
    directory = Path(directory) if directory is not None else asset_path("queries")
    doc = {"format": FORMAT, "region": REGION, "queries": [q.to_dict() for q in queries]}
    return write_indexed(directory / NAMED_FILE, doc, directory / NAMED_INDEX)


def load_named_queries(directory: Path | None = None) -> dict[str, Query]:
    """The named queries by name, hash-checked against ``named_index.json``."""
    directory = Path(directory) if directory is not None else asset_path("queries")
    path = directory / NAMED_FILE
    return {q.name: q for q in parse_query_set(read_verified(path, directory / NAMED_INDEX), str(path))}


def get_named_query(name: str) -> Query:
    """One named query (``test_a`` or ``test_b``)."""
    qs = load_named_queries()
    if name not in qs:
        raise QueryError(f"unknown named query {name!r}; available: {sorted(qs)}")
    return qs[name]
