"""Measuring a grasp's goal region: the search over pose errors, with a stand-in verifier."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manipcli.grasps.tolerance import estimate_offset, measure_tolerance
from manipcli.transforms import T_planar


def box_verifier(hx, hy, ht, calls=None):
    """Holds exactly when the error is strictly inside a box (and records what it tried)."""

    def run(errors):
        if calls is not None:
            calls.append(list(errors))
        inside = [abs(e[0]) < hx and abs(e[1]) < hy and abs(e[2]) < ht for e in errors]
        return [(ok, None if ok else "slipped") for ok in inside]

    return run


def test_the_region_is_the_largest_tried_error_inside_the_true_one_with_a_margin():
    t = measure_tolerance(box_verifier(0.02, 0.01, 0.3), 2 * math.pi, steps=6, margin=0.8, refine=0)
    # errors tried at 1/6 .. 6/6 of (4 cm, 4 cm, 0.6 rad): the last ones before failing
    assert t.box == pytest.approx((0.04 * 2 / 6, 0.04 / 6, 0.6 * 2 / 6))
    assert (t.region.x, t.region.y, t.region.theta) == pytest.approx(tuple(0.8 * b for b in t.box))
    assert t.region.theta_period == 2 * math.pi
    # every region it reports is inside the true one
    assert t.box[0] < 0.02 and t.box[1] < 0.01 and t.box[2] < 0.3


def test_a_failing_corner_shrinks_the_box():
    # each axis alone tolerates ±2 cm, but the errors add up: |dx| + |dy| < 2.5 cm
    def run(errors):
        return [(abs(e[0]) + abs(e[1]) < 0.025 and abs(e[2]) < 1, None) for e in errors]

    t = measure_tolerance(run, 2 * math.pi, steps=6, shrink=0.8)
    assert t.box[0] + t.box[1] < 0.025  # the corners hold
    assert t.box[0] < 0.04 * 3 / 6  # smaller than what each axis allows alone


def test_symmetric_objects_ignore_yaw_and_a_grasp_that_never_holds_gets_nothing():
    calls = []
    t = measure_tolerance(box_verifier(0.02, 0.02, 0.0, calls), 0.0)
    assert all(e[2] == 0.0 for batch in calls for e in batch)  # C∞: θ never tried
    assert t.region.theta == pytest.approx(math.pi) and t.region.theta_period == 0.0
    never = measure_tolerance(lambda errors: [(False, "no contact")] * len(errors), math.pi)
    assert never.region.x == 0.0 and never.region.y == 0.0 and never.region.theta == 0.0


def test_the_estimate_offset_inverts_the_error():
    e = (0.01, -0.02, 0.3)
    np.testing.assert_allclose(estimate_offset(e) @ T_planar(*e), np.eye(4), atol=1e-12)


def test_an_error_the_grasp_saw_larger_than_the_one_applied_is_not_tolerated():
    # holds everywhere, but beyond 1 cm in y the hand stops short (a fingertip meets the
    # object): the trial's judge then sees a 9 cm error along the approach, x
    def run(errors):
        return [(True, None, (-0.09 if abs(e[1]) > 0.01 else e[0], e[1], e[2])) for e in errors]

    t = measure_tolerance(run, 2 * math.pi, steps=6)
    assert 0.01 - 0.04 / 6 / 8 <= t.box[1] <= 0.01  # the last y error before the stops
    assert t.box[0] == pytest.approx(0.04) and t.box[2] == pytest.approx(0.6)
    rejected = [why for e, ok, why in t.tried if not ok]
    assert rejected and set(rejected) == {"error seen larger"}
    # a seen error within one step of the applied one is the same error
    near = measure_tolerance(lambda es: [(True, None, (e[0] + 0.005, *e[1:])) for e in es], 0.0)
    assert near.box[:2] == pytest.approx((0.04, 0.04))


def test_a_grasp_tighter_than_one_step_gets_a_finer_search():
    # y tolerates 3 mm: less than the first step (4 cm / 6); bisection finds it to 1/8 step
    t = measure_tolerance(box_verifier(0.03, 0.003, 0.5), 2 * math.pi, steps=6, refine=3)
    assert 0.003 - 0.04 / 6 / 8 <= t.box[1] < 0.003
    assert t.region.y > 0
    coarse = measure_tolerance(box_verifier(0.03, 0.003, 0.5), 2 * math.pi, steps=6, refine=0)
    assert coarse.box[1] == 0.0  # without it, a grasp tighter than one step gets nothing


def test_bisection_finds_each_cliff_between_the_steps():
    true = (0.0205, 0.011, 0.27)
    for refine in (1, 3, 5):
        t = measure_tolerance(box_verifier(*true), 2 * math.pi, steps=6, refine=refine)
        steps = (0.04 / 6, 0.04 / 6, 0.6 / 6)
        for a in range(3):
            # the last held error is below the true edge, within a 2^-refine step of it
            assert true[a] - steps[a] / 2**refine <= t.box[a] < true[a]


def test_only_the_coupled_axes_shrink():
    # x is independent; y and θ add up (a yaw of 0.1 rad costs 1 cm sideways)
    def run(errors):
        return [
            (abs(e[0]) < 0.03 and abs(e[1]) + 0.1 * abs(e[2]) < 0.012 and abs(e[2]) < 0.3, None)
            for e in errors
        ]

    t = measure_tolerance(run, 2 * math.pi, steps=6)
    assert 0.03 - 0.04 / 6 / 8 <= t.box[0] < 0.03  # x keeps what it tolerates alone
    assert t.box[1] + 0.1 * t.box[2] < 0.012  # the corners hold
    assert t.box[1] > 0 and t.box[2] > 0
