"""The results store: ``results.jsonl``, one validated JSON object per trial (TRIAL_SCHEMA).

Each trial is appended and flushed (and fsynced) as soon as it finishes, so a killed sweep loses no
finished trial. Lines that cannot count as a trial — a half-written last line of a killed run, a ``null``
or non-object line, a NaN/Infinity constant, a record that breaks the schema — are moved aside to
``results.rejected.jsonl`` when a run opens the file (under its lock), never silently dropped and never
counted as done: their trials run again.

A trial is identified by :func:`trial_identity`, a SHA-256 over everything that changes its outcome
(:data:`IDENTITY_FIELDS`). Resume reuses a trial only if its identity matches, and every reader
deduplicates by it, so a parameter sweep is never merged and a trial read twice counts once.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import platform
import socket
import sys
from collections.abc import Iterable, Iterator
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any

import jsonschema

from towerbench.errors import TowerbenchError
from towerbench.experiment.schema import TRIAL_SCHEMA

log = logging.getLogger(__name__)

RESULTS_NAME = "results.jsonl"
REJECTED_NAME = "results.rejected.jsonl"
# Record fields that change a trial's outcome; their values (and the towerbench version) make its identity.
#: Which problem and which repeat a trial is (with the planner and its resolved parameters).
TRIAL_FIELDS = ("planner", "planner_params", "region", "space", "query", "query_hash", "seed", "run")
#: The settings a run gives all its trials: budget, problem variant, checking (what makes trials comparable).
SETTING_FIELDS = (
    "time_limit",
    "max_iterations",
    "stop_at_first",
    "margin",
    "collision",
    "query_file",
    "execute",
    "manipulability_threshold",
    "tower_variant",
)
#: The code that ran.
CODE_FIELDS = ("code_commit", "code_dirty")
IDENTITY_FIELDS = (*TRIAL_FIELDS, *SETTING_FIELDS, *CODE_FIELDS)


def _numeric_fields(schema: dict[str, Any]) -> dict[str, tuple[int, bool, float | None]]:
    """The schema's numeric vector/matrix properties: ``{name: (rank, nullable, minimum)}``.

    jsonschema walks every number of a dense path one by one (a record's ``joint_trajectory`` has thousands),
    which made reading a sweep's results take minutes; :func:`_check_numeric` checks these fields with the
    same rules in one pass instead.
    """
    out = {}
    for name, spec in schema["properties"].items():
        items = spec.get("items") or {}
        types = spec.get("type")
        nullable = isinstance(types, list) and "null" in types
        if items.get("type") == "number":
            out[name] = (1, nullable, items.get("minimum"))
        elif items.get("type") == "array" and (items.get("items") or {}).get("type") == "number":
            out[name] = (2, nullable, (items.get("items") or {}).get("minimum"))
    return out


_NUMERIC = _numeric_fields(TRIAL_SCHEMA)
_VALIDATOR = jsonschema.Draft202012Validator(
    {**TRIAL_SCHEMA, "properties": {k: v for k, v in TRIAL_SCHEMA["properties"].items() if k not in _NUMERIC}}
)


def _is_number(x: Any) -> bool:
    return type(x) in (int, float)  # JSON numbers; bool is not one (as in jsonschema)


def _check_numeric(name: str, value: Any) -> str | None:
    """Why ``value`` breaks the schema of numeric field ``name`` (None if it does not)."""
    rank, nullable, minimum = _NUMERIC[name]
    if value is None:
        return None if nullable else "None is not of type 'array'"
    if not isinstance(value, list):
        return f"{value!r:.40} is not of type 'array'"
    rows = value if rank == 2 else [value]
    for row in rows:
        if not isinstance(row, list):
            return f"{row!r:.40} is not of type 'array'"
        if not all(_is_number(x) for x in row):
            return "an item is not of type 'number'"
        if minimum is not None and row and min(row) < minimum:
            return f"an item is less than the minimum of {minimum}"
    return None


class ResultsError(TowerbenchError):
    """A trial record that does not match the schema, or an unreadable results file."""


def _canonical(value: Any) -> str:
    return json.dumps(_jsonable(value), sort_keys=True, separators=(",", ":"), allow_nan=False)


def trial_identity(record: dict[str, Any]) -> str:
    """The identity of a trial: SHA-256 (hex) of its :data:`IDENTITY_FIELDS` and the towerbench version.

    Records written before identities existed (no ``trial_id``) get one from the same fields, missing ones
    counting as ``null``, so old result sets stay readable and deduplicate consistently.
    """
    fields = {k: record.get(k) for k in IDENTITY_FIELDS}
    fields["towerbench_version"] = (record.get("versions") or {}).get("towerbench")
    return hashlib.sha256(_canonical(fields).encode()).hexdigest()


def record_identity(record: dict[str, Any]) -> str:
    """The record's stored ``trial_id``, or :func:`trial_identity` of its fields for older records."""
    tid = record.get("trial_id")
    return tid if isinstance(tid, str) and tid else trial_identity(record)


def _jsonable(value: Any) -> Any:
    """Plain JSON values: numpy scalars/arrays to Python, non-finite floats to None (JSON has no NaN)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return _jsonable(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _upgrade(record: dict[str, Any]) -> dict[str, Any]:
    """A valid record with today's outcome names (in place): the one place old names are read.

    A record written before the rename has ``success`` for ``executable``. One written before executability
    has no ``geometric_success``: its success was the geometric one, and also the executable one (as its
    readers counted it); a record without an arm's executability check has one value for both, too.
    """
    if "executable" not in record:
        record["executable"] = record.pop("success")
    record.setdefault("geometric_success", record["executable"])
    return record


def validate_record(record: dict[str, Any]) -> dict[str, Any]:
    """Return the JSON-clean record, raising :class:`ResultsError` if it breaks TRIAL_SCHEMA.

    Every reader and the writer go through here, so a record written before ``executable`` existed comes
    back with today's names (:func:`_upgrade`) and no reader needs to know the old ones.
    """
    if not isinstance(record, dict):
        raise ResultsError(f"trial record must be a JSON object, got {type(record).__name__}")
    clean = _jsonable(record)
    for name in _NUMERIC.keys() & clean.keys():
        why = _check_numeric(name, clean[name])
        if why is not None:
            raise ResultsError(f"trial record invalid at {name}: {why}")
    if ("executable" in clean) == ("success" in clean):  # the schema's oneOf, with a message that says it
        raise ResultsError("trial record invalid: it needs exactly one of 'executable' and its old name 'success'")
    errors = sorted(_VALIDATOR.iter_errors(clean), key=lambda e: list(e.path))
    if errors:
        e = errors[0]
        where = "/".join(map(str, e.path)) or "<record>"
        raise ResultsError(f"trial record invalid at {where}: {e.message} ({len(errors)} error(s))")
    return _upgrade(clean)


def _reject_constant(name: str) -> Any:
    raise ValueError(f"non-finite number {name} (JSON has no NaN/Infinity)")


def parse_line(line: str) -> dict[str, Any]:
    """Parse and validate one ``results.jsonl`` line.

    Raises:
        ResultsError: Not JSON, not an object, a NaN/Infinity constant, or a schema violation.
    """
    try:
        rec = json.loads(line, parse_constant=_reject_constant)
    except ValueError as err:  # JSONDecodeError is a ValueError
        raise ResultsError(f"unreadable line: {err}") from err
    return validate_record(rec)


class ResultsWriter:
    """Append-only ``results.jsonl`` writer; use as a context manager.

    Opening it quarantines every line that is not a valid trial (see the module docstring); the caller
    must hold the run directory's lock.

    Args:
        path: The file (created with its parent directory).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        quarantine(self.path)
        self._fh = self.path.open("a", encoding="utf-8")

    def append(self, record: dict[str, Any]) -> dict[str, Any]:
        """Validate, write one line and flush it to disk; returns the written (clean) record."""
        clean = validate_record(record)
        self._fh.write(json.dumps(clean, separators=(",", ":"), allow_nan=False) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())
        return clean

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def quarantine(path: Path) -> int:
    """Move every line of ``path`` that is not a valid trial record to ``results.rejected.jsonl``.

    Returns:
        How many lines were moved.
    """
    if not path.exists() or path.stat().st_size == 0:
        return 0
    text = path.read_text(encoding="utf-8", errors="replace")
    good, bad = [], []
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            parse_line(line)
        except ResultsError as err:
            bad.append(line)
            log.warning("%s:%d: %s — moved to %s; the trial will run again", path, i, err, REJECTED_NAME)
        else:
            good.append(line)
    if not bad and text.endswith("\n"):
        return 0
    if bad:
        with (path.parent / REJECTED_NAME).open("a", encoding="utf-8") as fh:
            fh.write("\n".join(bad) + "\n")
    tmp = path.with_suffix(".jsonl.tmp")
    tmp.write_text("".join(line + "\n" for line in good), encoding="utf-8")
    os.replace(tmp, path)
    return len(bad)


def iter_records(path: str | Path) -> Iterator[dict[str, Any]]:
    """Valid trial records of one ``results.jsonl``; other lines are skipped with a warning (never counted)."""
    path = Path(path)
    with path.open(encoding="utf-8") as fh:
        for i, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                yield parse_line(line)
            except ResultsError as err:
                log.warning("%s:%d: skipped: %s", path, i, err)


def read_results(paths: str | Path | Iterable[str | Path]) -> list[dict[str, Any]]:
    """Read and merge valid trial records from files or directories (searched for ``results.jsonl``).

    Records are deduplicated by trial identity, the last occurrence in sorted path order winning (as the
    leaderboard does: a job rerun into a later multirun directory replaces the earlier one), so merging
    overlapping sweeps counts each trial once and different settings stay apart.
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    files: list[Path] = []
    for p in map(Path, paths):
        files.extend(sorted(p.rglob(RESULTS_NAME)) if p.is_dir() else [p])
    by_id: dict[str, dict[str, Any]] = {}
    for f in files:
        for rec in iter_records(f):
            tid = record_identity(rec)
            by_id.pop(tid, None)  # re-insert: the merged order follows the winning copies
            by_id[tid] = rec
    return list(by_id.values())


def done_identities(path: str | Path) -> set[str]:
    """Identities of the valid trials already in ``path`` (empty if it does not exist)."""
    path = Path(path)
    return {record_identity(r) for r in iter_records(path)} if path.exists() else set()


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file, so a failure (a full disk) keeps the old file."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def versions(planner_dist: tuple[str, str] | None = None) -> dict[str, Any]:
    """Versions of towerbench, the planner's distribution and the numeric/planning libraries."""
    out: dict[str, Any] = {d: _version(d) for d in ("towerbench", "ompl", "pybullet", "numpy", "hydra-core")}
    out["planner_distribution"] = None if planner_dist is None else f"{planner_dist[0]} {planner_dist[1]}"
    return out


@lru_cache(maxsize=1)
def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def host_info() -> dict[str, Any]:
    """Where the trial ran: hostname, CPU model, core count, Python, OS."""
    return {
        "hostname": socket.gethostname(),
        "cpu": _cpu_name(),
        "cores": os.cpu_count(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
    }
