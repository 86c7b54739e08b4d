"""Conveyor tracking: Kalman tracks, Needleman–Wunsch association, running belt velocity,
RANSAC yaw; on synthetic detection sequences and on a few rendered frames."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from manipcli.config import PerceptionConfig
from manipcli.conveyor.perception import Detection
from manipcli.conveyor.tracking import Tracker, align, robust_yaw

REPO = Path(__file__).resolve().parents[1]
BELT = np.array([1.0, 0.0])
SPEED = 0.33
RATE = 15.0  # frames per second
C1, C2, CINF = 2 * math.pi, math.pi, 0.0


def _wrap(yaw: float, period: float) -> float:
    return 0.0 if period == 0.0 else (yaw + period / 2) % period - period / 2


def _detection(rng, name, x, y, yaw, period, t, sigma=0.003, yaw_sigma=0.02) -> Detection:
    return Detection(
        object=name,
        x=x + rng.normal(0.0, sigma),
        y=y + rng.normal(0.0, sigma),
        yaw=_wrap(yaw + rng.normal(0.0, yaw_sigma), period),
        z=0.75,
        t=t,
        mean_distance=0.002,
        n_points=500,
        yaw_period=period,
    )


def _run(objects, frames, rng, drop=lambda k, name: False, config=None):
    """Feed a tracker the detections of ``objects`` [(name, x0, y0, yaw, period, t_enter)]
    moving at SPEED along x; returns the tracker and the live tracks after every frame
    (the same, updated, Track objects: compare ids and counts, not states, across frames)."""
    tracker = Tracker(config or PerceptionConfig(), BELT)
    history = []
    for k in range(frames):
        t = k / RATE
        dets = [
            _detection(rng, name, x0 + SPEED * t, y0, yaw, period, t)
            for name, x0, y0, yaw, period, t_enter in objects
            if t >= t_enter and not drop(k, name)
        ]
        history.append(tracker.update(dets, t))
    return tracker, history


# ---------------------------------------------------------------- building blocks


def test_needleman_wunsch_skips_a_missing_element():
    # chain a: 3 tracks; chain b: detections of the first and the third
    score = np.array([[-0.1, -30.0], [-20.0, -20.0], [-40.0, -0.2]])
    assert align(score, gap=4.0) == [(0, 0), (2, 1)]


def test_needleman_wunsch_never_pairs_forbidden_elements():
    score = np.array([[-np.inf, -1.0], [-1.0, -np.inf]])
    # crossing pairs are impossible in an alignment: one pair and skips
    pairs = align(score, gap=0.1)
    assert all(np.isfinite(score[i, j]) for i, j in pairs)
    assert len(pairs) <= 1


def test_robust_yaw_rejects_outliers():
    yaws = np.array([0.50, 0.52, 0.48, 0.51, 2.0, 2.6, 0.49])
    assert robust_yaw(yaws, C1, math.radians(5)) == pytest.approx(0.50, abs=0.01)
    # a plain mean would be pulled far off by the two outliers
    assert abs(np.mean(yaws) - 0.50) > 0.05


def test_robust_yaw_respects_the_symmetry_period():
    # C2: yaws near +π/2 and -π/2 are the same orientation
    yaws = np.array([1.55, -1.56, 1.57, -1.55, 0.3])
    got = robust_yaw(yaws, C2, math.radians(5))
    assert abs(_wrap(got - math.pi / 2, C2)) < 0.02
    assert robust_yaw(np.array([0.3, 1.0]), CINF, 0.1) == 0.0


# ---------------------------------------------------------------- sequences


def test_belt_velocity_estimate_within_one_percent():
    rng = np.random.default_rng(0)
    objects = [
        ("shoe", -0.5, 0.05, 0.4, C1, 0.0),
        ("bigbasket", -0.2, -0.05, 1.0, C2, 0.0),
        ("candlestick", 0.1, 0.0, 0.0, CINF, 0.0),
    ]
    tracker, history = _run(objects, 30, rng)
    assert tracker.belt_speed == pytest.approx(SPEED, rel=0.01)
    # the filter's own uncertainty shrinks with the observations
    early = _run(objects, 3, np.random.default_rng(0))[1][-1][0]
    assert history[-1][0].velocity_sigma < 0.5 * early.velocity_sigma
    for track in history[-1]:
        assert track.vx == pytest.approx(SPEED, rel=0.05)
        assert abs(track.vy) < 0.02


def test_identity_kept_across_skipped_frames():
    rng = np.random.default_rng(1)
    objects = [
        ("shoe", -0.30, 0.0, 0.4, C1, 0.0),
        ("spritzer", -0.20, 0.0, 1.0, C1, 0.0),  # 10 cm behind the shoe
        ("smallbasket", -0.05, 0.0, 0.2, C2, 0.0),
    ]

    def drop(k, name):  # the spritzer is missed for 4 frames, the basket every third frame
        return (name == "spritzer" and 8 <= k < 12) or (name == "smallbasket" and k % 3 == 1)

    tracker, history = _run(objects, 24, rng, drop=drop)
    final = {tr.object: tr for tr in history[-1]}
    assert len(history[-1]) == 3  # no duplicate tracks were started
    ids = {tr.object: tr.id for tr in history[0]}
    assert {name: tr.id for name, tr in final.items()} == ids
    assert final["spritzer"].n_obs == 20
    t = 23 / RATE
    for name, x0, *_ in objects:
        assert final[name].x == pytest.approx(x0 + SPEED * t, abs=0.01)


def test_a_detection_of_another_type_never_updates_a_track():
    rng = np.random.default_rng(7)
    tracker, history = _run([("shoe", 0.0, 0.0, 0.4, C1, 0.0)], 5, rng)
    (shoe,) = history[-1]
    t = 5 / RATE
    x, y, _ = shoe.predict(t)
    # a spritzer exactly where the shoe should be
    tracks = tracker.update([_detection(rng, "spritzer", x, y, 0.4, C1, t, sigma=0.0)], t)
    by_type = {tr.object: tr for tr in tracks}
    assert set(by_type) == {"shoe", "spritzer"}
    assert by_type["shoe"].id == shoe.id and by_type["shoe"].n_obs == 5
    assert by_type["spritzer"].id != shoe.id and by_type["spritzer"].n_obs == 1


def test_new_object_gets_a_new_track_with_the_running_velocity():
    rng = np.random.default_rng(2)
    objects = [
        ("shoe", -0.2, 0.05, 0.4, C1, 0.0),
        ("shoe", -0.6, -0.05, -1.0, C1, 1.0),  # same type, enters one second later
    ]
    tracker, history = _run(objects, 16, rng)
    first_frame_with_two = next(k for k, h in enumerate(history) if len(h) == 2)
    assert first_frame_with_two == 15
    old, new = sorted(history[first_frame_with_two], key=lambda tr: tr.id)
    assert new.id != old.id and new.n_obs == 1
    # it inherits the velocity of the tracks before it, not zero
    assert new.vx == pytest.approx(tracker.belt_speed, abs=1e-9)
    assert new.vx == pytest.approx(SPEED, rel=0.05)
    assert not new.reported and old.reported


def test_a_bad_first_detection_does_not_poison_the_velocity_new_tracks_inherit():
    # an object entering half seen: its first detection lies 2 cm ahead of the truth, so
    # its first track's velocity has the wrong sign; that track is lost, and the next
    # detections must still become one track, reported at the belt's velocity
    rng = np.random.default_rng(5)
    tracker = Tracker(PerceptionConfig(), BELT)
    seen = []
    for k in range(12):
        t = k / RATE
        x = 0.9 + SPEED * t + (-0.045 if k == 0 else 0.0)
        seen.append(tracker.update([_detection(rng, "shoe", x, 0.0, 0.3, C1, t)], t))
    reported = [tr for tr in seen[-1] if tr.reported]
    assert len(reported) == 1 and reported[0].n_obs >= 8
    assert reported[0].vx == pytest.approx(SPEED, abs=0.03)
    assert tracker.belt_speed == pytest.approx(SPEED, abs=0.03)


def test_report_after_three_observations_and_yaw_outliers_ignored():
    rng = np.random.default_rng(3)
    tracker = Tracker(PerceptionConfig(), BELT)
    reported = []
    for k in range(8):
        t = k / RATE
        det = _detection(rng, "spritzer", 0.1 * k, 0.0, 0.7, C1, t, yaw_sigma=0.01)
        if k in (2, 5):  # a yaw badly wrong (an occluded view), position fine
            det = Detection(**{**det.__dict__, "yaw": 0.7 + 2.5})
        (track,) = tracker.update([det], t)
        reported.append(track.reported)
    assert reported == [False, False, True, True, True, True, True, True]
    assert track.yaw == pytest.approx(0.7, abs=0.02)


def test_removed_and_stale_tracks_disappear():
    rng = np.random.default_rng(4)
    config = PerceptionConfig(track_timeout=0.5)
    tracker = Tracker(config, BELT)
    a, b = tracker.update(
        [
            _detection(rng, "shoe", 0.0, 0.0, 0.0, C1, 0.0),
            _detection(rng, "tallbottle", 0.3, 0.0, 0.0, CINF, 0.0),
        ],
        0.0,
    )
    tracker.remove(a.id)
    assert [tr.id for tr in tracker.tracks] == [b.id]
    assert tracker.update([], 0.4) != []  # not stale yet
    assert tracker.update([], 0.6) == []


def test_predict_extrapolates_at_constant_velocity():
    rng = np.random.default_rng(5)
    tracker, history = _run([("bigbasket", 0.0, 0.1, 0.3, C2, 0.0)], 10, rng)
    (track,) = history[-1]
    x, y, yaw = track.predict(track.t + 1.0)
    assert x == pytest.approx(track.x + track.vx, abs=1e-12)
    assert y == pytest.approx(track.y + track.vy, abs=1e-12)
    assert yaw == track.yaw


# ---------------------------------------------------------------- rendered frames


def test_rendered_moving_object_is_tracked_at_the_belt_speed():
    from manipcli.conveyor.camera import CameraModel, look_at
    from manipcli.conveyor.perception import Perception
    from manipcli.objects.model import load_model
    from manipcli.sim.camera import render
    from manipcli.sim.world import World
    from manipcli.transforms import T_from_xyz_rpy, T_planar

    top = 0.75
    models = {n: load_model(REPO / "objects" / n) for n in ("tallbottle", "smallbasket")}
    camera = CameraModel.kinect(look_at((-1.0, 0.0, 1.7), (0.3, 0.0, top)), 320, 240)
    config = PerceptionConfig(stride=1)
    perception = Perception(models, config, camera, BELT)
    tracker = Tracker(config, BELT)
    rng = np.random.default_rng(6)
    rate = 10.0
    with World() as world:
        world.add_plane(0.0)
        world.add_box((2.13, 0.5, 0.05), T_from_xyz_rpy((0, 0, top - 0.025)), mass=0.0)
        bodies = {
            "smallbasket": (world.load_object(models["smallbasket"], np.eye(4), True), -0.3, 0.8),
            "tallbottle": (world.load_object(models["tallbottle"], np.eye(4), True), 0.1, 0.0),
        }
        for k in range(6):
            t = k / rate
            for body, x0, yaw in bodies.values():
                world.set_body_pose(body, T_planar(x0 + SPEED * t, 0.02, yaw, z=top))
            tracks = tracker.update(perception.process(render(world, camera, t, rng)).detections, t)
    assert sorted(tr.object for tr in tracks) == ["smallbasket", "tallbottle"]
    assert all(tr.n_obs == 6 and tr.reported for tr in tracks)
    assert tracker.belt_speed == pytest.approx(SPEED, rel=0.03)
    basket = next(tr for tr in tracks if tr.object == "smallbasket")
    assert abs(_wrap(basket.yaw - 0.8, C2)) < math.radians(3)
