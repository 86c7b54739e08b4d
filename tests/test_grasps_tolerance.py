"""Measuring a grasp's goal region: the search over pose errors, with a stand-in verifier."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from manipcli.errors import BadInput
from manipcli.grasps.database import (
    GoalRegion,
    Grasp,
    GraspDatabase,
    load_database,
    save_database,
)
from manipcli.grasps.tolerance import (
    estimate_offset,
    measure_error_set,
    measure_tolerance,
    solo_extents,
)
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


def sheared_verifier(clearance=0.007, lever=0.05):
    """Holds when the sideways error at the fingers stays inside the clearance: |y| plus
    the yaw error times the fingers' distance from the centre (a box straddled by the
    fingers: a set of errors that is no box), whatever x."""

    def run(errors):
        ok = [abs(e[1]) + lever * abs(e[2]) < clearance and abs(e[0]) < 0.03 for e in errors]
        return [(g, None if g else "dropped") for g in ok]

    return run


def test_the_error_set_holds_what_the_box_cannot():
    run = sheared_verifier()
    t = measure_tolerance(run, math.pi)
    s = measure_error_set(run, math.pi, solo_extents(t, math.pi))
    region = dataclasses.replace(t.region, tolerated=s)
    # the box is a compromise: its corners hold, so it is inside the set
    for signs in itertools.product((1, -1), repeat=3):
        e = (signs[0] * t.region.x, signs[1] * t.region.y, signs[2] * t.region.theta)
        assert region.contains(*e)
    # the set also holds a large sideways error at no yaw and a large yaw at no sideways
    # error, which no box with those corners holds
    assert region.contains(0.0, 0.006, 0.0) and not t.region.contains(0.0, 0.006, 0.0)
    assert region.contains(0.0, 0.0, 0.1) and region.contains(0.02, 0.0, 0.0)
    # and not what fails: both at once, or beyond the tried span
    assert not region.contains(0.0, 0.006, 0.1)
    assert not region.contains(0.0, 0.02, 0.0)
    # inside/outside agree with the verifier on random errors (up to the grid's rounding)
    rng = np.random.default_rng(3)
    errors = [tuple(e) for e in rng.uniform([-0.03, -0.009, -0.15], [0.03, 0.009, 0.15], (400, 3))]
    truth = np.array([r[0] for r in run(errors)])
    got = np.array([region.contains(*e) for e in errors])
    assert (truth == got).mean() > 0.85


def test_an_error_set_round_trips_through_the_database(tmp_path):
    run = sheared_verifier()
    s = measure_error_set(run, math.pi, (0.03, 0.007, 0.14), n=(5, 7, 9))
    region = GoalRegion(0.02, 0.002, 0.05, math.pi, tolerated=s)
    back = GoalRegion.from_dict(region.to_dict())
    assert back.tolerated.x == s.x and back.tolerated.theta == s.theta
    np.testing.assert_array_equal(back.tolerated.ok, s.ok)
    db = GraspDatabase(object="box", object_hash="h", grasps=[_grasp(region)])
    save_database(db, tmp_path / "box.toml")
    loaded = load_database(tmp_path / "box.toml").grasps[0].goal_region
    np.testing.assert_array_equal(loaded.tolerated.ok, s.ok)
    # a set whose bits do not fill its axes is refused with the file named
    text = (tmp_path / "box.toml").read_text().replace(s.to_dict()["ok"], "ff")
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(BadInput, match="bad.toml|goal region"):
        load_database(tmp_path / "bad.toml")


def _grasp(region):
    return Grasp(
        name="g0",
        hand="barrett",
        T_obj_grasp=np.eye(4),
        T_obj_pregrasp=np.eye(4),
        postgrasp_lifts=np.zeros((1, 3)),
        preshape={},
        goal_region=region,
        source="explicit",
        verified=True,
        verification={"lift": 0.15, "slip_mm": 0.0},
    )
