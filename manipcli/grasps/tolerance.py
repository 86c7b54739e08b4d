"""How much pose error a grasp tolerates: its goal region, measured in simulation.

The tactile paper (section 5) hand-chose each object's goal region "to guarantee that
being within the goal region ensures a stable grasp of the object". manip measures it
instead, by running the grasp for an estimate that is off by a planar error
e = (dx, dy, dθ), the object truly where it is, and judging it as the tactile trial
judges its goal grasp. ``run`` does the running (``record-grasp --goal-region auto``: for
a hand with tactile sensors the trial's own goal grasp, ``manipcli.sim.tactile_trial.
goal_grasp_trial`` — guarded approach, fingers closing one by one, lift, hold, success
when not knocked over, not stopped short and held; for other hands the verification of
``--verify`` judging only whether the object is held). A run may also report the error
the grasp *saw* (the trial's judge measures the error from where the hand stopped: a
fingertip that meets the object early stops the hand short, and the trial then counts
the stop in the error); an error counts as tolerated only when that seen error is no
larger, per axis, than the applied one plus one step, so that every error inside the
region is one the trial's judge also finds inside. Then:

1. along each axis and each sign, errors at ``steps`` evenly spaced fractions of the
   largest half-width tried, then ``refine`` bisections between the last error held
   and the first failure; the axis' half-width is the last error held, the smaller of
   the two signs;
2. the box of those half-widths is checked at its eight corners; while a corner fails
   (at most ``rounds`` times), the axes of every pair whose own corners (the third
   axis at 0) fail shrink by ``shrink``, all three when every pair holds — so an axis
   that adds to no other's error keeps what it tolerates alone;
3. the goal region is ``margin`` times the box (a margin for what the tries between the
   steps and inside the box did not test).

θ is skipped for C∞ objects (any yaw is inside) and capped at half the symmetry period.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from manipcli.grasps.database import ErrorSet, GoalRegion
from manipcli.transforms import T_planar, inv

#: largest half-widths tried (m, m, rad)
MAX_HALF = (0.04, 0.04, 0.6)


@dataclass
class Tolerance:
    """The measured goal region and the evidence: every error tried and its outcome."""

    region: GoalRegion
    box: tuple[float, float, float]
    tried: list[tuple[tuple[float, float, float], bool, str | None]]

    def summary(self) -> dict[str, Any]:
        return {
            "goal_region": {k: v for k, v in self.region.to_dict().items() if k != "tolerated"},
            "box": list(self.box),
            "trials": len(self.tried),
            "failures": sum(1 for _, ok, _ in self.tried if not ok),
        }


def estimate_offset(error: Sequence[float]) -> np.ndarray:
    """(4, 4) the estimate in the true object's frame for a planar error e (true in est.)."""
    return inv(T_planar(*error))


def _seen_within(e: Sequence[float], result: Sequence[Any], theta_period: float, slack) -> bool:
    """Whether the error a grasp met (``result[2]``, if reported) is no larger, per axis,
    than the applied ``e`` plus ``slack`` (θ wrapped; ignored for C∞)."""
    seen = result[2] if len(result) > 2 else None
    if seen is None:
        return True
    d = [abs(float(seen[a])) for a in range(3)]
    if theta_period > 0:
        t = float(seen[2])
        d[2] = abs((t + 0.5 * theta_period) % theta_period - 0.5 * theta_period)
    axes = (0, 1) if theta_period == 0 else (0, 1, 2)
    return all(d[a] <= abs(e[a]) + slack[a] + 1e-9 for a in axes)


def measure_tolerance(
    run: Callable[[list[tuple[float, float, float]]], list[tuple[Any, ...]]],
    theta_period: float,
    *,
    max_half: Sequence[float] = MAX_HALF,
    steps: int = 6,
    shrink: float = 0.8,
    rounds: int = 8,
    margin: float = 0.8,
    refine: int = 3,
) -> Tolerance:
    """The goal region of one grasp; ``run(errors)`` verifies the grasp at each error.

    ``run`` takes a list of planar errors (dx, dy, dθ) and returns, in order, (held,
    reason) or (held, reason, seen) per error, ``seen`` the error the grasp met (or
    None); batches are as large as possible so an executor can spread them.
    """
    axes = [0, 1] if theta_period == 0 else [0, 1, 2]
    cap = list(max_half)
    if theta_period > 0:
        cap[2] = min(cap[2], theta_period / 2)
    fractions = np.arange(1, steps + 1) / steps
    slack = [c / steps for c in cap]

    def judged(errors: list, results: list) -> list[tuple[bool, str | None]]:
        out = []
        for e, r in zip(errors, results, strict=True):
            ok, why = bool(r[0]), r[1]
            if ok and not _seen_within(e, r, theta_period, slack):
                ok, why = False, "error seen larger"
            out.append((ok, why))
        return out

    errors: list[tuple[float, float, float]] = []
    for a in axes:
        for sign in (1.0, -1.0):
            for f in fractions:
                e = [0.0, 0.0, 0.0]
                e[a] = sign * f * cap[a]
                errors.append(tuple(e))  # type: ignore[arg-type]
    outcomes = judged(errors, run(errors))
    tried = [(e, ok, why) for e, (ok, why) in zip(errors, outcomes, strict=True)]
    held = np.array([ok for ok, _ in outcomes], dtype=bool).reshape(len(axes), 2, steps)
    box = [0.0, 0.0, 0.0 if theta_period > 0 else math.pi]
    # per axis and sign: the largest error held before the first failure (lo) and that
    # failure (hi; None when every step held)
    lo: dict[tuple[int, float], float] = {}
    hi: dict[tuple[int, float], float | None] = {}
    for i, a in enumerate(axes):
        for j, sign in enumerate((1.0, -1.0)):
            row = held[i, j]
            first_fail = int(np.argmin(row)) if not row.all() else steps
            lo[a, sign] = float(cap[a] * fractions[first_fail - 1]) if first_fail else 0.0
            hi[a, sign] = float(cap[a] * fractions[first_fail]) if first_fail < steps else None
    # bisection between the last held error and the first failure (the cliff of a tight
    # grasp is rarely on a step: a fingertip lands on the object at (opening - width) / 2)
    for _ in range(refine):
        open_ = [(a, sign) for (a, sign), h in hi.items() if h is not None]
        if not open_:
            break
        mids = []
        for a, sign in open_:
            e = [0.0, 0.0, 0.0]
            e[a] = sign * 0.5 * (lo[a, sign] + hi[a, sign])  # type: ignore[operator]
            mids.append(tuple(e))
        results = judged(mids, run(mids))  # type: ignore[arg-type]
        tried += [(e, ok, why) for e, (ok, why) in zip(mids, results, strict=True)]
        for (a, sign), e, (ok, _) in zip(open_, mids, results, strict=True):
            if ok:
                lo[a, sign] = abs(e[a])
            else:
                hi[a, sign] = abs(e[a])
    for a in axes:
        box[a] = min(lo[a, 1.0], lo[a, -1.0])

    def corners_of(b: list[float], of: Sequence[int]) -> list[tuple[float, float, float]]:
        out = [
            tuple(s * b[a] if a in of else 0.0 for a, s in enumerate(signs))
            for signs in itertools.product((1.0, -1.0), repeat=3)
        ]
        return list(dict.fromkeys(out))  # type: ignore[arg-type]  # C∞: θ corners coincide

    def holds(sets: list[Sequence[int]]) -> list[bool]:
        """Whether every corner of the box over each set of axes holds (one batch)."""
        batch = [corners_of(box, of) for of in sets]
        flat = [c for cs in batch for c in cs]
        results = judged(flat, run(flat))
        tried.extend((c, ok, why) for c, (ok, why) in zip(flat, results, strict=True))
        out, i = [], 0
        for cs in batch:
            out.append(all(ok for ok, _ in results[i : i + len(cs)]))
            i += len(cs)
        return out

    pairs = list(itertools.combinations(axes, 2))
    held_all = min(box[a] for a in axes) > 0 and holds([axes])[0]
    for _ in range(0 if held_all or min(box[a] for a in axes) <= 0 else rounds):
        # errors add up (a yaw error moves the far fingers sideways, more so when the
        # object is also off along the grasp): the axes of the pairs whose corners fail
        # shrink; when every pair holds, all shrink
        ok = holds(pairs) if len(pairs) > 1 else [False]
        coupled = {a for pair, good in zip(pairs, ok, strict=True) if not good for a in pair}
        coupled = coupled or set(axes)
        box = [v * shrink if i in coupled else v for i, v in enumerate(box)]
        if holds([axes])[0]:
            held_all = True
            break
    if not held_all:
        box = [0.0 if a in axes else b for a, b in enumerate(box)]
    region = GoalRegion(
        x=margin * box[0],
        y=margin * box[1],
        theta=margin * box[2] if theta_period > 0 else math.pi,
        theta_period=float(theta_period),
    )
    return Tolerance(region=region, box=(box[0], box[1], box[2]), tried=tried)


def solo_extents(tolerance: Tolerance, theta_period: float) -> tuple[float, float, float]:
    """Per axis, the largest error held with the other two at 0 (either sign), from the
    axis sweeps of ``measure_tolerance``: how far the set of tolerated errors reaches."""
    out = [0.0, 0.0, 0.0]
    for e, ok, _ in tolerance.tried:
        nonzero = [a for a in range(3) if abs(e[a]) > 0]
        if ok and len(nonzero) == 1:
            a = nonzero[0]
            out[a] = max(out[a], abs(float(e[a])))
    if theta_period == 0:
        out[2] = 0.0
    return out[0], out[1], out[2]


def measure_error_set(
    run: Callable[[list[tuple[float, float, float]]], list[tuple[Any, ...]]],
    theta_period: float,
    extents: Sequence[float],
    *,
    n: Sequence[int] = (9, 9, 9),
    reach: float = 1.25,
) -> ErrorSet:
    """The set of errors a grasp tolerates, tried on a grid (``ErrorSet``).

    The grid spans ±``reach`` times ``extents`` (the per-axis reach, ``solo_extents``)
    with ``n`` errors per axis (θ: one, 0, for a C∞ object), every combination tried in
    one batch of ``run``. An error counts as held as in ``measure_tolerance``: the grasp
    held and the error it met is no larger than the one applied plus one grid step.
    """
    spans = []
    for a in range(3):
        if a == 2 and theta_period == 0:
            spans.append(np.zeros(1))
            continue
        half = reach * float(extents[a])
        if half <= 0:  # nothing held along the axis alone: one step of the sweep
            half = MAX_HALF[a] / 6.0
        if a == 2:
            half = min(half, theta_period / 2)
        spans.append(np.linspace(-half, half, int(n[a])))
    steps = [float(s[1] - s[0]) if len(s) > 1 else 0.0 for s in spans]
    errors = [tuple(float(v) for v in e) for e in itertools.product(*spans)]
    results = run(errors)  # type: ignore[arg-type]
    ok = np.zeros(len(errors), dtype=bool)
    for i, (e, r) in enumerate(zip(errors, results, strict=True)):
        ok[i] = bool(r[0]) and _seen_within(e, r, theta_period, steps)
    return ErrorSet(
        tuple(spans[0]), tuple(spans[1]), tuple(spans[2]), ok.reshape([len(s) for s in spans])
    )
