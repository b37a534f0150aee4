"""Leaderboard tests against synthetic, schema-valid trial records (no world, no planners needed)."""

from __future__ import annotations

import csv
import difflib
import hashlib
import io
import json
import math
import re
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from scipy import stats as sps

from towerbench import stats
from towerbench.cli import main as cli_main
from towerbench.errors import ConfigError
from towerbench.experiment import results as store
from towerbench.experiment.schema import TRIAL_SCHEMA
from towerbench.report import data, paper, plots, tables
from towerbench.report import leaderboard as lb

PLANNERS = ("ompl_rrt_connect", "bbirrt", "zz_custom", "rrt_star_connect", "ompl_prm_star")
REGIONS = (1, 2)
QUERIES = 3
RUNS = 4
N_BOOT = 300  # fewer resamples keep the tests fast; the CLI default is 2000


def synthetic_record(rng: np.random.Generator, planner: str, region: int, query: int, run: int) -> dict[str, Any]:
    """One schema-valid trial record with random but seeded numbers."""
    speed = {"bbirrt": 0.3, "rrt_star_connect": 0.6}.get(planner, 0.5)
    success = bool(rng.random() < (0.95 if planner == "bbirrt" else 0.75))
    t = float(rng.lognormal(np.log(speed * region), 0.3))
    n = int(rng.integers(3, 9))
    joint_path = rng.uniform(-1.5, 1.5, (n, 6)).tolist() if success else None
    ee_path = np.cumsum(rng.uniform(0, 0.05, (n, 3)), axis=0).tolist() if success else None
    first = t * float(rng.uniform(0.2, 0.9)) if success else None
    cost = float(rng.normal(40 + 5 * region, 3)) if success else None
    progress = []
    if success:
        c = cost * 1.5
        for tk in np.sort(rng.uniform(first, t, 3)).tolist():
            progress.append([tk, c])
            c = max(cost, c * 0.8)
        progress.insert(0, [first, cost * 1.6])
    params = {"step": 0.05, "range": 0.1 * region}
    key = json.dumps([planner, params, region, query, run], sort_keys=True)
    return {
        "trial_id": hashlib.sha256(key.encode()).hexdigest(),
        "planner": planner,
        "planner_params": params,
        "region": region,
        "query": query,
        "query_name": f"r{region}q{query}",
        "space": "task",
        "seed": 1000 * query + run,
        "run": run,
        "executable": success,
        "status": "exact" if success else "timeout",
        "time_s": t,
        "first_solution_time_s": first,
        "cost_cm": cost,
        "joint_length_rad": float(rng.uniform(1, 3)) if success else None,
        "smoothness": float(rng.uniform(0.1, 1)) if success else None,
        "min_manipulability": float(rng.uniform(0.001, 0.01)) if success else None,
        "mean_manipulability": float(rng.uniform(0.01, 0.02)) if success else None,
        "min_clearance_m": float(rng.uniform(0.005, 0.05)) if success else None,
        "collision_checks": int(rng.integers(100, 5000)),
        "motion_checks": int(rng.integers(10, 500)),
        "iterations": int(rng.integers(10, 1000)),
        "tree_sizes": [int(rng.integers(5, 50)), int(rng.integers(5, 50))],
        "joint_path": joint_path,
        "ee_path": ee_path,
        "progress": progress,
        "versions": {"towerbench": "0.1.0", "ompl": "2.0.1", "python": "3.12.3"},
        "host": {"hostname": "bench-host", "cpu": "Test CPU @ 3 GHz", "cores": 2},
        "error": None,
    }


def write_fixture(root: Path, seed: int = 7) -> list[dict[str, Any]]:
    """Two multirun-like directories of results.jsonl; returns the records that must survive dedup."""
    rng = np.random.default_rng(seed)
    recs = [
        synthetic_record(rng, p, r, q, k)
        for p in PLANNERS
        for r in REGIONS
        for q in range(QUERIES)
        for k in range(RUNS)
    ]
    a = root / "multirun" / "2026-01-01" / "0"
    b = root / "multirun" / "2026-01-02" / "0"
    a.mkdir(parents=True)
    b.mkdir(parents=True)
    half = len(recs) // 2
    stale = dict(recs[0], time_s=999.0)  # same trial_id in the earlier directory: must be replaced
    lines_a = [json.dumps(x) for x in [stale, *recs[1:half]]]
    lines_a.append(json.dumps({"planner": "bbirrt"}))  # schema-invalid
    (a / "results.jsonl").write_text("\n".join(lines_a) + "\n")
    lines_b = [json.dumps(x) for x in [recs[0], *recs[half:]]]
    (b / "results.jsonl").write_text("\n".join(lines_b) + '\n{"planner": "bbi')  # torn last line
    return recs


@pytest.fixture()
def fixture_dir(tmp_path: Path) -> tuple[Path, list[dict[str, Any]]]:
    return tmp_path / "results", write_fixture(tmp_path / "results")


@pytest.fixture()
def board(fixture_dir: tuple[Path, list[dict[str, Any]]], tmp_path: Path) -> tuple[Path, list[dict[str, Any]]]:
    results, recs = fixture_dir
    out = tmp_path / "board"
    lb.write_leaderboard(results, out, n_boot=N_BOOT, command="towerbench leaderboard results=R out=O")
    return out, recs


def read_csv(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(path.read_text())))


def md_table(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the first Markdown table in ``path`` (the main table; the matched-budget one follows)."""
    rows: list[str] = []
    for ln in path.read_text().splitlines():
        if ln.startswith("|"):
            if not ln.startswith("|---"):
                rows.append(ln)
        elif rows:
            break
    split = [[c.strip() for c in ln.strip("|").split(" | ")] for ln in rows]
    return split[0], split[1:]


def test_fixture_records_are_schema_valid() -> None:
    rng = np.random.default_rng(0)
    v = jsonschema.Draft202012Validator(TRIAL_SCHEMA)
    for p in PLANNERS:
        for _ in range(10):
            v.validate(synthetic_record(rng, p, 2, 0, 0))


def test_load_dedups_skips_invalid_and_later_wins(fixture_dir: tuple[Path, list[dict[str, Any]]]) -> None:
    results, recs = fixture_dir
    loaded = data.load_results(results)
    assert len(loaded.records) == len(recs) == len(PLANNERS) * len(REGIONS) * QUERIES * RUNS
    assert loaded.n_invalid == 2 and loaded.n_duplicates == 1
    assert loaded.files == ["multirun/2026-01-01/0/results.jsonl", "multirun/2026-01-02/0/results.jsonl"]
    first = next(r for r in loaded.records if r["trial_id"] == recs[0]["trial_id"])
    assert first["time_s"] == recs[0]["time_s"] != 999.0
    assert len({data.trial_id(r) for r in loaded.records}) == len(loaded.records)


def test_load_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        data.load_results(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="no valid trial records"):
        data.load_results(tmp_path / "empty")


def test_files_and_structure(board: tuple[Path, list[dict[str, Any]]]) -> None:
    out, _ = board
    names = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    expected = {"index.md", "leaderboard.csv", "site/index.html", "site/site.css", "site/site.js"}
    for r in REGIONS:
        expected |= {f"region{r}.md", f"region{r}.csv"}
        expected |= {f"plots/region{r}_{k}.png" for k in ("time", "cost", "anytime", "manipulability")}
    assert names == expected
    for r in REGIONS:
        header, rows = md_table(out / f"region{r}.md")
        assert header[:6] == ["Algorithm", "Time (s)", "SD (s)", "Cost (cm)", "SD", "SR (%)"]
        assert [h for h, _ in tables.MD_COLUMNS] == header
        assert all(len(row) == len(header) for row in rows)
        col = {h: i for i, h in enumerate(header)}
        planners = [row[col["Planner"]].strip("`") for row in rows]
        assert planners == ["bbirrt", "rrt_star_connect", "ompl_rrt_connect", "ompl_prm_star", "zz_custom"]
        for row in rows:
            assert 0.0 <= float(row[col["SR (%)"]]) <= 100.0
        by = {row[col["Planner"]].strip("`"): row for row in rows}
        assert by["bbirrt"][col["Algorithm"]] == "BBI-RRT* Connect"
        assert by["bbirrt"][col["Time vs BBI"]] == "—" == by["bbirrt"][col["Cost vs BBI"]]
        assert by["ompl_prm_star"][col["Algorithm"]] == "PRM-DNNCC (stand-in)"
        ref = paper.PAPER_TABLES[r]["PRM-DNNCC"]
        assert by["ompl_prm_star"][col["Paper time (s) †"]] == f"{ref.time_s:.2f}"
        assert by["ompl_prm_star"][col["Paper SR (%) †"]] == f"{ref.success_pct:.0f}"
        assert by["ompl_rrt_connect"][col["Paper time (s) †"]] == "n/a"
        text = (out / f"region{r}.md").read_text()
        assert paper.PAPER_FOOTNOTE in text
        assert f"- Trials: {len(PLANNERS) * QUERIES * RUNS} " in text
        assert "hostname=bench-host" in text and "ompl=2.0.1" in text
        assert "- Command: `towerbench leaderboard results=R out=O`" in text
    index = (out / "index.md").read_text()
    for r in REGIONS:
        assert f"(region{r}.md)" in index and f"(plots/region{r}_anytime.png)" in index
    assert "| BBI-RRT* Connect | 0.66 | 71.89 | 100 | n/a |" in index
    for p in out.glob("plots/*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 2000


def test_numbers_recomputed_from_records(board: tuple[Path, list[dict[str, Any]]]) -> None:
    out, recs = board
    combined = read_csv(out / "leaderboard.csv")
    assert len(combined) == len(PLANNERS) * len(REGIONS)
    for r in REGIONS:
        csv_rows = read_csv(out / f"region{r}.csv")
        assert csv_rows == [c for c in combined if c["region"] == str(r)]
        header, md_rows = md_table(out / f"region{r}.md")
        col = {h: i for i, h in enumerate(header)}
        ref = [x for x in recs if x["region"] == r and x["planner"] == "bbirrt"]
        for row, md in zip(csv_rows, md_rows, strict=True):
            trials = [x for x in recs if x["region"] == r and x["planner"] == row["planner"]]
            t = np.array([x["time_s"] for x in trials])
            ok = [x for x in trials if x["executable"]]
            c = np.array([x["cost_cm"] for x in ok])
            want = {
                "trials": len(trials),
                "successes": len(ok),
                "time_mean_s": t.mean(),
                "time_sd_s": t.std(ddof=1),
                "cost_mean_cm": c.mean(),
                "cost_sd_cm": c.std(ddof=1),
                "success_pct": 100.0 * len(ok) / len(trials),
                "time_median_s": np.median(t),
                "first_solution_mean_s": np.mean([x["first_solution_time_s"] for x in ok]),
                "min_manipulability_mean": np.mean([x["min_manipulability"] for x in ok]),
                "collision_checks_mean": np.mean([x["collision_checks"] for x in trials]),
            }
            for k, v in want.items():
                assert math.isclose(float(row[k]), float(v), rel_tol=1e-12), (row["planner"], k)
            # per query, then across queries: within-query SD, query-stratified bootstrap (fresh default_rng(0))
            t_q: dict[int, list[float]] = {}
            c_q: dict[int, list[float]] = {}
            for x in trials:
                t_q.setdefault(x["query"], []).append(x["time_s"])
                c_q.setdefault(x["query"], []).append(x["cost_cm"] if x["executable"] else None)
            within = math.sqrt(
                sum(((np.array(v) - np.mean(v)) ** 2).sum() for v in t_q.values())
                / sum(len(v) - 1 for v in t_q.values())
            )
            assert math.isclose(float(row["time_sd_within_s"]), within, rel_tol=1e-12)
            lo, hi = stats.stratified_bootstrap_ci(t_q, np.random.default_rng(0), N_BOOT)
            assert math.isclose(float(row["time_ci_low_s"]), lo) and math.isclose(float(row["time_ci_high_s"]), hi)
            assert float(row["time_ci_low_s"]) <= t.mean() <= float(row["time_ci_high_s"])
            if row["planner"] == "bbirrt":
                assert row["p_time_vs_reference"] == "" == row["p_cost_vs_reference"]
                assert md[col["Time vs BBI"]] == "—"
            else:
                ref_t = {q: np.median([x["time_s"] for x in ref if x["query"] == q]) for q in range(QUERIES)}
                mine_t = {q: np.median(v) for q, v in t_q.items()}
                p_t = sps.wilcoxon([mine_t[q] for q in range(QUERIES)], [ref_t[q] for q in range(QUERIES)]).pvalue
                assert math.isclose(float(row["p_time_raw"]), p_t)
                assert float(row["p_time_vs_reference"]) >= p_t  # Holm never lowers a p-value
                assert md[col["Time vs BBI"]].endswith(f"{QUERIES} queries)")
            # the Markdown shows the same numbers, formatted
            assert md[col["Time (s)"]] == f"{t.mean():.3f}"
            assert md[col["SD (s)"]] == f"{within:.3f}" and md[col["Overall SD (s)"]] == f"{t.std(ddof=1):.3f}"
            assert md[col["Cost (cm)"]] == f"{c.mean():.2f}"
            assert md[col["SR (%)"]] == f"{100.0 * len(ok) / len(trials):.1f}"
            assert md[col["Time 95 % CI (s)"]] == f"[{lo:.3f}, {hi:.3f}]"


def test_regeneration_is_byte_identical(fixture_dir: tuple[Path, list[dict[str, Any]]], tmp_path: Path) -> None:
    results, _ = fixture_dir
    texts = []
    for _ in range(2):
        out = tmp_path / "again"
        lb.write_leaderboard(results, out, make_plots=False, n_boot=N_BOOT, command="cmd")
        texts.append({p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.suffix in (".md", ".csv")})
    assert texts[0] == texts[1] and len(texts[0]) == 2 * len(REGIONS) + 2


def test_cli(fixture_dir: tuple[Path, list[dict[str, Any]]], tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    results, _ = fixture_dir
    out = tmp_path / "cli"
    assert cli_main(["leaderboard", f"results={results}", f"out={out}", "plots=false", "n_boot=50"]) == 0
    assert (out / "region1.md").exists() and not (out / "plots").exists()
    assert (
        f"`towerbench leaderboard results={results} out={out} plots=false n_boot=50`"
        in (out / "region2.md").read_text()
    )
    assert cli_main(["leaderboard", f"out={out}"]) == 2
    assert cli_main(["leaderboard", f"results={tmp_path / 'missing'}"]) == 2
    assert cli_main(["leaderboard", f"results={results}", "bogus=1"]) == 2
    assert "error" in capsys.readouterr().err


def test_stats_helpers() -> None:
    x = [1.0, 2.0, 3.0, None, float("nan"), 4.0]
    assert stats.mean(x) == 2.5 and stats.median(x) == 2.5
    assert math.isclose(stats.sample_sd(x), np.std([1, 2, 3, 4], ddof=1))
    assert math.isnan(stats.mean([])) and math.isnan(stats.sample_sd([1.0]))
    lo, hi = stats.bootstrap_mean_ci(x, np.random.default_rng(0), 2000)
    assert 1.0 < lo < 2.5 < hi < 4.0
    assert stats.bootstrap_mean_ci(x, np.random.default_rng(0)) == stats.bootstrap_mean_ci(x, np.random.default_rng(0))
    assert stats.bootstrap_mean_ci([5.0], np.random.default_rng(0)) == (5.0, 5.0)
    assert all(math.isnan(v) for v in stats.bootstrap_mean_ci([], np.random.default_rng(0)))
    rng = np.random.default_rng(3)
    a, b = rng.normal(0, 1, 40), rng.normal(1, 1, 40)
    assert math.isclose(stats.mann_whitney_p(a, b), sps.mannwhitneyu(a, b).pvalue)
    assert stats.mann_whitney_p(a, b) < 0.01
    assert stats.mann_whitney_p([1.0, 1.0], [1.0]) == 1.0
    assert math.isnan(stats.mann_whitney_p([], [1.0]))


def test_step_best_cost() -> None:
    grid = np.array([0.5, 1.0, 1.5, 2.5, 4.0])
    got = plots.step_best_cost([[1.0, 10.0], [2.0, 12.0], [3.0, 7.0]], grid)
    assert got.tolist() == [math.inf, 10.0, 10.0, 10.0, 7.0]  # running minimum, step after each time
    assert np.isinf(plots.step_best_cost([], grid)).all()


def test_paper_numbers_and_mapping() -> None:
    assert set(paper.PAPER_TABLES) == {1, 2, 3}
    for rows in paper.PAPER_TABLES.values():
        assert set(rows) == set(paper.PAPER_ALGORITHMS)
    assert paper.PAPER_TABLES[1]["A*"] == paper.PaperRow(10.58, 1.82, 46.89, 2.15, 100)
    assert paper.PAPER_TABLES[2]["MIT*"] == paper.PaperRow(0.52, 0.12, 35.12, 1.85, 98)
    assert paper.PAPER_TABLES[3]["BBI-RRT* Connect"] == paper.PaperRow(0.27, 0.06, 32.22, 1.54, 100)
    assert paper.PAPER_TABLE6["MIT*"] == paper.PaperTestARow(0.97, 75.61, 100, 64)
    assert paper.paper_row("ompl_aorrtc", 1) == paper.PAPER_TABLES[1]["MIT*"]
    assert paper.paper_row("ompl_rrt_connect", 1) is None
    assert paper.display_name("ompl_bit_star") == "MIT* (stand-in)"
    assert paper.display_name("a_star") == "A*"


def test_execution_summary_counts_planning_failures_as_failed_executions() -> None:
    trials = [
        {"execute": True, "executable": True, "executed": True, "execution_reason": "ok"},
        {"execute": True, "executable": True, "executed": False, "execution_reason": "singular"},
        {"execute": True, "executable": False, "executed": None, "execution_reason": None},
        {"execute": False, "executable": True, "executed": None, "execution_reason": None},  # not an execution run
    ]
    s = tables.execution_summary(trials)
    assert s["execution_trials"] == 3
    assert s["execution_pct"] == pytest.approx(100 / 3)
    assert s["execution_reasons"] == {"ok": 1, "singular": 1}
    assert math.isnan(tables.execution_summary(trials[3:])["execution_pct"])


# --------------------------------------------------------------------------- rows are variants
REPO = Path(__file__).resolve().parents[2]


def write_results(path: Path, recs: list[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(r) + "\n" for r in recs))


def sweep_records(rng: np.random.Generator, planner: str, params: dict[str, Any], **kw: Any) -> list[dict[str, Any]]:
    """One setting's trials in region 2 (6 trials), with identities that include the setting."""
    out = []
    for q in range(3):
        for k in range(2):
            rec = synthetic_record(rng, planner, 2, q, k)
            rec.update({"planner_params": params, "time_limit": 2.0, **kw})
            key = json.dumps([planner, params, q, k, sorted(kw.items())], sort_keys=True)
            rec["trial_id"] = hashlib.sha256(key.encode()).hexdigest()
            out.append(rec)
    return out


def test_a_sweep_gives_one_labelled_row_per_setting(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(11)
    base = {"eta": 0.05, "refine_iterations": 0}
    sets = {ri: sweep_records(rng, "bbirrt", {**base, "refine_iterations": ri}) for ri in (40, 5)}
    other = sweep_records(rng, "rrt_star_connect", {"eta": 0.05})
    write_results(tmp_path / "r" / "0" / "results.jsonl", sets[40] + other)
    write_results(tmp_path / "r" / "1" / "results.jsonl", sets[5])
    legends: list[list[str]] = []
    real_box = plots.box_plot
    monkeypatch.setattr(plots, "box_plot", lambda d, *a: legends.append(list(d)) or real_box(d, *a))
    out = tmp_path / "board"
    lb.write_leaderboard(tmp_path / "r", out, n_boot=N_BOOT, command="c")

    rows = read_csv(out / "region2.csv")
    want = ["BBI-RRT* Connect [refine_iterations=5]", "BBI-RRT* Connect [refine_iterations=40]", "RRT* Connect"]
    assert [r["algorithm"] for r in rows] == want  # numeric order of the setting, not string order
    assert [r["planner"] for r in rows] == ["bbirrt", "bbirrt", "rrt_star_connect"]
    for row, trials in zip(rows, [sets[5], sets[40], other], strict=True):
        assert int(row["trials"]) == len(trials) == 6
        assert float(row["time_mean_s"]) == pytest.approx(np.mean([t["time_s"] for t in trials]), rel=1e-12)
    header, md_rows = md_table(out / "region2.md")
    col = {h: i for i, h in enumerate(header)}
    labels = ["bbirrt [refine_iterations=5]", "bbirrt [refine_iterations=40]", "rrt_star_connect"]
    assert [r[col["Planner"]].strip("`") for r in md_rows] == labels
    # two settings of the reference planner under the same budget: no arbitrary reference for the rank tests
    assert md_rows[2][col["Time vs BBI"]].startswith("not tested") and md_rows[0][col["Time vs BBI"]] == "—"
    text = (out / "region2.md").read_text()
    assert "- Trials: 18 (2 planners; deduplicated by trial identity)" in text
    assert "0 duplicates dropped" in text
    assert legends == [labels, labels]  # the plots show the same rows under the same labels


def test_reference_row_matches_the_budget(tmp_path: Path) -> None:
    """A bbirrt budget sweep: each other row is tested against the bbirrt row with its own time limit."""
    rng = np.random.default_rng(12)
    recs = []
    for tl in (1.0, 2.0):
        recs += sweep_records(rng, "bbirrt", {"eta": 0.05}, time_limit=tl)
    recs += sweep_records(rng, "ompl_rrt_connect", {}, time_limit=2.0)
    write_results(tmp_path / "r" / "results.jsonl", recs)
    loaded = data.load_results(tmp_path / "r")
    rows = tables.region_rows(2, data.group_trials(loaded.records)[2], n_boot=N_BOOT)
    assert [r["label"] for r in rows] == ["bbirrt [time_limit=1.0]", "bbirrt [time_limit=2.0]", "ompl_rrt_connect"]
    ref = [t for t in recs if t["planner"] == "bbirrt" and t["time_limit"] == 2.0]
    mine = [t for t in recs if t["planner"] == "ompl_rrt_connect"]

    def medians(trials: list[dict[str, Any]]) -> list[float]:
        return [float(np.median([t["time_s"] for t in trials if t["query"] == q])) for q in range(3)]

    p = sps.wilcoxon(medians(mine), medians(ref)).pvalue
    assert rows[2]["p_time_raw"] == pytest.approx(p)


def test_the_same_trial_in_two_files_counts_once(tmp_path: Path) -> None:
    rng = np.random.default_rng(13)
    recs = sweep_records(rng, "bbirrt", {"eta": 0.05})
    write_results(tmp_path / "r" / "a" / "results.jsonl", recs)
    write_results(tmp_path / "r" / "b" / "results.jsonl", [dict(r, time_s=r["time_s"] + 1.0) for r in recs])
    loaded = data.load_results(tmp_path / "r")
    assert len(loaded.records) == len(recs) and loaded.n_duplicates == len(recs)
    assert [r["time_s"] for r in loaded.records] == [r["time_s"] + 1.0 for r in recs]  # the later file wins
    rows = tables.region_rows(2, data.group_trials(loaded.records)[2], n_boot=N_BOOT)
    assert len(rows) == 1 and rows[0]["trials"] == len(recs) and rows[0]["label"] == "bbirrt"


def test_trials_of_two_code_versions_are_two_rows(tmp_path: Path) -> None:
    """Same planner, query, run and seed but another commit: a different trial, kept and shown apart."""
    rng = np.random.default_rng(14)
    old = sweep_records(rng, "bbirrt", {"eta": 0.05}, code_commit="a" * 40)
    new = sweep_records(rng, "bbirrt", {"eta": 0.05}, code_commit="b" * 40)
    write_results(tmp_path / "r" / "results.jsonl", old + new)
    loaded = data.load_results(tmp_path / "r")
    assert len(loaded.records) == 12 and loaded.n_duplicates == 0
    rows = tables.region_rows(2, data.group_trials(loaded.records)[2], n_boot=N_BOOT)
    assert [r["label"] for r in rows] == [f"bbirrt [code_commit={'a' * 40}]", f"bbirrt [code_commit={'b' * 40}]"]
    assert [r["trials"] for r in rows] == [6, 6]


def test_records_without_trial_id_get_their_identity_from_the_fields(tmp_path: Path) -> None:
    rng = np.random.default_rng(15)
    recs = sweep_records(rng, "bbirrt", {"eta": 0.05})
    for r in recs:
        del r["trial_id"]  # as written before identities existed
    rerun = [dict(r, time_s=r["time_s"] + 1.0) for r in recs]  # same fields, another outcome: same trial
    longer = [dict(r, time_limit=5.0) for r in recs]  # another budget: another trial
    write_results(tmp_path / "r" / "a" / "results.jsonl", recs)
    write_results(tmp_path / "r" / "b" / "results.jsonl", rerun + longer)
    loaded = data.load_results(tmp_path / "r")
    assert loaded.n_duplicates == len(recs) and len(loaded.records) == 2 * len(recs)
    assert {data.trial_id(r) for r in loaded.records} == {store.trial_identity(r) for r in rerun + longer}
    rows = tables.region_rows(2, data.group_trials(loaded.records)[2], n_boot=N_BOOT)
    assert [(r["label"], r["trials"]) for r in rows] == [("bbirrt [time_limit=2.0]", 6), ("bbirrt [time_limit=5.0]", 6)]


#: The command in leaderboard/README.md (the committed results span the commits of the protocol's sweeps).
COMMITTED_COMMAND = "towerbench leaderboard results=leaderboard/results out=leaderboard mixed_commits=true"


@pytest.mark.slow
def test_the_committed_leaderboard_regenerates_byte_identically(tmp_path: Path) -> None:
    """The command in leaderboard/README.md, run on the committed results, reproduces the committed tables."""
    assert COMMITTED_COMMAND in (REPO / "leaderboard" / "README.md").read_text()
    out = tmp_path / "leaderboard"
    # the tables only (plots and the page are tested on small results elsewhere; on the 4468 committed trials
    # they cost most of a minute): index.md then lacks its "## Plots" list, which must name the committed PNGs
    written = lb.write_leaderboard(
        REPO / "leaderboard" / "results",
        out,
        command=COMMITTED_COMMAND,
        mixed_commits=True,
        make_plots=False,
        site=False,
    )
    names = [p.relative_to(out).as_posix() for p in written if p.suffix in (".md", ".csv")]
    assert "index.md" in names and "region1.md" in names
    index = (REPO / "leaderboard" / "index.md").read_text()
    head, plots = index.split("\n## Plots\n", 1)
    plots, tail = plots.split("\n## ", 1) if "\n## " in plots else (plots, None)
    linked = set(re.findall(r"\(plots/([^)]+\.png)\)", plots))
    assert linked and linked <= {p.name for p in (REPO / "leaderboard" / "plots").glob("*.png")}
    without_plots = head.rstrip("\n") + "\n" + ("" if tail is None else "\n## " + tail)
    for name in names:
        got, committed = (out / name).read_bytes(), (REPO / "leaderboard" / name).read_bytes()
        if name == "index.md":
            committed = without_plots.encode()
        diff = difflib.unified_diff(committed.decode().splitlines(), got.decode().splitlines(), lineterm="", n=0)
        assert got == committed, f"{name} differs from the committed file:\n" + "\n".join(list(diff)[:20])


# --------------------------------------------------------------------------- results from many machines
def cluster_results(root: Path, commits: dict[str, dict[str, Any]]) -> None:
    """One job dir per (host, commit): ``{hostname: {code_commit, code_dirty}}``, 6 trials each."""
    rng = np.random.default_rng(16)
    for i, (host, code) in enumerate(commits.items()):
        recs = sweep_records(rng, "bbirrt", {"eta": 0.05}, **code, job=i)
        for r in recs:
            r.pop("job")
            r["host"] = {**r["host"], "hostname": host}
        write_results(root / f"{i}_bbirrt_region2" / "results.jsonl", recs)


def test_leaderboard_names_the_hosts_and_commits_it_merged(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    c = "c" * 40
    jobs = {"node-b": {"code_commit": c, "code_dirty": False}, "node-a": {"code_commit": c, "code_dirty": True}}
    cluster_results(tmp_path / "sweep", jobs)
    args = ["leaderboard", f"results={tmp_path / 'sweep'}", f"out={tmp_path / 'o'}", "plots=false", "site=false"]
    with caplog.at_level("INFO", logger="towerbench.report.leaderboard"):
        assert cli_main([*args, "n_boot=50"]) == 0
    (line,) = [r.getMessage() for r in caplog.records if r.getMessage().startswith("merging")]
    assert line == (
        "merging 12 trials from 2 results.jsonl files; hosts: node-a, node-b; "
        f"commits: {c[:12]} (6 trials), {c[:12]}+dirty (6 trials)"
    )
    loaded = data.load_results(tmp_path / "sweep")
    assert [h["hostname"] for h in data.hosts(loaded.records)] == ["node-a", "node-b"]
    index = (tmp_path / "o" / "index.md").read_text()
    assert "Machine: cores=2, cpu=Test CPU @ 3 GHz, hostname=node-a" in index
    assert f"- Code commits: {c[:12]} (6 trials), {c[:12]}+dirty (6 trials)" in index  # the tables say it too


def test_results_of_several_commits_are_refused_unless_asked(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    jobs = {
        "node-a": {"code_commit": "a" * 40, "code_dirty": False},
        "node-b": {"code_commit": "b" * 40, "code_dirty": False},
        "node-c": {},  # written before records carried the commit: "unknown"
    }
    cluster_results(tmp_path / "sweep", jobs)
    args = ["leaderboard", f"results={tmp_path / 'sweep'}", f"out={tmp_path / 'o'}", "plots=false", "site=false"]
    assert cli_main([*args, "n_boot=50"]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line == (
        f"towerbench: error: results from 3 code commits ({'a' * 12}, {'b' * 12}, unknown); "
        "pass mixed_commits=true to merge them"
    )
    assert not (tmp_path / "o").exists()  # refused before anything was written
    assert cli_main([*args, "n_boot=50", "mixed_commits=maybe"]) == 2
    assert cli_main([*args, "n_boot=50", "mixed_commits=true"]) == 0
    assert len(read_csv(tmp_path / "o" / "region2.csv")) == 3  # one row per commit


def test_one_commit_or_none_recorded_is_not_mixed() -> None:
    data.check_commits([{"code_commit": "a" * 40, "code_dirty": True}, {"code_commit": "a" * 40}])
    data.check_commits([{}, {"code_commit": None}])  # older records: one group, "unknown"
    with pytest.raises(ConfigError, match=r"2 code commits \(aaaaaaaaaaaa, unknown\)"):
        data.check_commits([{"code_commit": "a" * 40}, {}])
    data.check_commits([{"code_commit": "a" * 40}, {}], mixed_commits=True)
