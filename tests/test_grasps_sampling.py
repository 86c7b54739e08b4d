"""Explicit grasp parsing and antipodal grasp sampling (no simulator)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from manip_plugins.hands.parallel_jaw import ParallelJawHand
from manipcli.errors import BadInput
from manipcli.grasps.sampling import (
    HandProxy,
    explicit_grasp,
    parse_grasp,
    pregrasp_from_grasp,
    sample_antipodal,
)
from manipcli.transforms import T_from_xyz_rpy

OPENING = ParallelJawHand.max_opening
DEPTH = ParallelJawHand.finger_depth
PROXY = HandProxy.for_hand(ParallelJawHand)


def _box(size) -> trimesh.Trimesh:
    mesh = trimesh.creation.box(size)
    mesh.apply_translation([0, 0, size[2] / 2])  # resting on z = 0, as object frames do
    return mesh


def test_parse_grasp_reads_xyz_rpy() -> None:
    T = parse_grasp(" 0.1 -0.02 0.3  3.14159 0 0.5 ")
    np.testing.assert_allclose(T, T_from_xyz_rpy([0.1, -0.02, 0.3], [3.14159, 0, 0.5]))
    np.testing.assert_allclose(parse_grasp("0.1,-0.02,0.3,3.14159,0,0.5"), T)


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        ("0 0 0.1 0 0", "5 numbers, expected 6"),
        ("0 0 0.1 0 0 0 0", "7 numbers"),
        ("", "0 numbers"),
        ("0 0 zero 0 0 0", "'zero' is not a number"),
        ("0 0 nan 0 0 0", "NaN"),
        ("0 inf 0 0 0 0", "NaN or infinite"),
    ],
)
def test_parse_grasp_rejects_malformed_input(text: str, expect: str) -> None:
    with pytest.raises(BadInput, match=expect) as info:
        parse_grasp(text)
    assert "x y z roll pitch yaw" in str(info.value)


def test_pregrasp_backs_off_along_the_grasps_own_minus_z() -> None:
    T, pre = explicit_grasp("0.01 0.02 0.2 0.4 -0.3 1.2", 0.07)
    np.testing.assert_allclose(pre[:3, :3], T[:3, :3])
    np.testing.assert_allclose(pre[:3, 3], T[:3, 3] - 0.07 * T[:3, 2])
    for bad in (0.0, -0.1, float("nan")):
        with pytest.raises(BadInput, match="pregrasp"):
            pregrasp_from_grasp(T, bad)


def _check_hand_poses(poses: np.ndarray) -> None:
    for T in poses:
        R = T[:3, :3]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0)
        assert R[2, 2] <= 1e-6, "approach must not point upwards"
        # neither the grasp nor the pregrasp box proxy reaches below the table
        assert PROXY.corners(T)[:, 2].min() > 0.0
        assert PROXY.corners(pregrasp_from_grasp(T, 0.1))[:, 2].min() > 0.0


def test_box_grasps_close_across_parallel_faces_without_collisions() -> None:
    size = (0.06, 0.06, 0.12)
    mesh = _box(size)
    out = sample_antipodal(mesh, OPENING, DEPTH, 25, np.random.default_rng(1), 0.35, proxy=PROXY)
    assert len(out.T_obj_grasp) == 25
    _check_hand_poses(out.T_obj_grasp)
    manager = trimesh.collision.CollisionManager()
    manager.add_object("box", mesh)
    for T, (p1, p2), width, slide in zip(
        out.T_obj_grasp, out.contacts, out.widths, out.slides, strict=True
    ):
        y = T[:3, 1]
        # the closing axis is a face normal of the box (x or y), so width is 6 cm
        assert max(abs(y[0]), abs(y[1])) == pytest.approx(1.0, abs=1e-9)
        assert width == pytest.approx(0.06, abs=1e-6)
        # the fingertip centre is on the approach line through the contacts' midpoint,
        # inside the box, slid forward no further than the fingers reach
        centre = T[:3, 3] + DEPTH * T[:3, 2]
        np.testing.assert_allclose(centre, 0.5 * (p1 + p2) + slide * T[:3, 2], atol=1e-9)
        assert -1e-12 <= slide <= DEPTH + 1e-12
        assert mesh.contains(centre[None])[0]
        for P in (T, pregrasp_from_grasp(T, 0.1)):
            for size_, T_box in zip(PROXY.sizes, PROXY.poses, strict=True):
                box = trimesh.creation.box(size_)
                assert not manager.in_collision_single(box, transform=P @ T_box)
    # approaches from above are preferred, side ones appear where the palm would hit the top
    approach_z = out.T_obj_grasp[:, 2, 2]
    assert np.sum(approach_z < -0.99) >= 5
    assert np.sum(approach_z > -0.9) >= 1


def test_sampling_is_deterministic_given_the_generator() -> None:
    mesh = _box((0.05, 0.07, 0.1))
    a = sample_antipodal(mesh, OPENING, DEPTH, 10, np.random.default_rng(7), 0.35, proxy=PROXY)
    b = sample_antipodal(mesh, OPENING, DEPTH, 10, np.random.default_rng(7), 0.35, proxy=PROXY)
    c = sample_antipodal(mesh, OPENING, DEPTH, 10, np.random.default_rng(8), 0.35, proxy=PROXY)
    np.testing.assert_array_equal(a.T_obj_grasp, b.T_obj_grasp)
    assert a.rejected == b.rejected
    assert not np.allclose(a.T_obj_grasp, c.T_obj_grasp)


def test_friction_cone_decides_non_parallel_faces() -> None:
    # an upright triangular prism: opposite side faces meet the ray at 60 degrees
    prism = trimesh.creation.cylinder(radius=0.03, height=0.12, sections=3)
    prism.apply_translation([0, 0, 0.06])
    narrow = sample_antipodal(
        prism, OPENING, DEPTH, 5, np.random.default_rng(0), 0.35, proxy=PROXY, max_points=400
    )
    assert len(narrow.T_obj_grasp) == 0
    assert narrow.rejected.get("outside the friction cone", 0) > 0
    mu = math.tan(math.radians(65))
    wide = sample_antipodal(
        prism, OPENING, DEPTH, 5, np.random.default_rng(0), mu, proxy=PROXY, max_points=400
    )
    assert len(wide.T_obj_grasp) == 5


def test_objects_wider_than_the_opening_get_no_grasps() -> None:
    out = sample_antipodal(
        _box((0.1, 0.1, 0.1)),
        OPENING,
        DEPTH,
        5,
        np.random.default_rng(0),
        0.35,
        proxy=PROXY,
        max_points=300,
    )
    assert len(out.T_obj_grasp) == 0
    assert out.rejected["wider than the hand opens"] == 300


def test_flat_plate_cannot_be_grasped_through_the_table() -> None:
    # only its 1 cm thickness fits between the fingers, and one finger would be under the table
    plate = _box((0.2, 0.2, 0.01))
    out = sample_antipodal(
        plate, OPENING, DEPTH, 5, np.random.default_rng(0), 0.35, proxy=PROXY, max_points=300
    )
    assert len(out.T_obj_grasp) == 0
    assert out.rejected.get("hand hits the table", 0) > 0


def test_default_proxy_spans_the_opening() -> None:
    proxy = HandProxy.default(0.1, 0.05)
    finger_centres = proxy.poses[1:, 1, 3]
    inner = np.abs(finger_centres) - 0.5 * proxy.sizes[1:, 1]
    np.testing.assert_allclose(inner, 0.05)


def test_a_pregrasp_from_above_is_the_grasp_raised_straight_up() -> None:
    T, pre = explicit_grasp("0.01 0.02 0.2 2.9 0 1.2", 0.07, "above")
    np.testing.assert_allclose(pre[:3, :3], T[:3, :3])
    np.testing.assert_allclose(pre[:3, 3], T[:3, 3] + [0.0, 0.0, 0.07])
    # the tilted grasp's own approach would have come in at a slant
    assert np.linalg.norm(pregrasp_from_grasp(T, 0.07)[:2, 3] - T[:2, 3]) > 0.01
    with pytest.raises(BadInput, match="pregrasp direction"):
        pregrasp_from_grasp(T, 0.07, "sideways")
