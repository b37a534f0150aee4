"""Summary statistics for the leaderboard: means, seeded bootstrap confidence intervals, rank tests."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import stats as sps

#: Default bootstrap resamples and seed of the leaderboard.
N_BOOTSTRAP = 2000
BOOTSTRAP_SEED = 0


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
