"""Calibration of predicted success and the precision–recall of thresholding (paper Fig. 6).

Pure functions of (predicted probability, outcome) arrays, for ``manip analyse``:

- ``calibration_bins``: grasps grouped by predicted probability; per bin the mean
  prediction, the observed success rate and its 95% binomial interval (Wilson by default,
  Clopper–Pearson on request): Fig. 6 top;
- ``expected_calibration_error``: Σ_b (n_b / n) |observed_b - predicted_b|;
- ``threshold_curve``: executing only grasps predicted at or above a rising threshold,
  the success rate among the kept against the fraction kept: Fig. 6 bottom;
- ``Recalibration``: an increasing map of predicted probabilities learnt from predicted
  trials with known outcomes (beta calibration, `manip fit-task --calibrate`), and
  ``crossfit_ece``, the ECE such a map reaches on trials it was not fitted on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from manipcli.analysis import stats


def _vectorised(interval):
    """A scalar binomial interval of ``manipcli.analysis.stats`` over broadcast arrays."""

    def over_arrays(successes, trials, confidence: float = 0.95):
        k, n = np.broadcast_arrays(np.asarray(successes), np.asarray(trials))
        pairs = [
            interval(int(a), int(b), confidence) for a, b in zip(k.ravel(), n.ravel(), strict=True)
        ]
        bounds = np.array(pairs, dtype=float).reshape(k.shape + (2,))
        return bounds[..., 0], bounds[..., 1]

    over_arrays.__doc__ = f"{interval.__doc__.splitlines()[0]} Arrays broadcast: (lo, hi)."
    return over_arrays


#: Wilson score and exact (Clopper–Pearson) intervals, exactly 0 / 1 at the extremes
wilson_interval = _vectorised(stats.wilson)
clopper_pearson_interval = _vectorised(stats.clopper_pearson)


def _check(predicted, outcome) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(predicted, dtype=float).ravel()
    y = np.asarray(outcome, dtype=float).ravel()
    if p.shape != y.shape:
        raise ValueError(f"predicted {p.shape} and outcome {y.shape} differ in length")
    if np.any((p < 0) | (p > 1)) or np.any((y != 0) & (y != 1)):
        raise ValueError("predicted must lie in [0, 1] and outcomes be 0/1")
    return p, y


def calibration_bins(
    predicted,
    outcome,
    n_bins: int = 10,
    *,
    confidence: float = 0.95,
    method: str = "wilson",
) -> dict[str, np.ndarray]:
    """Equal-width bins of predicted probability over [0, 1].

    predicted (n,) in [0, 1], outcome (n,) 0/1. Returns arrays of length n_bins: ``edges``
    (n_bins + 1,), ``count``, ``successes``, ``predicted`` (mean prediction, nan if empty),
    ``observed`` (success rate, nan if empty), ``lo``, ``hi`` (the interval).
    """
    p, y = _check(predicted, outcome)
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    idx = np.clip(np.searchsorted(edges, p, side="right") - 1, 0, n_bins - 1)
    count = np.bincount(idx, minlength=n_bins).astype(float)
    succ = np.bincount(idx, weights=y, minlength=n_bins)
    psum = np.bincount(idx, weights=p, minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.where(count > 0, psum / count, np.nan)
        observed = np.where(count > 0, succ / count, np.nan)
    if method == "wilson":
        lo, hi = wilson_interval(succ, count, confidence)
    elif method == "clopper-pearson":
        lo, hi = clopper_pearson_interval(succ, count, confidence)
    else:
        raise ValueError(f"method must be 'wilson' or 'clopper-pearson', not {method!r}")
    return {
        "edges": edges,
        "count": count.astype(int),
        "successes": succ.astype(int),
        "predicted": mean_p,
        "observed": observed,
        "lo": lo,
        "hi": hi,
    }


def expected_calibration_error(predicted, outcome, n_bins: int = 10) -> float:
    """ECE = Σ_b (n_b / n) |observed_b - mean predicted_b| over equal-width bins."""
    p, y = _check(predicted, outcome)
    if len(p) == 0:
        return float("nan")
    b = calibration_bins(p, y, n_bins)
    used = b["count"] > 0
    return float(
        np.sum(b["count"][used] * np.abs(b["observed"][used] - b["predicted"][used])) / len(p)
    )


def threshold_curve(predicted, outcome) -> dict[str, np.ndarray]:
    """Success rate of the grasps kept against the fraction kept, as the threshold rises.

    Keeping the grasps with predicted ≥ t for every distinct predicted value t (ascending).
    Returns ``threshold`` (k,), ``kept`` (fraction of grasps kept), ``success_rate``
    (precision among the kept), ``recall`` (fraction of all successes kept), ``n_kept``.
    The first point keeps everything (the base success rate).
    """
    p, y = _check(predicted, outcome)
    order = np.argsort(-p, kind="stable")
    ps, ys = p[order], y[order]
    # keep-everything-at-or-above: cumulative sums from the top, at the last index of ties
    last = np.r_[np.nonzero(np.diff(ps))[0], len(ps) - 1] if len(ps) else np.array([], int)
    n_kept = last + 1
    succ = np.cumsum(ys)[last] if len(ps) else np.array([])
    total = max(float(y.sum()), 1.0)
    out = {
        "threshold": ps[last][::-1],
        "kept": (n_kept / max(len(p), 1))[::-1],
        "success_rate": (succ / n_kept)[::-1],
        "recall": (succ / total)[::-1],
        "n_kept": n_kept[::-1],
    }
    return out


def summary(predicted, outcome, n_bins: int = 10) -> dict:
    """JSON-ready figures for one task: ECE, bins, the threshold curve, base success rate."""
    p, y = _check(predicted, outcome)
    bins = calibration_bins(p, y, n_bins)
    curve = threshold_curve(p, y)

    def clean(a):
        return [None if (isinstance(v, float) and math.isnan(v)) else v for v in a.tolist()]

    return {
        "n": int(len(p)),
        "success_rate": float(y.mean()) if len(y) else float("nan"),
        "ece": expected_calibration_error(p, y, n_bins),
        "bins": {k: clean(np.asarray(v, dtype=float)) for k, v in bins.items()},
        "curve": {k: np.asarray(v).tolist() for k, v in curve.items()},
    }


#: predictions are clipped to [CLIP_EPS, 1 - CLIP_EPS] before their logarithms (Eq. 6
#: gives exact zeros for actions whose every state lies outside φ's box)
CLIP_EPS = 1e-4


def _features(p) -> np.ndarray:
    """(..., 3) for p (...): ln p, -ln(1 - p), 1, p clipped to [CLIP_EPS, 1 - CLIP_EPS]."""
    p = np.clip(np.asarray(p, dtype=float), CLIP_EPS, 1 - CLIP_EPS)
    return np.stack([np.log(p), -np.log1p(-p), np.ones_like(p)], axis=-1)


def _logistic_fit(X: np.ndarray, y: np.ndarray, iterations: int = 100) -> np.ndarray:
    """Maximum-likelihood w of P(y = 1) = σ(X w), by Newton's method on the
    log-likelihood (concave; a tiny ridge keeps separable data finite). Three parameters
    at most: a few lines, deterministic, and free of scikit-learn's changing spelling of
    "no penalty" (``penalty=None`` is deprecated from 1.8)."""
    w = np.zeros(X.shape[1])
    ridge = 1e-6 * np.eye(X.shape[1])
    for _ in range(iterations):
        q = 1.0 / (1.0 + np.exp(-(X @ w)))
        grad = X.T @ (y - q) - ridge @ w
        hess = (X * (q * (1 - q))[:, None]).T @ X + ridge
        step = np.linalg.solve(hess, grad)
        w += step
        if np.max(np.abs(step)) < 1e-10:
            break
    return w


@dataclass(frozen=True)
class Recalibration:
    """P ↦ σ(a ln P − b ln(1 − P) + c): beta calibration of predicted probabilities
    (Kull, Silva Filho and Flach, AISTATS 2017).

    Platt scaling, σ(s · logit P + c), is its case a = b = s; a ≠ b lets the map bend
    differently at the low and the high end (seen on the drop task: predictions from 0.4
    to 0.5 succeed 79 %, those under 0.1 3 %, which no single slope in logit fits: Platt's
    cross-fitted ECE 0.070 against 0.049). Fitted by maximum likelihood (logistic
    regression of the outcomes on ln P and −ln(1 − P), unpenalised) on trials of the policy
    it is to correct: grasps, actions chosen and outcomes as the validation will have
    them. With a, b ≥ 0, not both 0 (a coefficient the fit makes negative is fixed at 0
    and the rest refitted, as Kull et al. do), the map is strictly increasing, so it
    changes no ranking: the best action of every grasp and the grasps kept by a threshold
    on the raw prediction stay the same.
    """

    a: float
    b: float
    c: float

    def __call__(self, predicted) -> np.ndarray:
        """The map, elementwise (any shape; a scalar gives a 0-d array)."""
        return 1.0 / (1.0 + np.exp(-(_features(predicted) @ self.to_array())))

    @classmethod
    def fit(cls, predicted, outcome) -> Recalibration:
        """The maximum-likelihood map; ``ValueError`` if the outcomes are all alike or the
        predictions do not rank them (no increasing map fits)."""
        p, y = _check(predicted, outcome)
        if len(y) < 2 or y.min() == y.max():
            raise ValueError("calibration needs both successes and failures")
        X = _features(p)
        free = [0, 1, 2]
        while True:
            w = np.zeros(3)
            w[free] = _logistic_fit(X[:, free], y)
            negative = [i for i in free[:-1] if w[i] < 0]
            if not negative:
                break
            free.remove(min(negative, key=lambda i: w[i]))
        if not (w[0] > 0 or w[1] > 0):
            raise ValueError("the predictions do not rank the outcomes (no increasing map fits)")
        return cls(*(float(v) for v in w))

    def to_array(self) -> np.ndarray:
        return np.array([self.a, self.b, self.c], dtype=float)

    @classmethod
    def from_array(cls, values) -> Recalibration:
        a, b, c = (float(v) for v in np.asarray(values, dtype=float).reshape(3))
        if not (a >= 0 and b >= 0 and a + b > 0 and math.isfinite(a + b + c)):
            raise ValueError("a recalibration needs a, b ≥ 0, not both 0, and finite values")
        return cls(a, b, c)


def crossfit_ece(predicted, outcome, folds: int = 2, seed: int = 0, n_bins: int = 10) -> float:
    """The ECE of recalibrated predictions on trials each map was not fitted on:
    a seeded split into ``folds`` parts, each part mapped by the fit on the others, the
    ECE over all of them. NaN when a fold cannot be fitted (too few of either outcome)."""
    p, y = _check(predicted, outcome)
    parts = np.array_split(np.random.default_rng(seed).permutation(len(p)), folds)
    q = np.empty_like(p)
    for part in parts:
        rest = np.setdiff1d(np.arange(len(p)), part)
        try:
            q[part] = Recalibration.fit(p[rest], y[rest])(p[part])
        except ValueError:
            return float("nan")
    return expected_calibration_error(q, y, n_bins)
