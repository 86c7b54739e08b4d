"""How much pose error a grasp tolerates: its goal region, measured in simulation.

The tactile paper (section 5) hand-chose each object's goal region "to guarantee that
being within the goal region ensures a stable grasp of the object". manip measures it
instead, with the verification of ``record-grasp --verify`` (approach, close, lift, hold)
judging only the outcome — the object held, without slipping, after the lift; touching
the table is a failure, pushing the object on the way is not — run for an estimate that
is off by a planar error e = (dx, dy, dθ), the object truly where it is:

1. along each axis and each sign, errors at ``steps`` evenly spaced fractions of the
   largest half-width tried; the axis' half-width is the last error before the first
   failure, the smaller of the two signs;
2. the box of those half-widths is checked at its eight corners; while a corner fails,
   the box shrinks by ``shrink`` (at most ``rounds`` times);
3. the goal region is ``margin`` times the box (the tactile trials close their fingers
   one by one and guarded, the verification all at once: the margin covers that).

θ is skipped for C∞ objects (any yaw is inside) and capped at half the symmetry period.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from manipcli.grasps.database import GoalRegion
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
            "goal_region": {
                "x": self.region.x,
                "y": self.region.y,
                "theta": self.region.theta,
                "theta_period": self.region.theta_period,
            },
            "box": list(self.box),
            "trials": len(self.tried),
            "failures": sum(1 for _, ok, _ in self.tried if not ok),
        }


def estimate_offset(error: Sequence[float]) -> np.ndarray:
    """(4, 4) the estimate in the true object's frame for a planar error e (true in est.)."""
    return inv(T_planar(*error))


def measure_tolerance(
    run: Callable[[list[tuple[float, float, float]]], list[tuple[bool, str | None]]],
    theta_period: float,
    *,
    max_half: Sequence[float] = MAX_HALF,
    steps: int = 6,
    shrink: float = 0.8,
    rounds: int = 8,
    margin: float = 0.8,
) -> Tolerance:
    """The goal region of one grasp; ``run(errors)`` verifies the grasp at each error.

    ``run`` takes a list of planar errors (dx, dy, dθ) and returns, in order, (held,
    reason) per error; batches are as large as possible so an executor can spread them.
    """
    axes = [0, 1] if theta_period == 0 else [0, 1, 2]
    cap = list(max_half)
    if theta_period > 0:
        cap[2] = min(cap[2], theta_period / 2)
    fractions = np.arange(1, steps + 1) / steps
    errors: list[tuple[float, float, float]] = []
    for a in axes:
        for sign in (1.0, -1.0):
            for f in fractions:
                e = [0.0, 0.0, 0.0]
                e[a] = sign * f * cap[a]
                errors.append(tuple(e))  # type: ignore[arg-type]
    outcomes = run(errors)
    tried = [(e, ok, why) for e, (ok, why) in zip(errors, outcomes, strict=True)]
    held = np.array([ok for ok, _ in outcomes], dtype=bool).reshape(len(axes), 2, steps)
    box = [0.0, 0.0, 0.0 if theta_period > 0 else math.pi]
    for i, a in enumerate(axes):
        # per sign: the largest error before the first failure (0 if the first fails)
        reach = [
            float(cap[a] * fractions[: int(np.argmin(row))][-1:].sum())
            if not row.all()
            else float(cap[a])
            for row in held[i]
        ]
        box[a] = min(reach)
    for _ in range(rounds):
        if min(box[a] for a in axes) <= 0:
            break
        corners = [
            tuple(s * box[a] if a in axes else 0.0 for a, s in enumerate(signs))
            for signs in itertools.product((1.0, -1.0), repeat=3)
        ]
        corners = list(dict.fromkeys(corners))  # C∞: θ corners coincide
        results = run(corners)  # type: ignore[arg-type]
        tried += [(c, ok, why) for c, (ok, why) in zip(corners, results, strict=True)]
        if all(ok for ok, _ in results):
            break
        box = [b * shrink if a in axes else b for a, b in enumerate(box)]
    else:
        box = [0.0 if a in axes else b for a, b in enumerate(box)]
    region = GoalRegion(
        x=margin * box[0],
        y=margin * box[1],
        theta=margin * box[2] if theta_period > 0 else math.pi,
        theta_period=float(theta_period),
    )
    return Tolerance(region=region, box=(box[0], box[1], box[2]), tried=tried)
