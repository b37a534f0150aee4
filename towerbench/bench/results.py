"""The results store: ``results.jsonl``, one validated JSON object per trial (TRIAL_SCHEMA).

Each trial is appended and flushed (and fsynced) as soon as it finishes, so a killed sweep loses no
finished trial. A half-written last line (the process died mid-write) is moved aside to
``results.rejected.jsonl`` on the next open, never silently dropped. Trials are keyed by
(planner, region, query, run, space, seed) for resuming.
"""

from __future__ import annotations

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

from towerbench.bench.schema import TRIAL_SCHEMA
from towerbench.errors import TowerbenchError

log = logging.getLogger(__name__)

RESULTS_NAME = "results.jsonl"
REJECTED_NAME = "results.rejected.jsonl"
KEY_FIELDS = ("planner", "region", "query", "run", "space", "seed")
TrialKey = tuple[Any, ...]

_VALIDATOR = jsonschema.Draft202012Validator(TRIAL_SCHEMA)


class ResultsError(TowerbenchError):
    """A trial record that does not match the schema, or an unreadable results file."""


def trial_key(record: dict[str, Any]) -> TrialKey:
    """The resume key of a trial record."""
    return tuple(record.get(k) for k in KEY_FIELDS)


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


def validate_record(record: dict[str, Any]) -> dict[str, Any]:
    """Return the JSON-clean record, raising :class:`ResultsError` if it breaks TRIAL_SCHEMA."""
    clean = _jsonable(record)
    errors = sorted(_VALIDATOR.iter_errors(clean), key=lambda e: list(e.path))
    if errors:
        e = errors[0]
        where = "/".join(map(str, e.path)) or "<record>"
        raise ResultsError(f"trial record invalid at {where}: {e.message} ({len(errors)} error(s))")
    return clean


class ResultsWriter:
    """Append-only ``results.jsonl`` writer; use as a context manager.

    Args:
        path: The file (created with its parent directory).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        repair_tail(self.path)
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


def repair_tail(path: Path) -> int:
    """Move unparsable lines (a partial last line from a killed run) to ``results.rejected.jsonl``.

    Returns:
        How many lines were moved.
    """
    if not path.exists() or path.stat().st_size == 0:
        return 0
    text = path.read_text(encoding="utf-8", errors="replace")
    lines = text.splitlines()
    good, bad = [], []
    for line in lines:
        if not line.strip():
            continue
        try:
            json.loads(line)
            good.append(line)
        except json.JSONDecodeError:
            bad.append(line)
    if not bad and text.endswith("\n"):
        return 0
    if bad:
        with (path.parent / REJECTED_NAME).open("a", encoding="utf-8") as fh:
            fh.write("\n".join(bad) + "\n")
        log.warning("moved %d unreadable line(s) of %s to %s", len(bad), path, REJECTED_NAME)
    tmp = path.with_suffix(".jsonl.tmp")
    tmp.write_text("".join(line + "\n" for line in good), encoding="utf-8")
    os.replace(tmp, path)
    return len(bad)


def iter_records(path: str | Path, validate: bool = False) -> Iterator[dict[str, Any]]:
    """Trial records of one ``results.jsonl`` (unparsable lines are skipped with a warning)."""
    path = Path(path)
    with path.open(encoding="utf-8") as fh:
        for i, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                log.warning("%s:%d: unreadable line skipped", path, i)
                continue
            yield validate_record(rec) if validate else rec


def read_results(paths: str | Path | Iterable[str | Path], validate: bool = False) -> list[dict[str, Any]]:
    """Read and merge trial records from files or directories (searched for ``results.jsonl``).

    Duplicate keys keep the first record seen, so merging overlapping sweeps counts each trial once.
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    files: list[Path] = []
    for p in map(Path, paths):
        files.extend(sorted(p.rglob(RESULTS_NAME)) if p.is_dir() else [p])
    seen: set[TrialKey] = set()
    out: list[dict[str, Any]] = []
    for f in files:
        for rec in iter_records(f, validate=validate):
            k = trial_key(rec)
            if k not in seen:
                seen.add(k)
                out.append(rec)
    return out


def done_keys(path: str | Path) -> set[TrialKey]:
    """Keys of trials already in ``path`` (empty if it does not exist)."""
    path = Path(path)
    return {trial_key(r) for r in iter_records(path)} if path.exists() else set()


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
