"""Summary statistics of trials, matching the benchmark's design (queries × seeds): the one statistics module.

The trials of one table row are ``n_queries`` queries × ``n_seeds`` seeds, so they are not independent:
query difficulty dominates the spread. Statistics therefore go per query, then across queries:

* :func:`per_query_medians` — one number per query (the unit the paired tests compare), and
  :func:`median_of_medians` across them;
* :func:`within_query_sd` — the pooled within-query standard deviation, the planner's own run-to-run
  spread on a fixed problem (the paper's SD over 50 runs of one scenario is comparable to this, not to
  the overall SD, which mixes in the difference between queries);
* :func:`wilcoxon_paired` — Wilcoxon signed-rank test on per-query medians of two planners over the
  queries both ran, with :func:`holm` correcting the p-values of all comparisons in one table;
* :func:`stratified_bootstrap_ci` — percentile bootstrap that resamples queries, then trials within each
  drawn query (the two-stage design of the data).

:func:`verdict` turns a corrected comparison into words ("worse than bbirrt, p_Holm 0.0039"), so a table
never shows a bare p-value without its direction. The older trial-level helpers (:func:`bootstrap_mean_ci`,
:func:`mann_whitney_p`) stay for callers that really have independent samples.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats as sps

#: Default bootstrap resamples and seed of the leaderboard.
N_BOOTSTRAP = 2000
BOOTSTRAP_SEED = 0
#: Family-wise significance level of the corrected comparisons.
ALPHA = 0.05


def finite(values: Sequence[float | None]) -> np.ndarray:
    """The finite, non-None entries of ``values`` as a float array (order kept)."""
    out = np.array([float(v) for v in values if v is not None], dtype=float)
    return out[np.isfinite(out)]


def mean(values: Sequence[float | None]) -> float:
    """Mean of the finite entries (NaN when there are none)."""
    x = finite(values)
    return float(x.mean()) if len(x) else math.nan


def sample_sd(values: Sequence[float | None]) -> float:
    """Sample standard deviation (ddof=1) of the finite entries (NaN with fewer than two)."""
    x = finite(values)
    return float(x.std(ddof=1)) if len(x) > 1 else math.nan


def median(values: Sequence[float | None]) -> float:
    """Median of the finite entries (NaN when there are none)."""
    x = finite(values)
    return float(np.median(x)) if len(x) else math.nan


def bootstrap_mean_ci(
    values: Sequence[float | None],
    rng: np.random.Generator,
    n_resamples: int = N_BOOTSTRAP,
    level: float = 0.95,
) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of the mean.

    Args:
        values: Samples (None and non-finite entries are dropped).
        rng: Source of the resampling indices; pass a fresh ``default_rng(seed)`` per interval so an
            interval does not depend on which other intervals were computed before it.
        n_resamples: Number of bootstrap resamples.
        level: Confidence level in (0, 1).

    Returns:
        ``(low, high)``; ``(nan, nan)`` without samples, ``(x, x)`` for a single sample.
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    x = finite(values)
    if len(x) == 0:
        return math.nan, math.nan
    if len(x) == 1:
        return float(x[0]), float(x[0])
    idx = rng.integers(0, len(x), size=(int(n_resamples), len(x)))
    means = x[idx].mean(axis=1)
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def mann_whitney_p(a: Sequence[float | None], b: Sequence[float | None]) -> float:
    """Two-sided Mann–Whitney U test p-value between two samples (NaN if either is empty).

    Identical constant samples give p = 1.
    """
    x, y = finite(a), finite(b)
    if len(x) == 0 or len(y) == 0:
        return math.nan
    if np.ptp(np.concatenate([x, y])) == 0.0:
        return 1.0
    return float(sps.mannwhitneyu(x, y, alternative="two-sided").pvalue)


# --------------------------------------------------------------------------- per query, then across queries
def per_query(values: Mapping[Hashable, Sequence[float | None]]) -> dict[Hashable, np.ndarray]:
    """The finite values of each query (queries with none are kept, as empty arrays)."""
    return {q: finite(v) for q, v in values.items()}


def per_query_medians(values: Mapping[Hashable, Sequence[float | None]]) -> dict[Hashable, float]:
    """Median of each query's finite values; queries without one are left out."""
    return {q: float(np.median(x)) for q, x in per_query(values).items() if len(x)}


def median_of_medians(values: Mapping[Hashable, Sequence[float | None]]) -> float:
    """Median over queries of each query's median (finite values; NaN when no query has one)."""
    return median(list(per_query_medians(values).values()))


def best_by(curve: Sequence[Sequence[float]], budget: float, tol: float = 0.0) -> float:
    """Lowest finite cost of a ``(time_s, cost)`` progress curve at or before ``budget + tol`` (NaN if none).

    The anytime reading of one trial at a matched budget: what it held by then.
    """
    costs = [float(c) for t, c in curve if t <= budget + tol and math.isfinite(c)]
    return min(costs) if costs else math.nan


def within_query_sd(values: Mapping[Hashable, Sequence[float | None]]) -> float:
    """Pooled within-query standard deviation: ``sqrt(Σ_q (n_q − 1) s_q² / Σ_q (n_q − 1))``.

    Queries with fewer than two finite values contribute nothing; NaN when no query has two. A
    deterministic planner (the same value for every seed of a query) has 0.
    """
    num = den = 0.0
    for x in per_query(values).values():
        if len(x) > 1:
            num += float(((x - x.mean()) ** 2).sum())
            den += len(x) - 1
    return math.sqrt(num / den) if den else math.nan


def stratified_bootstrap_ci(
    values: Mapping[Hashable, Sequence[float | None]],
    rng: np.random.Generator,
    n_resamples: int = N_BOOTSTRAP,
    level: float = 0.95,
) -> tuple[float, float]:
    """Two-stage percentile bootstrap interval of the pooled mean: resample queries, then trials within each.

    Each resample draws as many queries as there are (with replacement), then for every drawn query as many
    of its trials as it has (with replacement), and takes the mean over all drawn trials.

    Args:
        values: Per-query samples (None and non-finite entries are dropped; empty queries are ignored).
        rng: Source of the resampling indices (a fresh ``default_rng(seed)`` per interval keeps intervals
            independent of the order they are computed in).
        n_resamples: Number of bootstrap resamples.
        level: Confidence level in (0, 1).

    Returns:
        ``(low, high)``; ``(nan, nan)`` without samples; ``(x, x)`` when every sample is ``x``.
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    groups = [x for x in per_query(values).values() if len(x)]
    if not groups:
        return math.nan, math.nan
    sizes = np.array([len(x) for x in groups])
    data = np.full((len(groups), sizes.max()), np.nan)
    for i, x in enumerate(groups):
        data[i, : len(x)] = x
    b, q, n_max = int(n_resamples), len(groups), int(sizes.max())
    qidx = rng.integers(0, q, size=(b, q))
    n_drawn = sizes[qidx]  # (b, q): trials of each drawn query
    tidx = np.floor(rng.random((b, q, n_max)) * n_drawn[..., None]).astype(np.int64)
    used = np.arange(n_max)[None, None, :] < n_drawn[..., None]
    drawn = np.where(used, data[qidx[..., None], np.minimum(tidx, n_max - 1)], 0.0)
    means = drawn.sum(axis=(1, 2)) / used.sum(axis=(1, 2))
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


# --------------------------------------------------------------------------- paired tests, Holm
@dataclass(frozen=True)
class PairedTest:
    """A Wilcoxon signed-rank test of ``a`` against ``b`` on per-query medians.

    Attributes:
        n_pairs: Queries with a median for both sides (the test's sample size).
        shift: Hodges–Lehmann estimate of ``a − b`` (the median of the Walsh averages of the paired
            differences, the estimator that goes with the signed-rank test; NaN without pairs). Its sign
            gives the direction of a significant result.
        p: Two-sided p-value, uncorrected (NaN without pairs; 1 when every difference is 0).
    """

    n_pairs: int
    shift: float
    p: float


def wilcoxon_paired(a: Mapping[Hashable, float], b: Mapping[Hashable, float]) -> PairedTest:
    """Wilcoxon signed-rank test between two planners' per-query medians, paired by query.

    Only queries present (and finite) on both sides are paired. Zero differences are dropped (Wilcoxon's
    original treatment; scipy's ``zero_method="wilcox"``); scipy chooses the exact null distribution for
    small samples without ties.
    """
    keys = [k for k in a if k in b and math.isfinite(a[k]) and math.isfinite(b[k])]
    if not keys:
        return PairedTest(0, math.nan, math.nan)
    d = np.array([a[k] - b[k] for k in keys], dtype=float)
    i, j = np.triu_indices(len(d))
    shift = float(np.median((d[i] + d[j]) / 2.0))
    if not np.any(d != 0.0):
        return PairedTest(len(keys), shift, 1.0)
    x = np.array([a[k] for k in keys], dtype=float)
    y = np.array([b[k] for k in keys], dtype=float)
    p = float(sps.wilcoxon(x, y, zero_method="wilcox", alternative="two-sided").pvalue)
    return PairedTest(len(keys), shift, p)


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm–Bonferroni step-down adjusted p-values, in the input order.

    With the ``m`` finite p-values sorted ascending, ``p_(i)`` becomes ``max_{j ≤ i} min(1, (m − j + 1) p_(j))``.
    NaN entries (no test) stay NaN and do not count towards ``m``. Reject at family-wise level α where the
    adjusted value is ≤ α.
    """
    p = np.asarray(pvalues, dtype=float)
    out = np.full(len(p), math.nan)
    ok = np.flatnonzero(np.isfinite(p))
    m = len(ok)
    if m == 0:
        return out.tolist()
    order = ok[np.argsort(p[ok], kind="stable")]
    adj = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out[order] = np.maximum.accumulate(adj)
    return out.tolist()


def format_p(p: float) -> str:
    """A p-value for a table: two significant digits, never rounded to zero (NaN gives ``n/a``)."""
    if not math.isfinite(p):
        return "n/a"
    return f"{p:.2g}"


def verdict(
    test: PairedTest,
    p_adjusted: float,
    reference: str,
    lower_is_better: bool = True,
    alpha: float = ALPHA,
) -> str:
    """Words for a corrected comparison of a row against ``reference``: direction first, then the p-value.

    ``"worse than bbirrt (p_Holm 0.0039, 10 queries)"``, ``"better than …"``, ``"no difference shown …"``
    (p_Holm above ``alpha``), or ``"not tested (no paired queries)"``.
    """
    if test.n_pairs == 0 or not math.isfinite(p_adjusted):
        return "not tested (no paired queries)"
    tail = f"(p_Holm {format_p(p_adjusted)}, {test.n_pairs} quer{'y' if test.n_pairs == 1 else 'ies'})"
    if p_adjusted > alpha or test.shift == 0.0:
        return f"no difference shown vs {reference} {tail}"
    a_lower = test.shift < 0.0
    better = a_lower if lower_is_better else not a_lower
    return f"{'better' if better else 'worse'} than {reference} {tail}"
