"""Typed, ranged planner parameters (towerbench.planner.Param), budgets and deadlines."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pytest

from towerbench.errors import ConfigError
from towerbench.planner import (
    Budget,
    Deadline,
    Param,
    Planner,
    available_planners,
    get_planner_class,
    make_planner,
    param_specs,
    validate_params,
)

PLANNERS = available_planners()


def _bad_values(spec: Param) -> list[Any]:
    """Values of every wrong kind for ``spec``: wrong types, out of range, non-finite, null."""
    bad: list[Any] = []
    if not spec.nullable:
        bad.append(None)
    types = spec.type if isinstance(spec.type, tuple) else (spec.type,)
    if spec.type is None:
        return bad
    if bool in types:
        bad += ["maybe", "true", 1, 0.0]
    if int in types:
        bad += [2.5, True]
        if str not in types:
            bad.append("abc")
    if float in types:
        bad += ["abc", True, math.nan]
        if spec.finite:
            bad += [math.inf, -math.inf]
    if (int in types or float in types) and spec.low is not None:
        bad.append(spec.low - 1)
        if not spec.low_inclusive:
            bad.append(spec.low)
    if (int in types or float in types) and spec.high is not None:
        bad.append(spec.high + 1)
        if not spec.high_inclusive:
            bad.append(spec.high)
    if str in types and int not in types:
        bad.append(3)
    return bad


def _cases() -> list[Any]:
    cases = []
    for name in PLANNERS:
        cls = get_planner_class(name)
        for key, spec in param_specs(cls).items():
            for value in _bad_values(spec):
                cases.append(pytest.param(name, key, value, id=f"{name}-{key}-{value!r}"))
    return cases


@pytest.mark.parametrize("name", PLANNERS)
def test_every_planner_declares_a_spec_for_each_parameter(name: str) -> None:
    cls = get_planner_class(name)
    assert set(cls.params_spec) == set(cls.defaults), name  # none of towerbench's own falls back on inference
    resolved = validate_params(cls, {})
    assert resolved == cls.defaults  # the defaults themselves are legal
    for key, spec in cls.params_spec.items():
        assert isinstance(spec, Param) and spec.describe(), (name, key)


@pytest.mark.parametrize(("name", "key", "value"), _cases())
def test_every_spec_rejects_each_bad_value_kind(name: str, key: str, value: Any) -> None:
    with pytest.raises(ConfigError) as info:
        make_planner(name, **{key: value})
    msg = str(info.value)
    assert msg.startswith(f"planner {name}: parameter {key}={value!r} "), msg
    assert "expected" in msg and "\n" not in msg


@pytest.mark.parametrize(
    ("key", "value", "reason"),
    [
        ("eta", "abc", "has type str"),
        ("refine_iterations", "abc", "has type str"),
        ("bas", "maybe", "has type str"),
        ("refine_iterations", 2.5, "has type float"),
        ("goal_bias", 2, "is out of range"),
        ("alpha", 7, "is out of range"),
        ("objective_k", -1, "is out of range"),
        ("step_size", math.nan, "is not finite"),
        ("step_size", 0, "is out of range"),
        ("bas", "true", "has type str"),  # Hydra gives real booleans; a string is a mistake
        ("refine_iterations", True, "has type bool"),  # a bool is not an int
    ],
)
def test_issue_probes_raise_config_errors(key: str, value: Any, reason: str) -> None:
    with pytest.raises(ConfigError, match=rf"^planner bbirrt: parameter {key}=.* {reason}; expected "):
        make_planner("bbirrt", **{key: value})


def test_good_values_are_accepted_and_normalized() -> None:
    planner = make_planner("bbirrt", alpha=1, goal_bias=np.float64(0.0), refine_iterations=np.int64(3), step_size=None)
    assert planner.params["alpha"] == 1.0 and isinstance(planner.params["alpha"], float)
    assert type(planner.params["goal_bias"]) is float and type(planner.params["refine_iterations"]) is int
    assert planner.params["step_size"] is None  # null = auto
    assert make_planner("bbirrt", objective_k=0).params["objective_k"] == 0  # 0 = all nodes, documented
    assert make_planner("a_star", heuristic_weight=0).params["heuristic_weight"] == 0.0  # Dijkstra


def test_unknown_key_names_the_planner() -> None:
    with pytest.raises(ConfigError, match=r"^planner bbirrt: unknown parameter\(s\) \['no_such'\]"):
        validate_params(get_planner_class("bbirrt"), {"no_such": 1})


def test_plugin_without_spec_is_inferred_from_defaults() -> None:
    class Plugin(Planner):
        name = "plugin"
        defaults = {"n": 3, "x": 0.5, "flag": True, "label": "a", "auto": None, "cap": math.inf}

    assert validate_params(Plugin, {"n": 4, "auto": [1, 2], "cap": 10})["cap"] == 10.0
    for key, value in [
        ("n", 2.5),
        ("n", "4"),
        ("x", "abc"),
        ("x", math.nan),
        ("flag", "yes"),
        ("flag", 1),
        ("label", 3),
        ("n", None),
    ]:
        with pytest.raises(ConfigError, match=rf"planner plugin: parameter {key}="):
            Plugin(**{key: value})
    Plugin(cap=math.inf)  # a non-finite default allows non-finite values


def test_partial_spec_infers_the_rest() -> None:
    class Plugin(Planner):
        name = "partial"
        defaults = {"k": 1, "w": 0.5}
        params_spec = {"k": Param(int, low=1)}

    with pytest.raises(ConfigError, match=r"parameter k=0 is out of range; expected an int >= 1"):
        Plugin(k=0)
    with pytest.raises(ConfigError, match=r"parameter w='x' has type str; expected a float"):
        Plugin(w="x")
    assert Plugin(w=-3).params == {"k": 1, "w": -3.0}  # inferred: any finite float


def test_param_describe_and_choices() -> None:
    assert Param(float, low=0.0, high=1.0).describe() == "a float in [0, 1]"
    assert Param(float, low=0.0, low_inclusive=False, nullable=True).describe() == "a float > 0 or null"
    assert Param(int, low=1).describe() == "an int >= 1"
    mode = Param(str, choices=("a", "b"))
    assert mode.check("a") == ("a", None) and mode.check("c")[1] == "is not an allowed choice"
    assert "one of 'a', 'b'" in mode.describe()


# ---------------------------------------------------------------------------------------------- budgets
@pytest.mark.parametrize(
    "kwargs",
    [
        {"max_iterations": 2.5},
        {"max_iterations": True},
        {"max_iterations": "5"},
        {"max_iterations": 0},
        {"time_limit": "5"},
        {"time_limit": True},
        {"time_limit": math.nan},
        {"time_limit": -1.0},
        {"stop_at_first": "yes"},
        {"time_limit": math.inf},  # unbounded
    ],
)
def test_bad_budgets_raise(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        Budget(**kwargs)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"time_limit": -1.0},
        {"time_limit": "5"},
        {"max_iterations": 0},
        {"stop_at_first": "yes"},
        {"time_limit": math.inf},
    ],
)
def test_the_run_config_shows_the_budgets_own_message(kwargs: dict) -> None:
    from towerbench.experiment.config import validate

    with pytest.raises(ConfigError) as direct:
        Budget(**kwargs)
    with pytest.raises(ConfigError) as via_config:
        validate({"planner": {"name": "bbirrt"}, "region": 2, **kwargs})
    assert str(via_config.value) == str(direct.value) and "\n" not in str(direct.value)


def test_one_space_rule_one_message() -> None:
    from towerbench.experiment.config import validate
    from towerbench.planner import check_space
    from towerbench.testing import ToyProblem

    cls = get_planner_class("a_star")
    check_space(cls, "task")  # supported: no error
    with pytest.raises(ConfigError) as direct:
        check_space(cls, "joint")
    with pytest.raises(ConfigError) as via_config:
        validate({"planner": {"name": "a_star"}, "region": 2, "space": "joint"})
    prob = ToyProblem.wall(6)
    prob.space = "joint"
    with pytest.raises(ConfigError) as via_solve:
        make_planner("a_star").solve(prob, Budget(time_limit=1.0), 0)
    expected = "planner 'a_star' does not support space 'joint' (it supports ['task'])"
    assert str(direct.value) == str(via_config.value) == str(via_solve.value) == expected
    assert prob.n_collision_checks == 0  # refused before any check


def test_budget_normalizes_numeric_types() -> None:
    b = Budget(time_limit=np.int64(2), max_iterations=np.int64(5), stop_at_first=np.bool_(True))
    assert b == Budget(2.0, 5, True)
    assert type(b.time_limit) is float and type(b.max_iterations) is int and b.stop_at_first is True


def test_deadline_from_budget() -> None:
    budget = Budget(time_limit=100.0, max_iterations=7)
    d = budget.deadline()
    assert isinstance(d, Deadline) and d.budget is budget
    assert not d.expired() and 99.0 < d.remaining() <= 100.0 and 0.0 <= d.elapsed() < 1.0
    assert d.max_iterations == 7 and d.iteration_cap(3) == 3 and d.time_limit == 100.0 and not d.stop_at_first
    past = budget.deadline(t0=time.perf_counter() - 200.0)
    assert past.expired() and past.remaining() == 0.0 and past.elapsed() >= 200.0
    forever = Budget(time_limit=math.inf, stop_at_first=True).deadline()
    assert not forever.expired() and forever.remaining() == math.inf
