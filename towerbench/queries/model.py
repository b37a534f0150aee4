"""Query sets: frozen start/goal pairs per region, stored in ``assets/queries`` with content hashes.

A query is a start and a goal end-effector position (world frame, metres) with one fixed tool
orientation and one IK branch, plus the joint vectors that the branch gives at both ends. Every
planner — task or joint space — sees exactly these.

File format (``assets/queries/region<N>.json``, also embedded in an exported ``scene.json``)::

    {"format": "towerbench-queries/1", "region": 2, "queries": [
        {"id": 0, "name": "r2-q00",
         "tool_rotation": [[..], [..], [..]],        # 3×3 world-frame tool orientation (rows)
         "branch": 3,                                 # IK branch (see towerbench.robot.kinematics)
         "start": {"position": [x, y, z], "joints": [q1, .., q6]},
         "goal":  {"position": [x, y, z], "joints": [q1, .., q6]},
         "straight_line_free": false}, ...]}

The SHA-256 of each file's canonical ``queries`` content is kept in ``assets/queries/index.json``
and checked on load: a mismatch raises :class:`towerbench.errors.AssetError`.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from towerbench.errors import AssetError, ConfigError, QueryError
from towerbench.resources import asset_path
from towerbench.types import FloatArray

FORMAT = "towerbench-queries/1"


@dataclass(frozen=True)
class Query:
    """One planning query (world frame, SI units)."""

    id: int
    name: str
    tool_rotation: FloatArray
    branch: int
    start_position: FloatArray
    goal_position: FloatArray
    start_joints: FloatArray
    goal_joints: FloatArray
    straight_line_free: bool = False
    #: The screening's difficulty label (:class:`towerbench.queries.screening.Difficulty` as a dict), if any.
    difficulty: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict in the query-set format (``difficulty`` only where the query has one)."""
        d = {
            "id": self.id,
            "name": self.name,
            "tool_rotation": np.asarray(self.tool_rotation).tolist(),
            "branch": int(self.branch),
            "start": {"position": list(map(float, self.start_position)), "joints": list(map(float, self.start_joints))},
            "goal": {"position": list(map(float, self.goal_position)), "joints": list(map(float, self.goal_joints))},
            "straight_line_free": bool(self.straight_line_free),
        }
        if self.difficulty is not None:  # absent in the legacy sets: their hashes are unchanged
            d["difficulty"] = dict(self.difficulty)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "query") -> Query:
        """Parse one query dict, raising :class:`QueryError` that says what is wrong and where."""
        try:
            rot = np.asarray(d["tool_rotation"], float)
            q = cls(
                id=int(d.get("id", 0)),
                name=str(d.get("name", f"q{d.get('id', 0)}")),
                tool_rotation=rot,
                branch=int(d["branch"]),
                start_position=np.asarray(d["start"]["position"], float),
                goal_position=np.asarray(d["goal"]["position"], float),
                start_joints=_joints(d["start"], f"{where}.start"),
                goal_joints=_joints(d["goal"], f"{where}.goal"),
                straight_line_free=bool(d.get("straight_line_free", False)),
                difficulty=dict(d["difficulty"]) if isinstance(d.get("difficulty"), dict) else None,
            )
        except (KeyError, TypeError, ValueError) as err:
            raise QueryError(f"{where}: malformed query ({type(err).__name__}: {err})") from err
        if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6):
            raise QueryError(f"{where}: tool_rotation must be a 3×3 rotation matrix")
        if q.start_position.shape != (3,) or q.goal_position.shape != (3,):
            raise QueryError(f"{where}: start/goal position must have 3 coordinates")
        if not (np.isfinite(q.start_position).all() and np.isfinite(q.goal_position).all()):
            raise QueryError(f"{where}: start/goal position must be finite")
        if not 0 <= q.branch < 8:
            raise QueryError(f"{where}: branch must be in 0..7, got {q.branch}")
        return q


def _joints(end: dict[str, Any], where: str) -> FloatArray:
    """An end's joint vector: 6 finite numbers, or all-NaN when the query gives none (IK fills it in)."""
    if end.get("joints") is None:
        return np.full(6, math.nan)
    try:
        q = np.asarray(end["joints"], float)
    except (TypeError, ValueError) as err:
        raise QueryError(f"{where}.joints must be 6 numbers ({err})") from err
    if q.shape != (6,) or not np.isfinite(q).all():
        raise QueryError(f"{where}.joints must be 6 finite numbers, got {end['joints']!r}")
    return q


def query_hash(query: Query) -> str:
    """SHA-256 of one query's canonical content (what a trial's identity records of its query)."""
    return queries_hash([query.to_dict()])


def queries_hash(queries: list[dict[str, Any]]) -> str:
    """SHA-256 of the canonical JSON of a query list (keys sorted, floats repr-exact)."""
    blob = json.dumps(queries, sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()


#: The hash index beside the packaged query sets: file name -> SHA-256 of its ``queries`` (:func:`queries_hash`).
INDEX_NAME = "index.json"


def read_verified(path: Path, index_path: Path, verify: bool = True) -> dict[str, Any]:
    """Read a query-set document, checking its queries' SHA-256 against ``index_path`` (the one hash-checked load).

    Raises:
        AssetError: The file or its index is unreadable, or (with ``verify``) the hash does not match.
    """
    try:
        doc = json.loads(path.read_text())
        index = json.loads(index_path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise AssetError(f"query set {path} unreadable: {err}") from err
    if verify:
        expected = index.get(path.name) if isinstance(index, dict) else None
        actual = queries_hash(doc.get("queries", []) if isinstance(doc, dict) else [])
        if expected != actual:
            raise AssetError(
                f"query set {path} is corrupt: sha256 {actual[:12]}… does not match {index_path} "
                f"({str(expected)[:12]}…)"
            )
    return doc


def write_indexed(path: Path, doc: dict[str, Any], index_path: Path) -> Path:
    """Write a query-set document and record its queries' SHA-256 in ``index_path`` (the one indexed write)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1) + "\n")
    index = json.loads(index_path.read_text()) if index_path.exists() else {}
    index[path.name] = queries_hash(json.loads(path.read_text())["queries"])
    index_path.write_text(json.dumps(index, indent=1, sort_keys=True) + "\n")
    return path


def query_file(region: int, directory: Path | None = None) -> Path:
    """Path of the packaged query set of ``region`` (or of the one in ``directory``)."""
    return (Path(directory) if directory is not None else asset_path("queries")) / f"region{region}.json"


def parse_query_set(doc: dict[str, Any], where: str, region: int | None = None) -> list[Query]:
    """Parse a query-set document (the file format above).

    Args:
        doc: The parsed JSON.
        where: Where it came from (for messages).
        region: The region the queries will run in; a document marked for another region is refused.

    Raises:
        QueryError: Not a query set, an unknown ``format``, another region, no queries, or a malformed query.
    """
    if not isinstance(doc, dict) or not isinstance(doc.get("queries"), list):
        raise QueryError(f"{where}: not a query set (expected a JSON object with a 'queries' list)")
    fmt = doc.get("format", FORMAT)
    if fmt != FORMAT:
        raise QueryError(f"{where}: unknown format {fmt!r} (this towerbench reads {FORMAT!r})")
    marked = doc.get("region")
    if marked is not None and (isinstance(marked, bool) or not isinstance(marked, int)):
        raise QueryError(f"{where}: 'region' must be an integer region id, got {marked!r}")
    if region is not None and marked is not None and marked != region:
        raise QueryError(f"{where}: the queries are for region {marked}, not region {region}")
    if not doc["queries"]:
        raise QueryError(f"{where}: the query set is empty")
    for i, d in enumerate(doc["queries"]):
        if not isinstance(d, dict):
            raise QueryError(f"{where}[{i}]: a query must be a JSON object, got {d!r}")
    return [Query.from_dict(d, f"{where}[{i}]") for i, d in enumerate(doc["queries"])]


def load_queries(region: int, verify: bool = True, directory: Path | None = None) -> list[Query]:
    """Load the frozen query set of ``region``, checking its content hash.

    Args:
        region: Region id.
        verify: Check the content hash against ``index.json``.
        directory: Read from this folder instead of the packaged ``assets/queries``.

    Raises:
        AssetError: The file is missing, unreadable or its hash does not match the index.
    """
    path = query_file(region, directory)
    return parse_query_set(read_verified(path, path.parent / INDEX_NAME, verify), str(path))


def load_query_file(path: str | Path, region: int | None = None) -> list[Query]:
    """Load user-supplied queries (the same format; no hash check), refusing a file marked for another region."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise QueryError(f"query file {path} unreadable: {err}") from err
    return parse_query_set(doc, f"query file {path}", region=region)


def save_queries(region: int, queries: list[Query], directory: Path | None = None) -> Path:
    """Write a query set and update the hash index (used by the generator; not at run time)."""
    path = query_file(region, directory)
    doc = {"format": FORMAT, "region": region, "queries": [q.to_dict() for q in queries]}
    return write_indexed(path, doc, path.parent / INDEX_NAME)


def get_query(region: int, index: int) -> Query:
    """Query ``index`` of ``region``'s frozen set, with a clear error when out of range."""
    qs = load_queries(region)
    if not 0 <= index < len(qs):
        raise QueryError(f"query {index} out of range: region {region} has queries 0..{len(qs) - 1}")
    return qs[index]


#: Every ``HELD_OUT_EVERY``-th query of a set (ids 3, 7, 11, … of a frozen set) is held out for evaluation.
HELD_OUT_EVERY = 4
#: The episode pools of a query set (:func:`episode_pool`): what the Gym envs, RL training and the learned
#: sampler train and evaluate on. Not the benchmark's tuning/test split files (:data:`QUERY_SET_SPLITS`).
EPISODE_POOLS = ("all", "train", "test")


def episode_pool(queries: Sequence[Query], pool: str) -> list[Query]:
    """The ``"train"``, ``"test"`` (held-out) or ``"all"`` episode pool of a query set.

    The Gym environments, the RL training CLI and the learned sampler's training and evaluation all draw
    from it, so no held-out query is ever trained on.

    Queries at positions 3, 7, 11, … (every fourth) are held out; a set of fewer than four keeps its last
    query held out, and a one-query set uses that query for both parts.

    Args:
        queries: The query set, in its file order.
        pool: ``"all"``, ``"train"`` or ``"test"``.

    Returns:
        The pool's queries, in their original order.

    Raises:
        ConfigError: An unknown ``pool``.
    """
    qs = list(queries)
    if pool == "all":
        return qs
    held = set(range(HELD_OUT_EVERY - 1, len(qs), HELD_OUT_EVERY)) or {len(qs) - 1}
    if pool == "test":
        return [q for i, q in enumerate(qs) if i in held]
    if pool == "train":
        return [q for i, q in enumerate(qs) if i not in held] or qs
    raise ConfigError(f"unknown episode pool {pool!r}; choose one of {', '.join(EPISODE_POOLS)}")


# ---------------------------------------------------------------------- screened, split query sets
#: The splits of a screened query set (:mod:`towerbench.queries.screening`): defaults are tuned on ``tuning``
#: only and the leaderboard reports ``test``.
QUERY_SET_SPLITS = ("tuning", "test")


def split_file_name(region: int, split: str, space: str = "task", variant: str | None = None) -> str:
    """File name of a screened query set: ``region<N>[.<variant>][.<space>].<split>.json``.

    A ``task`` set has no space part (``region2.test.json``); a held-out tower variant adds its name
    (``region1.bolts3.test.json``).

    Raises:
        ConfigError: An unknown split.
    """
    if split not in QUERY_SET_SPLITS:
        raise ConfigError(f"unknown query split {split!r}; choose one of {', '.join(QUERY_SET_SPLITS)}")
    parts = [f"region{int(region)}"]
    if variant:
        parts.append(variant)
    if space != "task":
        parts.append(space)
    return ".".join([*parts, split, "json"])


def load_split(
    region: int,
    split: str,
    space: str = "task",
    variant: str | None = None,
    directory: Path | None = None,
    verify: bool = True,
) -> list[Query]:
    """Load a screened query set, checking its content hash against ``index.json``.

    Raises:
        ConfigError: An unknown split.
        AssetError: The set has not been generated (the message gives the command), is unreadable or corrupt.
    """
    name = split_file_name(region, split, space, variant)
    folder = Path(directory) if directory is not None else asset_path("queries")
    path = folder / name
    if not path.exists():
        extra = f" variant={variant}" if variant else ""
        raise AssetError(
            f"query set {name} not found in {folder}: generate it with "
            f"`towerbench gen-queries region={region} space={space}{extra}`"
        )
    doc = read_verified(path, folder / INDEX_NAME, verify)
    if doc.get("split", split) != split:
        raise AssetError(f"query set {path} is marked split {doc.get('split')!r}, not {split!r}")
    return parse_query_set(doc, str(path), region=int(region))


def save_split(
    region: int,
    split: str,
    queries: Sequence[Query],
    space: str = "task",
    variant: str | None = None,
    directory: Path | None = None,
    meta: dict[str, Any] | None = None,
) -> Path:
    """Write a screened query set (with ``meta``: screening counts, oracles) and update the hash index."""
    folder = Path(directory) if directory is not None else asset_path("queries")
    doc = {"format": FORMAT, "region": int(region), "split": split, "space": space, "variant": variant}
    doc.update(meta or {})
    doc["queries"] = [q.to_dict() for q in queries]
    return write_indexed(folder / split_file_name(region, split, space, variant), doc, folder / INDEX_NAME)
