"""The paper's two execution tests (§4.2) as named Region-1 queries, built from IK.

Geometry (leg-0 mount frame: ``x`` into the tower, ``z`` along the leg, origin on the heel line). The leg's
two flanges run from the heel along ``(x ∓ y)/√2`` (flange A on the right, flange B on the left, seen from
the robot), their outer faces looking back at the robot along ``(−x ∓ y)/√2``. The tool points into the
tower (``+x``) in both tests, as in a bolt-tightening approach.

* **test_a** — from the tower's outer edge (in front of the heel) to the right area (off flange A,
  farther along it, lower).
* **test_b** — from the right side (off flange A's outer face) to the adjacent left side (off flange B's
  outer face) at the same height: the straight segment passes through the thick L125×10 leg, so the tool
  has to go around the heel.

Stored in ``assets/queries/named.json`` (query-set format) with the SHA-256 of its ``queries`` in
``assets/queries/named_index.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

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


def _ik_common(world: World, rot: FloatArray, points: list[FloatArray]) -> tuple[int, list[FloatArray]]:
    """The collision-free IK branch valid at every point whose configurations are closest to ``HOME_Q``."""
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


def build_named_queries(world: World | None = None) -> list[Query]:
    """Construct test_a and test_b in Region 1 (deterministic)."""
    own = world is None
    world = world or World(REGION)
    try:
        m = world.mount_pose
        mx, my, mz = m[:3, 0], m[:3, 1], m[:3, 2]
        rot = np.column_stack([mz, np.cross(mx, mz), mx])  # tool z = mx (into the tower), x up the leg
        h = float(np.dot(np.asarray(world.region.shoulder, float) - m[:3, 3], mz)) + 0.255

        def at(x: float, y: float, dz: float) -> FloatArray:  # mount-frame offsets from the heel at h
            return m[:3, 3] + x * mx + y * my + (h + dz) * mz

        # test_b: 78 mm off each flange's outer face, 78 mm along it from the heel, same height
        specs = {
            "test_a": (at(-0.07, 0.0, 0.0), at(0.05, -0.22, -0.03)),
            "test_b": (at(0.0, -0.11, 0.0), at(0.0, 0.11, 0.0)),
        }
        out = []
        for k, (name, (a, b)) in enumerate(specs.items()):
            branch, (qa, qb) = _ik_common(world, rot, [a, b])
            out.append(Query(100 + k, name, rot, branch, a, b, qa, qb, straight_line_free=False))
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
