"""Conveyor timing: ruckig within the Panda's limits, arrival prediction, the feasibility test."""

import math

import numpy as np
import pytest

from manipcli.conveyor import panda
from manipcli.conveyor.grasping import blocks_path, head_on, is_chase, predict_arrival
from manipcli.conveyor.timing import (
    grasp_start_time,
    limits,
    pick_feasible,
    time_parameterize,
    trajectory_valid,
)


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_trajectory_respects_velocity_acceleration_and_jerk_limits(scale):
    rng = np.random.default_rng(0)
    path = np.array([panda.WAIT, *rng.uniform(panda.LOWER, panda.UPPER, (3, 7))])
    traj = time_parameterize(path, speed_scale=scale)
    vmax, amax, jmax = limits(scale)
    dt = 1e-3
    t, q, v = traj.sample_uniform(dt)
    assert np.allclose(q[0], path[0]) and np.allclose(q[-1], path[-1], atol=1e-9)
    assert np.all(np.abs(v) <= vmax * (1 + 1e-6))
    a = np.diff(v, axis=0) / np.diff(t)[:, None]
    assert np.all(np.abs(a) <= amax * 1.01)
    # jerk: from ruckig's profiles (finite differences of a at 1 ms are too coarse)
    for seg in traj.segments:
        for dof, prof in enumerate(seg.profiles[0]):
            assert np.all(np.abs(np.asarray(prof.j)) <= jmax[dof] * (1 + 1e-6))
    # every waypoint is reached at rest
    for i in range(1, len(path)):
        qi, vi = traj.sample(traj.time_at_waypoint(i))
        assert np.allclose(qi, path[i], atol=1e-6) and np.allclose(vi, 0.0, atol=1e-6)


def test_segments_stay_on_the_planned_straight_line():
    a, b = panda.WAIT, panda.READY
    traj = time_parameterize(np.array([a, b]))
    _, q, _ = traj.sample_uniform(0.01)
    s = (q - a) @ (b - a) / np.dot(b - a, b - a)
    off_line = q - (a + s[:, None] * (b - a))
    assert np.max(np.abs(off_line)) < 1e-6  # phase synchronisation: no corner cutting
    assert np.all(np.diff(s) >= -1e-9)  # and monotone along it


def _hand_line(n: int = 6) -> np.ndarray:
    """Joints of n + 1 hand poses 12 cm apart on a straight hand line (the shape of a
    retreat or a descent): a bowed joint path."""
    T = panda.fk(panda.WAIT)
    path = [panda.WAIT]
    for k in range(1, n + 1):
        Tk = T.copy()
        Tk[:3, 3] += np.array([0.0, 0.0, 0.05]) * k
        path.append(panda.ik(Tk, path[-1]))
    return np.array(path)


class _Counting:
    """A validity checker that accepts everything (or nothing) and counts the checks."""

    def __init__(self, answer: bool) -> None:
        self.answer, self.calls = answer, 0

    def batch(self, Q):
        self.calls += len(Q)
        return np.full(len(Q), self.answer)


@pytest.mark.parametrize("scale", [1.0, 0.4])
def test_moving_through_waypoints_is_faster_within_the_limits(scale):
    path = _hand_line()
    rest = time_parameterize(path, scale)
    checker = _Counting(True)
    through = time_parameterize(path, scale, checker)
    assert checker.calls > 0
    assert through.duration < 0.9 * rest.duration
    vmax, amax, _ = limits(scale)
    dt = 2e-4
    t, q, v = through.sample_uniform(dt)
    assert np.allclose(q[0], path[0]) and np.allclose(q[-1], path[-1], atol=1e-9)
    assert np.allclose(v[0], 0.0) and np.allclose(v[-1], 0.0, atol=1e-9)
    assert np.all(np.abs(v) <= vmax * (1 + 1e-6))
    a = np.diff(v, axis=0) / np.diff(t)[:, None]
    assert np.all(np.abs(a) <= amax * 1.02)
    # it passes every waypoint (moving), in order
    dist = np.linalg.norm(q[:, None, :] - path[None], axis=2)
    hits = np.argmin(dist, axis=0)
    assert np.all(dist[hits, np.arange(len(path))] < 1e-3)
    assert np.all(np.diff(hits) > 0)
    # jerk, from the segments' own accelerations
    _, _, jmax = limits(scale)
    for seg in through.segments:
        ts = np.arange(0.0, seg.duration, 1e-4)
        acc = np.array([np.asarray(seg.at_time(float(x))[2], dtype=float) for x in ts])
        assert np.all(np.abs(np.diff(acc, axis=0)) / 1e-4 <= jmax * 1.05)
    # and the hand stays on its straight line (the spline through a bowed joint path)
    hand = panda.link_frames_batch(q)[:, 7, :3, 3]
    start = panda.fk(path[0])[:3, 3]
    assert np.max(np.linalg.norm(hand[:, :2] - start[:2], axis=1)) < 0.005


def test_moving_through_falls_back_to_stopping_when_the_checker_refuses():
    path = _hand_line()
    rest = time_parameterize(path)
    refused = time_parameterize(path, 0.8, _Counting(False))
    through = time_parameterize(path, 0.8, _Counting(True))
    assert not trajectory_valid(through, _Counting(False), 0.02)
    assert refused.duration == pytest.approx(rest.duration)
    for i in range(1, len(path)):
        qi, vi = refused.sample(refused.time_at_waypoint(i))
        assert np.allclose(qi, path[i], atol=1e-6) and np.allclose(vi, 0.0, atol=1e-6)


def test_moving_through_stops_at_sharp_turns():
    a = panda.WAIT
    b = a + np.array([0.4, 0, 0, 0, 0, 0, 0])
    c = b + np.array([0, 0, 0, 0, 0.4, 0, 0])  # a right angle in joint space
    traj = time_parameterize(np.array([a, b, c]), 0.8, _Counting(True))
    qb, vb = traj.sample(traj.time_at_waypoint(1))
    assert np.allclose(qb, b, atol=1e-6) and np.allclose(vb, 0.0, atol=1e-6)


def test_full_speed_is_faster_and_scales():
    path = np.array([panda.WAIT, panda.READY])
    fast = time_parameterize(path, 1.0).duration
    slow = time_parameterize(path, 0.5).duration
    assert 0 < fast < slow


def test_arrival_prediction_on_a_synthetic_track():
    # object at x = 0.9 moving at −0.33 m/s; the workspace centre at x = 0.2
    arr = predict_arrival(0.9, 0.05, 0.4, -0.33, 0.0, 10.0, np.array([0.2, 0.0, 0.4]))
    assert arr.t_pred == pytest.approx(10.0 + 0.7 / 0.33)
    assert (arr.x, arr.y, arr.yaw) == pytest.approx((0.2, 0.05, 0.4))
    # a noisy lateral velocity is ignored along the belt's direction
    noisy = predict_arrival(
        0.9, 0.05, 0.4, -0.33, 0.01, 10.0, np.array([0.2, 0.0]), direction=np.array([-1.0, 0.0])
    )
    assert noisy.y == pytest.approx(0.05) and noisy.t_pred == pytest.approx(arr.t_pred)
    # without the direction, the lateral velocity moves the predicted pose
    drift = predict_arrival(0.9, 0.05, 0.4, -0.33, 0.01, 10.0, np.array([0.2, 0.0]))
    assert drift.y > 0.05
    # a static object: pick at once, where it is
    still = predict_arrival(0.3, 0.0, 0.0, 0.001, 0.0, 5.0, np.array([0.2, 0.0]))
    assert still.t_pred is None and still.x == 0.3
    assert np.all(still.velocity == 0.0)  # so no grasp counts as chasing or blocked
    # an object past the centre arrives in the past
    past = predict_arrival(0.1, 0.0, 0.0, -0.33, 0.0, 5.0, np.array([0.2, 0.0]))
    assert past.t_pred < 5.0


def test_feasibility_and_wait_logic():
    t_pred, d_p, d_g = 12.0, 1.5, 0.4
    assert pick_feasible(t_pred, 10.0, d_p, d_g)  # 10 + 1.9 < 12
    assert not pick_feasible(t_pred, 10.2, d_p, d_g)  # 12.1 > 12
    assert not pick_feasible(t_pred, 10.1, d_p, d_g)  # exactly on time is too late
    assert grasp_start_time(t_pred, d_g) == pytest.approx(11.6)
    # the wait after the pregrasp trajectory: from t_now + d_p until t_pred − d_g
    t_now = 10.0
    wait = grasp_start_time(t_pred, d_g) - (t_now + d_p)
    assert wait == pytest.approx(0.1)


def _hand(approach, closing):
    """A hand pose: +z along ``approach``, +y along ``closing`` (both (3,))."""
    z = np.asarray(approach, float) / np.linalg.norm(approach)
    y = np.asarray(closing, float) / np.linalg.norm(closing)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    return T


def test_chase_filter_and_finger_blocking_on_synthetic_grasps():
    v = np.array([-0.33, 0.0])
    g = _hand((-1, 0, 0), (0, 1, 0))
    pre = g.copy()
    pre[:3, 3] -= 0.1 * g[:3, 2]
    assert is_chase(pre, g, v, math.radians(60))  # moving with the object
    g2 = _hand((1, 0, 0), (0, 1, 0))
    pre2 = g2.copy()
    pre2[:3, 3] -= 0.1 * g2[:3, 2]
    assert not is_chase(pre2, g2, v, math.radians(60))  # head on
    assert head_on(pre2, g2, v) == pytest.approx(1.0)
    side = _hand((0, -1, 0), (1, 0, 0))
    pre3 = side.copy()
    pre3[:3, 3] -= 0.1 * side[:3, 2]
    assert not is_chase(pre3, side, v, math.radians(60))  # across
    assert blocks_path(side, v)  # but the leading finger stands in the object's way
    assert not blocks_path(g2, v)
    assert not is_chase(pre, g, np.zeros(2), math.radians(60))  # static objects: no chase
