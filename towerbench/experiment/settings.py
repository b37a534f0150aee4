"""Planner settings: a planner together with the configuration its trials ran under.

("Setting", not "variant": a *tower variant* is a held-out tower, :mod:`towerbench.tower.variants`.)

A parameter sweep (``planner.params.refine_iterations=0,40``) runs one planner in several configurations;
each configuration is its own :class:`PlannerSetting`, so the leaderboard and the OMPL log show one row (one
planner entry) per setting instead of merging them. A setting is labelled by what differs between the
settings of its planner that are shown together: ``bbirrt [refine_iterations=0]`` next to
``bbirrt [refine_iterations=40]``; a planner with a single configuration is labelled by its name alone.

The configuration is every trial-identity field (:data:`towerbench.experiment.results.IDENTITY_FIELDS`) that
stays fixed across the trials of one setting: the planner's resolved parameters, the budget, margin,
collision backend, query file, execution, and the code (towerbench version, commit, dirty tree), so trials
of two code versions are never pooled into one row either.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from towerbench.experiment.results import CODE_FIELDS, SETTING_FIELDS

#: Record fields of the run settings (every identity field that is neither per-trial nor a planner param).
RUN_FIELDS: tuple[str, ...] = (*SETTING_FIELDS, *CODE_FIELDS)
#: Label of the towerbench version (read from the record's ``versions``) in a configuration.
VERSION_FIELD = "towerbench"
#: Settings that decide whether two planners' trials are comparable (same budget, same problems).
BUDGET_FIELDS: tuple[str, ...] = SETTING_FIELDS
_SETTING_FIELDS = (*RUN_FIELDS, VERSION_FIELD)
_SETTING_RANK = {f: i for i, f in enumerate(_SETTING_FIELDS)}
#: Shown for a parameter one configuration has and another lacks.
UNSET = "unset"

Record = dict[str, Any]


def configuration(record: Mapping[str, Any]) -> dict[str, Any]:
    """The flat configuration of a trial: planner parameters by name, then the run settings.

    A planner parameter whose name collides with a run setting is kept as ``planner_params.<name>``.
    Missing run settings (records written before a field existed) count as ``None``.
    """
    out: dict[str, Any] = {}
    for name, value in (record.get("planner_params") or {}).items():
        out[f"planner_params.{name}" if name in _SETTING_RANK else str(name)] = value
    for name in RUN_FIELDS:
        out[name] = record.get(name)
    out[VERSION_FIELD] = (record.get("versions") or {}).get("towerbench")
    return out


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)


@dataclass(frozen=True)
class PlannerSetting:
    """One row key: a planner in one planning space under one configuration.

    Attributes:
        planner: Registry name.
        space: Planning space (``task`` or ``joint``).
        config: Canonical JSON of :func:`configuration` (hashable and stable across processes).
    """

    planner: str
    space: str
    config: str

    @property
    def settings(self) -> dict[str, Any]:
        """The configuration as a dict."""
        return json.loads(self.config)

    def budget(self) -> tuple[Any, ...]:
        """The :data:`BUDGET_FIELDS` values (what must match for a fair comparison of two planners)."""
        s = self.settings
        return tuple(_canonical(s.get(f)) for f in BUDGET_FIELDS)


def setting_of(record: Mapping[str, Any]) -> PlannerSetting:
    """The :class:`PlannerSetting` a trial record belongs to."""
    return PlannerSetting(str(record["planner"]), str(record["space"]), _canonical(configuration(record)))


def _value_key(value: Any) -> tuple[int, Any]:
    """A total order over JSON values: null, booleans and numbers (numerically), strings, the rest."""
    if value is None:
        return (0, 0.0)
    if isinstance(value, (bool, int, float)):
        return (1, float(value))
    if isinstance(value, str):
        return (2, value)
    return (3, _canonical(value))


def _field_key(name: str) -> tuple[int, str]:
    """Planner parameters first (by name), then the run settings in :data:`RUN_FIELDS` order."""
    return (1 + _SETTING_RANK[name], "") if name in _SETTING_RANK else (0, name)


def config_sort_key(setting: PlannerSetting) -> tuple[Any, ...]:
    """Sort key of a setting's configuration (numbers numerically: ``refine_iterations=5`` before ``=40``)."""
    s = setting.settings
    return tuple((_field_key(k), _value_key(s[k])) for k in sorted(s, key=_field_key))


def differing_fields(configs: Iterable[Mapping[str, Any]]) -> list[str]:
    """Configuration fields whose value is not the same in all ``configs`` (a missing field differs)."""
    configs = list(configs)
    names = {k for c in configs for k in c}
    out = []
    for name in names:
        values = {_canonical(c[name]) if name in c else UNSET for c in configs}
        if len(values) > 1:
            out.append(name)
    return sorted(out, key=_field_key)


def _show(value: Any) -> str:
    if isinstance(value, str):
        return value
    return json.dumps(value, sort_keys=True, default=str)


def setting_suffixes(settings_: Iterable[PlannerSetting]) -> dict[PlannerSetting, str]:
    """The label suffix of each setting: ``" [k=v, ...]"`` naming what differs, ``""`` if alone.

    Settings are compared with the other settings of the same planner in the same space; a planner
    shown with one configuration gets no suffix, so its label is its name.
    """
    by_planner: dict[tuple[str, str], list[PlannerSetting]] = {}
    for v in dict.fromkeys(settings_):
        by_planner.setdefault((v.planner, v.space), []).append(v)
    out: dict[PlannerSetting, str] = {}
    for group in by_planner.values():
        if len(group) == 1:
            out[group[0]] = ""
            continue
        settings = {v: v.settings for v in group}
        fields = differing_fields(settings.values())
        for v, s in settings.items():
            shown = ", ".join(f"{f}={_show(s[f]) if f in s else UNSET}" for f in fields)
            out[v] = f" [{shown}]"
    return out
