"""Small statistics for comparing runs: binomial intervals, tests of a difference, spreads.

Plain numpy/scipy; no knowledge of runs. Every interval is two-sided at ``confidence``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

PERCENTILES = (10, 50, 90, 95)


def wilson(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion; (0, 1) when ``n == 0``.

    Better than the normal (Wald) interval at small n and near 0 or 1, where trial
    success rates live: it never leaves [0, 1] and has close to nominal coverage.
    """
    if n <= 0:
        return 0.0, 1.0
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + confidence / 2))
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # the bounds are exactly 0 or 1 at p = 0 or 1; rounding must not push them past
    lo = max(0.0, centre - half) if successes else 0.0
    hi = min(1.0, centre + half) if successes < n else 1.0
    return lo, hi


def clopper_pearson(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper–Pearson) binomial interval: conservative, coverage ≥ ``confidence``."""
    if n <= 0:
        return 0.0, 1.0
    from scipy.stats import beta

    alpha = 1 - confidence
    lo = 0.0 if successes == 0 else float(beta.ppf(alpha / 2, successes, n - successes + 1))
    hi = 1.0 if successes == n else float(beta.ppf(1 - alpha / 2, successes + 1, n - successes))
    return lo, hi


INTERVALS = {"wilson": wilson, "clopper-pearson": clopper_pearson}


def interval(successes: int, n: int, confidence: float = 0.95, method: str = "wilson"):
    """The binomial interval ``method`` (``wilson`` or ``clopper-pearson``)."""
    return INTERVALS[method](successes, n, confidence)


@dataclass(frozen=True)
class Difference:
    """Two success rates compared: a − b, and the p-value of "no difference"."""

    rate_a: float
    rate_b: float
    difference: float
    p_value: float
    test: str

    def as_dict(self) -> dict:
        return {
            "rate_a": self.rate_a,
            "rate_b": self.rate_b,
            "difference": self.difference,
            "p_value": self.p_value,
            "test": self.test,
        }


def fisher_exact(s_a: int, n_a: int, s_b: int, n_b: int) -> float:
    """Two-sided p-value of Fisher's exact test on the 2×2 table of successes and failures."""
    from scipy.stats import fisher_exact as fisher

    return float(fisher([[s_a, n_a - s_a], [s_b, n_b - s_b]], alternative="two-sided").pvalue)


def two_proportion_z(s_a: int, n_a: int, s_b: int, n_b: int) -> float:
    """Two-sided p-value of the pooled two-proportion z test (1 when it is undefined)."""
    from scipy.stats import norm

    if n_a == 0 or n_b == 0:
        return 1.0
    pooled = (s_a + s_b) / (n_a + n_b)
    se = math.sqrt(pooled * (1 - pooled) * (1 / n_a + 1 / n_b))
    if se == 0:
        return 1.0
    z = (s_a / n_a - s_b / n_b) / se
    return float(2 * norm.sf(abs(z)))


def compare_rates(s_a: int, n_a: int, s_b: int, n_b: int) -> Difference:
    """Compare two success rates: Fisher's exact test below 1,000 trials a side, else z.

    Fisher's test is exact at any size; the z test is its large-sample equivalent and
    much cheaper when the tables are big.
    """
    rate_a = s_a / n_a if n_a else float("nan")
    rate_b = s_b / n_b if n_b else float("nan")
    if max(n_a, n_b) < 1000:
        p, test = fisher_exact(s_a, n_a, s_b, n_b), "fisher-exact"
    else:
        p, test = two_proportion_z(s_a, n_a, s_b, n_b), "two-proportion-z"
    return Difference(rate_a, rate_b, rate_a - rate_b, p, test)


def spread(values: Iterable[float], percentiles: tuple[int, ...] = PERCENTILES) -> dict:
    """``{n, mean, min, max, p10, p50, p90, p95}`` of the finite values (only ``n`` if none)."""
    v = np.asarray([float(x) for x in values], dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"n": 0}
    out = {"n": int(v.size), "mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}
    for q, value in zip(percentiles, np.percentile(v, percentiles), strict=True):
        out[f"p{q}"] = float(value)
    return out


def mann_whitney(a: Iterable[float], b: Iterable[float]) -> float | None:
    """Two-sided p-value that two timing samples come from the same distribution."""
    x = np.asarray(list(a), dtype=float)
    y = np.asarray(list(b), dtype=float)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if x.size == 0 or y.size == 0:
        return None
    from scipy.stats import mannwhitneyu

    return float(mannwhitneyu(x, y, alternative="two-sided").pvalue)


def binomial_mean_abs_deviation(n: int, p: float) -> float:
    """E|K/n − p| for K ~ Binomial(n, p): how far an observed rate strays from a true p.

    The part of a calibration error that sampling alone explains: a bin of n grasps whose
    true success probability is exactly its prediction p is off by this much on average.
    """
    if n <= 0:
        return 0.0
    from scipy.stats import binom

    k = np.arange(n + 1)
    return float(np.sum(binom.pmf(k, n, p) * np.abs(k / n - p)))
