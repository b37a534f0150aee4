"""``towerbench first-solution``: table parsing, the rendered verdicts, refusal of bad input, one real table."""

from __future__ import annotations

import io

import pytest

from towerbench.errors import ConfigError, TowerbenchError
from towerbench.queries.model import load_split
from towerbench.studies.first_solution import Row, first_solution_main, parse_table, render, screened_test_tables


def test_parse_table_forms() -> None:
    assert parse_table("task:2") == ("task", 2, None)
    assert parse_table("task:2:heavy_legs") == ("task", 2, "heavy_legs")
    for bad in ("task", "task:x", "a:1:b:c"):
        with pytest.raises(ConfigError):
            parse_table(bad)


def test_default_tables_are_the_packaged_test_sets() -> None:
    tables = screened_test_tables()
    for t in ("task:1", "task:2", "task:3", "joint:2", "task_free:3", "task:2:heavy_legs", "task:1:k_bracing"):
        assert t in tables
    assert len(tables) == len(set(tables))
    for t in tables:  # each names a set that loads
        space, region, variant = parse_table(t)
        assert load_split(region, "test", space=space, variant=variant)


def test_render_counts_the_tables_below() -> None:
    rows = [
        Row("task:1", 8, 0.010, 0.020, 300, 400, 5, 9),  # below
        Row("joint:2", 4, 0.015, 0.011, 1900, 1700, 7, 10),  # not below
        Row("joint:3", 4, 0.011, 0.011, 900, 900, 4, 4),  # a tie is not below
    ]
    text = render(rows, "bbirrt", "ompl_rrt_connect", 5, "towerbench first-solution")
    body = [ln for ln in text.splitlines() if ln.startswith("| task") or ln.startswith("| joint")]
    assert [ln.split("|")[6].strip() for ln in body] == ["yes", "no", "no"]
    assert "| 0.50 |" in body[0] and "1900 / 1700" in body[1]
    assert "Below in 1 of 3 tables." in text
    # joint:2 checked more (the search), joint:3 the same (the planner's own work)
    assert "in 1 of these 2 tables (joint:2)" in text and "in 1 (joint:3) it checked no more" in text


def test_bad_input_is_refused_before_any_world() -> None:
    with pytest.raises(ConfigError):
        first_solution_main(["tables=[task]"])
    with pytest.raises(ConfigError):
        first_solution_main(["seeds=0"])
    with pytest.raises(TowerbenchError, match="unknown planner 'nope'"):
        first_solution_main(["planner=nope"])


@pytest.mark.slow
def test_one_table_end_to_end(tmp_path) -> None:  # noqa: ANN001
    out = io.StringIO()
    path = tmp_path / "fs.md"
    assert first_solution_main(["tables=[joint:3]", "seeds=1", f"out={path}"], out=out) == 0
    text = path.read_text()
    row = next(ln for ln in text.splitlines() if ln.startswith("| joint:3 "))
    cells = [c.strip() for c in row.split("|")[1:-1]]
    assert cells[1] == "4"  # the four test queries of region 3's joint space
    first, base = float(cells[2]), float(cells[3])
    assert first > 0 and base > 0 and cells[5] == ("yes" if first < base else "no")
    assert "Below in" in out.getvalue()
