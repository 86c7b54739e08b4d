"""Small statistics every system's summary needs: binomial intervals and percentiles."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def binomial_ci(successes: int, trials: int, level: float = 0.9) -> tuple[float, float]:
    """Clopper–Pearson (exact) two-sided interval of a success rate at ``level``.

    Exact rather than normal-approximation intervals because the rates of interest sit
    near 0 and 1, where Wald intervals fall outside [0, 1] or collapse to a point.
    (0, 1) for zero trials.
    """
    from scipy.stats import beta

    k, n = int(successes), int(trials)
    if n <= 0:
        return (0.0, 1.0)
    if not 0 <= k <= n:
        raise ValueError(f"successes {k} not in [0, {n}]")
    a = (1.0 - float(level)) / 2.0
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - a, k + 1, n - k))
    return (lo, hi)


def percentiles(values: Sequence[float], qs: Sequence[float] = (50, 90)) -> dict[str, float | None]:
    """{"p50": …, "p90": …} of ``values`` (None when empty)."""
    v = np.asarray(list(values), dtype=float)
    return {f"p{int(q)}": (float(np.percentile(v, q)) if v.size else None) for q in qs}
