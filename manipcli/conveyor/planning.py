"""Planning glue (section IV-B): densify, shortcut and check joint-space paths.

Planners (``manip.planners`` plugins) answer a ``PlanningProblem``; the pipeline then
runs the paper's "simple deterministic shortcutting routine" (one pass: from each kept
waypoint jump to the farthest later waypoint whose straight connection is valid,
checked every ``resolution`` radians, the paper's 2°) and densifies for execution.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: the paper checks interpolated motions every 2°
DEFAULT_RESOLUTION = np.deg2rad(2.0)


def segment_valid(
    a: np.ndarray, b: np.ndarray, is_valid: Callable[[np.ndarray], bool], resolution: float
) -> bool:
    """Whether every point of the straight segment a→b, every ``resolution`` (max-norm), is valid.

    Checks by bisection order (coarse points first), so a collision is usually found early;
    a checker with a ``batch(Q) -> (N,) bool`` method checks all points in one call.
    """
    n = int(np.ceil(np.max(np.abs(b - a)) / resolution))
    if n <= 1:
        return bool(is_valid(b))
    batch = getattr(is_valid, "batch", None)
    if batch is not None:  # a vectorised checker: every point in one call
        t = np.arange(1, n + 1, dtype=float)[:, None] / n
        return bool(np.all(batch(a + (b - a) * t)))
    order = _bisection_order(n)
    return all(is_valid(a + (b - a) * (k / n)) for k in order)


def _bisection_order(n: int) -> list[int]:
    """1..n in a coarse-to-fine order (n first, then halves, quarters, ...)."""
    out = [n]
    seen = {0, n}
    step = n
    while step > 1:
        step = max(1, step // 2)
        for k in range(step, n, step):
            if k not in seen:
                seen.add(k)
                out.append(k)
    return out


def path_valid(path: np.ndarray, is_valid: Callable[[np.ndarray], bool], resolution: float) -> bool:
    """Whether every segment of a (m, n) path is valid."""
    if not is_valid(path[0]):
        return False
    return all(
        segment_valid(path[i], path[i + 1], is_valid, resolution) for i in range(len(path) - 1)
    )


def shortcut(
    path: np.ndarray, is_valid: Callable[[np.ndarray], bool], resolution: float
) -> np.ndarray:
    """One deterministic pass: keep a waypoint, jump to the farthest reachable one, repeat.

    ``path``: (m, n) float, valid; returns (k, n) with k <= m, same start and end.
    """
    path = np.asarray(path, dtype=float)
    if len(path) <= 2:
        return path.copy()
    kept = [0]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not segment_valid(path[i], path[j], is_valid, resolution):
            j -= 1
        kept.append(j)
        i = j
    return path[kept]


def densify(path: np.ndarray, step: float) -> np.ndarray:
    """(m, n) path with points inserted, consecutive ones at most ``step`` apart (max-norm)."""
    path = np.asarray(path, dtype=float)
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        for k in range(1, n + 1):
            out.append(a + (b - a) * (k / n))
    return np.array(out)


def nearest_goal(q: np.ndarray, goals: list[np.ndarray]) -> tuple[int, float]:
    """Index of the goal closest to ``q`` (Euclidean) and its distance."""
    d = [float(np.linalg.norm(np.asarray(g) - q)) for g in goals]
    k = int(np.argmin(d))
    return k, d[k]
