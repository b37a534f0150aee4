"""The leaderboard's input: trial records read, validated and deduplicated, grouped into rows.

Every ``results.jsonl`` under the results directory is read in sorted path order; a line that is not a
valid trial (:func:`towerbench.experiment.results.parse_line`) is skipped with a warning and counted. Trials
are deduplicated by their identity (the record's ``trial_id``, or
:func:`towerbench.experiment.results.trial_identity` of its fields for records written before identities
existed): the same trial read twice counts once, the last occurrence in sorted path order winning, while
trials that differ in anything that changes the outcome (a planner parameter, the budget, the code) are
all kept and land in different rows (:mod:`towerbench.experiment.settings`).
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from towerbench.errors import ConfigError
from towerbench.experiment import results
from towerbench.experiment.settings import PlannerSetting, config_sort_key, setting_of
from towerbench.report import paper

log = logging.getLogger(__name__)

RESULTS_NAME = results.RESULTS_NAME
SPACE_ORDER = ("task", "joint", "task_free")

Record = dict[str, Any]
#: ``{variant: [records]}`` of one table, in leaderboard order.
Groups = dict[PlannerSetting, list[Record]]


@dataclass
class LoadedResults:
    """Deduplicated trial records and where they came from.

    Attributes:
        records: Valid, deduplicated records in leaderboard order (:func:`record_sort_key`).
        files: The ``results.jsonl`` files read, relative to the results directory, sorted.
        digest: SHA-256 over the files' relative paths and bytes (the inputs' fingerprint).
        n_lines: Non-blank lines read.
        n_invalid: Lines skipped (not JSON or not schema-valid).
        n_duplicates: Valid records dropped as duplicates (same trial identity) of a later one.
    """

    records: list[Record]
    files: list[str] = field(default_factory=list)
    digest: str = ""
    n_lines: int = 0
    n_invalid: int = 0
    n_duplicates: int = 0


def trial_id(record: Record) -> str:
    """The identity a record is deduplicated by: its ``trial_id``, else one computed from its fields."""
    return results.record_identity(record)


def space_rank(space: str) -> tuple[int, str]:
    """Sort key of a planning space: task, joint, then others by name."""
    return (SPACE_ORDER.index(space) if space in SPACE_ORDER else len(SPACE_ORDER), space)


def variant_sort_key(variant: PlannerSetting) -> tuple[Any, ...]:
    """Row order: :data:`~towerbench.report.paper.PLANNER_ORDER`, space, then configuration."""
    return (paper.planner_sort_key(variant.planner), space_rank(variant.space), config_sort_key(variant))


def record_sort_key(record: Record) -> tuple[Any, ...]:
    """Order of the loaded records: query file, row, region, then query, run, seed (identity breaks ties)."""
    v = setting_of(record)
    return (
        record.get("query_file") or "",
        paper.planner_sort_key(v.planner),
        record["region"],
        space_rank(v.space),
        config_sort_key(v),
        record["query"],
        record["run"],
        record["seed"],
        trial_id(record),
    )


def load_results(results_dir: str | Path) -> LoadedResults:
    """Read, validate and deduplicate every ``results.jsonl`` under ``results_dir``.

    Raises:
        ConfigError: The directory does not exist or holds no valid record.
    """
    root = Path(results_dir)
    if not root.is_dir():
        raise ConfigError(f"results directory {str(root)!r} does not exist")
    paths = sorted(root.rglob(RESULTS_NAME), key=lambda p: p.relative_to(root).as_posix())
    digest = hashlib.sha256()
    by_id: dict[str, Record] = {}
    out = LoadedResults(records=[])
    n_valid = 0
    for path in paths:
        rel = path.relative_to(root).as_posix()
        data = path.read_bytes()
        digest.update(rel.encode() + b"\0" + data + b"\0")
        out.files.append(rel)
        for lineno, line in enumerate(data.decode("utf-8", errors="replace").splitlines(), 1):
            if not line.strip():
                continue
            out.n_lines += 1
            try:
                rec = results.parse_line(line)
            except results.ResultsError as err:  # e.g. the torn last line of a killed run
                log.warning("%s:%d: not a valid trial record (%s); skipped", rel, lineno, err)
                out.n_invalid += 1
                continue
            n_valid += 1
            by_id[trial_id(rec)] = rec  # the later file (and line) wins
    out.n_duplicates = n_valid - len(by_id)
    out.records = sorted(by_id.values(), key=record_sort_key)
    out.digest = digest.hexdigest()
    if not out.records:
        raise ConfigError(f"no valid trial records in any {RESULTS_NAME} under {str(root)!r}")
    return out


def hosts(records: Iterable[Record]) -> list[dict[str, Any]]:
    """The distinct machines (the records' ``host``) the trials ran on, sorted by hostname, then the rest."""
    seen = {json.dumps(r.get("host") or {}, sort_keys=True, default=str) for r in records}
    return sorted((json.loads(h) for h in seen), key=lambda h: (str(h.get("hostname", "")), json.dumps(h)))


def commit_label(record: Record) -> str:
    """The code a trial ran: its ``code_commit`` (12 digits) plus ``+dirty``, or ``unknown`` (older records)."""
    commit = record.get("code_commit")
    if not commit:
        return "unknown"
    return commit[:12] + ("+dirty" if record.get("code_dirty") else "")


def commits(records: Iterable[Record]) -> dict[str, int]:
    """Trials per :func:`commit_label`, sorted by label."""
    counts: dict[str, int] = defaultdict(int)
    for r in records:
        counts[commit_label(r)] += 1
    return dict(sorted(counts.items()))


@dataclass(frozen=True)
class Slice:
    """One family of leaderboard tables: a planning space on one tower.

    Attributes:
        space: The planning space (``task``, ``joint``, ``task_free``).
        tower_variant: A held-out tower variant (:mod:`towerbench.tower.variants`), None for the benchmark tower.
    """

    space: str
    tower_variant: str | None = None

    @property
    def is_main(self) -> bool:
        """The paper's setting: task space on the benchmark tower (its tables are ``region<r>.md``)."""
        return self.space == "task" and self.tower_variant is None

    def sort_key(self) -> tuple[Any, ...]:
        """Main slice first, then spaces in :data:`SPACE_ORDER`, benchmark tower before variants."""
        return (space_rank(self.space), self.tower_variant is not None, self.tower_variant or "")


@dataclass(frozen=True)
class TableKey:
    """One leaderboard table: a region within a :class:`Slice`."""

    region: int
    slice: Slice

    @property
    def stem(self) -> str:
        """File stem: ``region<r>[.<space>][.<variant>]`` (the main slice keeps ``region<r>``)."""
        parts = [f"region{self.region}"]
        if self.slice.space != "task":
            parts.append(self.slice.space)
        if self.slice.tower_variant:
            parts.append(self.slice.tower_variant)
        return ".".join(parts)

    @property
    def title(self) -> str:
        """Heading: ``Region 2``, ``Region 2, joint tier``, ``Region 2, task tier, held-out tower k_bracing``."""
        out = f"Region {self.region}"
        if not self.slice.is_main:
            # "tier" is the old word for a space; kept here so the committed pages regenerate byte-identically
            out += f", {self.slice.space} tier"
        if self.slice.tower_variant:
            out += f", held-out tower `{self.slice.tower_variant}`"
        return out


def slice_of(record: Record) -> Slice:
    """The slice a record belongs to (its space and tower variant)."""
    return Slice(str(record.get("space", "task")), record.get("tower_variant"))


def slice_records(records: Iterable[Record]) -> dict[Slice, list[Record]]:
    """The leaderboard's records by slice, main slice first.

    Trials on a ``tuning`` split are left out: defaults are chosen on them, so they are not reported as
    results (``docs/planners.md`` reports them). Legacy records without a split are kept.
    """
    out: dict[Slice, list[Record]] = defaultdict(list)
    n_tuning = 0
    for rec in records:
        if rec.get("split") == "tuning":
            n_tuning += 1
            continue
        out[slice_of(rec)].append(rec)
    if n_tuning:
        log.info("left out %d tuning-split trials (the leaderboard reports test splits)", n_tuning)
    return dict(sorted(out.items(), key=lambda kv: kv[0].sort_key()))


def tables_of(records: Iterable[Record]) -> dict[TableKey, Groups]:
    """Every leaderboard table: ``{TableKey: {variant: [records]}}``, main slice first, then by region."""
    out: dict[TableKey, Groups] = {}
    for sl, recs in slice_records(records).items():
        for region, groups in group_trials(recs).items():
            out[TableKey(region, sl)] = groups
    return out


def check_commits(records: Iterable[Record], *, mixed_commits: bool = False) -> None:
    """Refuse trials from more than one ``code_commit`` (a missing commit is one group, ``unknown``).

    Raises:
        ConfigError: Several commits and not ``mixed_commits``; the message lists them.
    """
    found = sorted({r.get("code_commit") or "unknown" for r in records})
    if len(found) > 1 and not mixed_commits:
        listed = ", ".join(c if c == "unknown" else c[:12] for c in found)
        raise ConfigError(f"results from {len(found)} code commits ({listed}); pass mixed_commits=true to merge them")


def _sorted_groups(groups: Groups) -> Groups:
    return dict(sorted(groups.items(), key=lambda kv: variant_sort_key(kv[0])))


def group_trials(records: Iterable[Record]) -> dict[int, Groups]:
    """Records of the regions' frozen query sets as ``{region: {variant: [records]}}``, in leaderboard order.

    Runs on other query files (e.g. the named Tests A/B) are left out.
    """
    groups: dict[int, Groups] = defaultdict(dict)
    for rec in records:
        if rec.get("query_file") is not None:
            continue
        groups[int(rec["region"])].setdefault(setting_of(rec), []).append(rec)
    return {r: _sorted_groups(g) for r, g in sorted(groups.items())}


def group_named(records: Iterable[Record], query_file: str) -> dict[str, Groups]:
    """Records of one query file's runs as ``{query name: {variant: [records]}}``, queries by name."""
    groups: dict[str, Groups] = defaultdict(dict)
    for rec in records:
        if rec.get("query_file") == query_file:
            groups[rec.get("query_name", str(rec["query"]))].setdefault(setting_of(rec), []).append(rec)
    return {q: _sorted_groups(g) for q, g in sorted(groups.items())}


def successful_costs(trials: Iterable[Record]) -> list[float]:
    """Tool-tip path costs (cm) of the successful trials that have one."""
    return [t["cost_cm"] for t in trials if t["executable"] and t["cost_cm"] is not None]
