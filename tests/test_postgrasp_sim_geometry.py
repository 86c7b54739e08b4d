"""In-hand state x = (r, θ), perturbations and state-parameterised poses (no simulator)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manipcli.postgrasp.collect import (
    ObjectAxis,
    T_world_hand_for_axis,
    in_hand_state,
    object_axis,
    parse_perturb,
    perturb,
)
from manipcli.transforms import R_from_rpy, inv

# a marker-like axis: along the object's x, 1 cm above its frame origin, 12 cm long
AXIS = ObjectAxis((0.0, 0.0, 0.01), (1.0, 0.0, 0.0), -0.06, 0.06, 0.01)


def _T_hand_obj(r: float, theta: float, s: float, height: float) -> np.ndarray:
    """Object pose whose axis is the line at signed distance r, angle theta (hand plane),
    its centre s along the axis from the foot of the perpendicular, ``height`` above."""
    u = np.array([math.cos(theta), math.sin(theta), 0.0])
    n = np.array([-math.sin(theta), math.cos(theta), 0.0])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([u, n, np.cross(u, n)])
    centre = r * n + s * u + np.array([0.0, 0.0, height])
    T[:3, 3] = centre - T[:3, :3] @ np.array(AXIS.point)
    return T


@pytest.mark.parametrize(
    "r, theta", [(0.012, 0.3), (-0.02, -1.2), (0.0, 0.0), (0.005, math.pi / 2 - 1e-3)]
)
def test_in_hand_state_recovers_the_line_and_the_extras(r: float, theta: float) -> None:
    st = in_hand_state(_T_hand_obj(r, theta, s=0.013, height=0.011), AXIS)
    assert st["x"] == pytest.approx([r, theta], abs=1e-9)
    assert st["s"] == pytest.approx(0.013, abs=1e-9)
    assert st["height"] == pytest.approx(0.011, abs=1e-9)
    assert st["tilt"] == pytest.approx(0.0, abs=1e-9)


def test_a_line_is_the_same_state_whichever_way_the_object_points() -> None:
    T = _T_hand_obj(0.01, 0.4, s=0.0, height=0.01)
    flipped = T.copy()
    flipped[:3, :3] = T[:3, :3] @ R_from_rpy(0.0, 0.0, math.pi)  # object turned end for end
    flipped[:3, 3] = (
        T[:3, 3] + T[:3, :3] @ np.array(AXIS.point) - flipped[:3, :3] @ np.array(AXIS.point)
    )
    a, b = in_hand_state(T, AXIS)["x"], in_hand_state(flipped, AXIS)["x"]
    assert a == pytest.approx(b, abs=1e-9)
    # the line at θ just past +π/2 is stored at θ - π with r negated (Möbius)
    past = in_hand_state(_T_hand_obj(0.01, math.pi / 2 + 0.1, 0.0, 0.01), AXIS)["x"]
    assert past == pytest.approx([-0.01, -math.pi / 2 + 0.1], abs=1e-9)


def test_tilt_is_the_axis_angle_out_of_the_palm_plane() -> None:
    T = _T_hand_obj(0.0, 0.0, 0.0, 0.02)
    T[:3, :3] = T[:3, :3] @ R_from_rpy(0.0, -0.3, 0.0)  # nose up by 0.3 rad
    assert in_hand_state(T, AXIS)["tilt"] == pytest.approx(0.3, abs=1e-9)


def test_the_action_pose_makes_the_line_p_vertical_through_the_target() -> None:
    p = np.array([0.012, -0.7])
    target = np.array([0.4, 0.1, 0.2])
    T_world_hand = T_world_hand_for_axis(p, 0.015, target)
    # an object whose axis is exactly p, at that height: its axis ends up vertical
    T_world_obj = T_world_hand @ _T_hand_obj(p[0], p[1], s=0.0, height=0.015)
    d = T_world_obj[:3, :3] @ np.array(AXIS.direction)
    assert d == pytest.approx([0.0, 0.0, -1.0], abs=1e-9)  # pointing down along +u(θ)
    centre = T_world_obj[:3, :3] @ np.array(AXIS.point) + T_world_obj[:3, 3]
    assert centre == pytest.approx(target, abs=1e-9)
    # and the approach axis is horizontal
    assert abs(T_world_hand[2, 2]) < 1e-9
    assert np.allclose(inv(T_world_hand) @ T_world_hand, np.eye(4))


def test_perturb_draws_within_the_half_ranges_and_records_eps() -> None:
    rng = np.random.default_rng(3)
    x = np.array([0.01, 1.4])  # near the θ wrap: p often crosses it
    eps_all = []
    for _ in range(200):
        p, eps = perturb(x, (0.02, 0.5), rng)
        assert -math.pi / 2 <= p[1] < math.pi / 2
        assert abs(eps[0]) <= 0.02 + 1e-12 and abs(eps[1]) <= 0.5 + 1e-12
        eps_all.append(eps)
    eps_all = np.array(eps_all)
    # both signs drawn, spread over the ranges (uniform, not a constant)
    assert eps_all[:, 1].min() < -0.3 and eps_all[:, 1].max() > 0.3


def test_object_axis_is_the_long_direction_through_the_centre_of_mass() -> None:
    import trimesh

    mesh = trimesh.creation.cylinder(radius=0.01, height=0.12)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [0, 1, 0]))
    mesh.apply_translation([0.005, 0.0, 0.01])
    ax = object_axis(mesh.center_mass, mesh.moment_inertia, mesh.vertices)
    assert np.abs(ax.direction) == pytest.approx([1.0, 0.0, 0.0], abs=1e-6)
    assert ax.point == pytest.approx([0.005, 0.0, 0.01], abs=1e-6)
    assert (ax.lo, ax.hi) == pytest.approx((-0.06, 0.06), abs=1e-6)
    assert ax.radius == pytest.approx(0.01, abs=1e-3)


@pytest.mark.parametrize("text", ["0.01", "a,b", "0.01,-0.2", "0.01,2.0", "nan,0.1", "1,2,3"])
def test_parse_perturb_rejects_malformed_ranges(text: str) -> None:
    with pytest.raises(ValueError):
        parse_perturb(text)


def test_parse_perturb_reads_two_half_ranges() -> None:
    assert parse_perturb("0.01, 0.3") == (0.01, 0.3)
