"""The leaderboard's statistics against textbook and hand-computed cases (per query, then across queries)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from towerbench import stats


def test_holm_on_a_textbook_p_vector() -> None:
    # sorted 0.005, 0.01, 0.03, 0.04 -> 4·0.005, 3·0.01, 2·0.03, max(1·0.04, 0.06): back in input order
    got = stats.holm([0.01, 0.04, 0.03, 0.005])
    assert got == pytest.approx([0.03, 0.06, 0.06, 0.02])
    # an untested comparison stays NaN and does not count towards m
    got = stats.holm([0.01, math.nan, 0.04])
    assert got[0] == pytest.approx(0.02) and math.isnan(got[1]) and got[2] == pytest.approx(0.04)
    assert stats.holm([0.9, 0.8]) == [1.0, 1.0]  # capped at 1
    assert stats.holm([]) == []


def test_wilcoxon_against_a_hand_computed_case() -> None:
    # differences 1, -2, 3, 4, 5: ranks 1..5, W- = 2; exact two-sided p = 2·#{subsets with sum ≤ 2}/2^5 = 6/32
    b = {q: 10.0 for q in range(5)}
    a = {q: 10.0 + d for q, d in enumerate([1.0, -2.0, 3.0, 4.0, 5.0])}
    t = stats.wilcoxon_paired(a, b)
    assert t.n_pairs == 5 and t.p == pytest.approx(6 / 32)
    # Hodges–Lehmann: median of the 15 Walsh averages of (1, -2, 3, 4, 5)
    d = np.array([1.0, -2.0, 3.0, 4.0, 5.0])
    walsh = sorted((d[i] + d[j]) / 2 for i in range(5) for j in range(i, 5))
    assert t.shift == pytest.approx(walsh[7])


def test_wilcoxon_pairs_by_query_and_handles_degenerate_cases() -> None:
    a = {0: 1.0, 1: 2.0, 2: 3.0, "only_a": 9.0}
    b = {0: 1.0, 1: 2.0, 2: 3.0, "only_b": 0.0}
    t = stats.wilcoxon_paired(a, b)
    assert t.n_pairs == 3 and t.p == 1.0 and t.shift == 0.0  # identical on every shared query
    none = stats.wilcoxon_paired({0: 1.0}, {1: 1.0})
    assert none.n_pairs == 0 and math.isnan(none.p)


def test_verdict_names_the_worse_planner_with_its_corrected_p() -> None:
    # six queries, all slower: exact p = 2/64
    a = {q: 2.0 + q for q in range(6)}
    b = {q: 1.0 for q in range(6)}
    t = stats.wilcoxon_paired(a, b)
    assert t.p == pytest.approx(2 / 64) and t.shift > 0
    assert stats.verdict(t, t.p, "bbirrt") == "worse than bbirrt (p_Holm 0.031, 6 queries)"
    assert stats.verdict(t, t.p, "bbirrt", lower_is_better=False).startswith("better than bbirrt")
    assert stats.verdict(t, 0.2, "bbirrt").startswith("no difference shown vs bbirrt (p_Holm 0.2")
    assert stats.verdict(stats.PairedTest(0, math.nan, math.nan), math.nan, "bbirrt").startswith("not tested")
    assert stats.format_p(3.2e-18) == "3.2e-18" and stats.format_p(math.nan) == "n/a"


def test_within_query_sd_pools_the_queries() -> None:
    values = {"q1": [1.0, 3.0], "q2": [10.0, 14.0], "q3": [5.0], "q4": [None]}
    # s1² = 2, s2² = 8, one degree of freedom each; q3 and q4 add none
    assert stats.within_query_sd(values) == pytest.approx(math.sqrt(5.0))
    assert stats.sample_sd([1.0, 3.0, 10.0, 14.0]) > 5.0  # the overall SD mixes in the query difference
    assert stats.within_query_sd({"a": [4.0] * 5, "b": [7.0] * 5}) == 0.0  # deterministic planner
    assert math.isnan(stats.within_query_sd({"a": [1.0]}))
    assert stats.per_query_medians({"a": [3.0, 1.0, 2.0], "b": [None]}) == {"a": 2.0}


def test_stratified_bootstrap_resamples_queries_then_trials() -> None:
    # two queries, constant within each: the resampled mean is 0, 5 or 10 with probabilities 1/4, 1/2, 1/4,
    # so the 95 % interval is [0, 10]; a bootstrap over the six trials as if independent is much narrower
    values = {"a": [0.0, 0.0, 0.0], "b": [10.0, 10.0, 10.0]}
    lo, hi = stats.stratified_bootstrap_ci(values, np.random.default_rng(0), 4000)
    assert (lo, hi) == (0.0, 10.0)
    naive = stats.bootstrap_mean_ci([0.0] * 3 + [10.0] * 3, np.random.default_rng(0), 4000)
    assert naive[0] > 0.0 and naive[1] < 10.0
    # one query: only the trials vary; deterministic for a seed; bounds bracket the mean
    one = {"a": [1.0, 2.0, 3.0, 4.0]}
    ci = stats.stratified_bootstrap_ci(one, np.random.default_rng(3), 2000)
    assert ci == stats.stratified_bootstrap_ci(one, np.random.default_rng(3), 2000)
    assert 1.0 <= ci[0] < 2.5 < ci[1] <= 4.0
    assert stats.stratified_bootstrap_ci({"a": [5.0], "b": [5.0, None]}, np.random.default_rng(0)) == (5.0, 5.0)
    assert all(math.isnan(v) for v in stats.stratified_bootstrap_ci({"a": []}, np.random.default_rng(0)))
    with pytest.raises(ValueError, match="level"):
        stats.stratified_bootstrap_ci(one, np.random.default_rng(0), level=1.0)


def test_stratified_bootstrap_draws_trials_within_unequal_queries() -> None:
    # query sizes 1 and 3: a resample that draws query "b" twice averages 6 of b's values
    values = {"a": [100.0], "b": [0.0, 1.0, 2.0]}
    rng = np.random.default_rng(1)
    lo, hi = stats.stratified_bootstrap_ci(values, rng, 3000, level=0.5)
    assert 0.0 <= lo < hi <= 100.0
    # the pooled mean over drawn trials: all-"a" resamples give 100, all-"b" ones at most 2
    lo, hi = stats.stratified_bootstrap_ci(values, np.random.default_rng(1), 3000, level=0.99)
    assert lo <= 2.0 and hi == 100.0


def test_median_of_medians_goes_per_query_first() -> None:
    # per-query medians 2, 10.5 and 7 (NaN and None dropped, the empty query left out): their median is 7,
    # where the median of the pooled trials would be 7.5
    values = {"a": [1.0, 2.0, 30.0], "b": [10.0, 11.0], "c": [7.0, math.nan], "d": [None]}
    assert stats.median_of_medians(values) == 7.0
    assert stats.median([1.0, 2.0, 30.0, 10.0, 11.0, 7.0]) == 8.5
    assert stats.median_of_medians({"a": [1.0], "b": [4.0]}) == 2.5  # two queries: the mean of the two
    assert math.isnan(stats.median_of_medians({"a": [], "b": [None]}))


def test_best_by_reads_an_anytime_curve_at_a_budget() -> None:
    curve = [[0.1, 5.0], [0.4, 3.0], [0.9, 2.5]]
    assert math.isnan(stats.best_by(curve, 0.05))  # nothing yet
    assert stats.best_by(curve, 0.1) == 5.0  # at the budget counts
    assert stats.best_by(curve, 0.5) == 3.0 and stats.best_by(curve, 10.0) == 2.5
    assert stats.best_by(curve, 0.4 - 1e-12, tol=1e-9) == 3.0  # within the tolerance
    assert stats.best_by([[0.1, math.inf], [0.2, 4.0]], 1.0) == 4.0  # a non-finite cost is no solution
    assert math.isnan(stats.best_by([[0.1, math.inf]], 1.0)) and math.isnan(stats.best_by([], 1.0))
