"""The barrett hand plugin: conformance, pure-numpy kinematics against pybullet, sensors."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from manip_plugins.hands import barrett as bh
from manip_plugins.hands.barrett import BarrettConfig, BarrettHand
from manipcli import plugins
from manipcli.sim.world import World
from manipcli.testing import check_hand
from manipcli.transforms import T_from_xyz_rpy, inv

T_SPAWN = T_from_xyz_rpy([0.2, -0.1, 0.4], [np.pi - 0.3, 0.2, 0.9])


@pytest.fixture(autouse=True)
def _registered():
    plugins.register("hands", "barrett", BarrettHand)
    yield
    plugins.unregister("hands", "barrett")


def test_barrett_passes_check_hand() -> None:
    check_hand(BarrettHand)


def test_loads_by_name_with_its_config() -> None:
    hand = plugins.load("hands", "barrett")
    assert isinstance(hand, BarrettHand)
    assert isinstance(hand.config, BarrettConfig)
    with pytest.raises(ValidationError):
        BarrettConfig(grasp_torqe=1.0)  # a typo must not pass silently


def _set_joints(world: World, hand: BarrettHand, state, q: np.ndarray) -> None:
    j = state.data["joints"]
    world.reset_joints(state.body, [j[n] for n in hand.joint_names], q)
    world.reset_joints(state.body, [j["f2_spread"]], [q[0]])


def test_forward_kinematics_matches_pybullet() -> None:
    hand = BarrettHand()
    rng = np.random.default_rng(3)
    with World() as world:
        state = hand.spawn(world, T_SPAWN)
        T_world_hand = hand.pose(world, state)
        for _ in range(5):
            q = rng.uniform(hand.lower, hand.upper)
            _set_joints(world, hand, state, q)
            assert np.allclose(hand.encoders(world, state), q, atol=1e-9)
            fk = hand.forward_kinematics(q)
            assert set(state.data["links"]) == set(fk)
            for link, index in state.data["links"].items():
                T_pb = inv(T_world_hand) @ world.link_pose(state.body, index)
                assert np.allclose(T_pb, fk[link], atol=1e-6), link


def test_surface_points_lie_on_pybullet_links() -> None:
    """Every sampled surface point, placed by FK, is inside its pybullet link's AABB."""
    hand = BarrettHand()
    q = np.array([0.8, 0.5, 0.2, 1.0, 0.3, 0.2, 0.05])
    pts = hand.surface_points(0.005)
    assert set(pts) == set(hand.link_shapes())
    with World() as world:
        state = hand.spawn(world, np.eye(4))
        _set_joints(world, hand, state, q)
        fk = hand.forward_kinematics(q)
        for link, local in pts.items():
            world_pts = local @ fk[link][:3, :3].T + fk[link][:3, 3]
            lo, hi = world.aabb(state.body, state.data["links"][link])
            assert np.all(world_pts >= lo - 1e-3) and np.all(world_pts <= hi + 1e-3), link
            # and the AABB is spanned by the points: the shapes are the full links
            assert np.all(world_pts.min(0) <= lo + 0.006) and np.all(world_pts.max(0) >= hi - 0.006)


def test_spread_turns_f1_and_f2_oppositely() -> None:
    hand = BarrettHand()
    q = np.zeros(7)
    q[0] = np.pi / 2
    fk = hand.forward_kinematics(q)
    # at spread π/2 F1 and F2 close along ∓x towards each other (their local +y)
    assert np.allclose(fk["f1_proximal"][:3, 1], [-1, 0, 0], atol=1e-9)
    assert np.allclose(fk["f2_proximal"][:3, 1], [1, 0, 0], atol=1e-9)
    # at spread 0 they close along -y, towards F3, which closes along +y
    fk0 = hand.forward_kinematics(np.zeros(7))
    assert np.allclose(fk0["f1_proximal"][:3, 1], [0, -1, 0], atol=1e-9)
    assert np.allclose(fk0["f3_proximal"][:3, 1], [0, 1, 0], atol=1e-9)
    # closing (up to 90°) moves each finger's middle joint across, towards the others
    for finger, sign in ((0, -1.0), (1, -1.0), (2, 1.0)):
        link = f"f{finger + 1}_distal"
        path = hand.closing_path(finger, 20)
        path = path[path[:, 1 + 2 * finger] <= np.pi / 2]
        y = np.array([hand.forward_kinematics(q)[link][1, 3] for q in path])
        assert np.all(sign * np.diff(y) > 0)


def test_closing_path_is_coupled() -> None:
    hand = BarrettHand()
    q_open = np.array([0.4, 0.1, 0.0, 0.2, 0.05, 0.3, 0.1])
    path = hand.closing_path(1, 11, q_open)
    assert path.shape == (11, len(hand.joint_names))
    assert np.allclose(path[0, [3]], q_open[3]) and np.isclose(path[-1, 3], np.deg2rad(140))
    assert np.allclose(path[:, 4], path[:, 3] / 3)
    others = [0, 1, 2, 5, 6]
    assert np.allclose(path[:, others], q_open[others])
    assert np.all(np.diff(path[:, 3]) > 0)
    assert hand.finger_chains[1] == ("f2_prox", "f2_dist")


def test_sensor_pads_lie_on_inner_link_faces() -> None:
    hand = BarrettHand()
    shapes = hand.link_shapes()
    names = [s.name for s in hand.sensors]
    assert len(names) == len(set(names)) == 10
    assert sum(s.kind == "fingertip" for s in hand.sensors) == 3
    for s in hand.sensors:
        kind, dims, T = shapes[s.link][0]
        c = inv(T) @ np.append(s.centre, 1.0)
        if kind == "box":
            # on the face whose outward normal is the pad's normal
            axis = int(np.argmax(np.abs(s.normal)))
            assert np.isclose(c[axis], np.sign(s.normal[axis]) * dims[axis] / 2), s.name
            assert np.all(np.abs(c[:3]) <= dims / 2 + 1e-12), s.name
        else:  # palm: the top cap, normal +z
            assert np.isclose(c[2], dims[1] / 2) and np.allclose(s.normal, [0, 0, 1])
        if s.kind == "fingertip":
            assert s.link.endswith("_distal")


def test_workspace_reachability_and_flag() -> None:
    hand = BarrettHand(BarrettConfig(workspace_min=(0, 0, 0), workspace_max=(1, 1, 1)))
    assert hand.reachable(T_from_xyz_rpy([0.5, 0.5, 0.5]))
    assert not hand.reachable(T_from_xyz_rpy([0.5, 1.2, 0.5]))
    with World() as world:
        state = hand.spawn(world, T_from_xyz_rpy([0.5, 0.5, 0.5]))
        assert state.data["outside_workspace"] is False
        hand.move_to(world, state, T_from_xyz_rpy([0.5, 0.5, 1.5]))
        assert state.data["outside_workspace"] is True


def test_urdf_is_cached_whole() -> None:
    path = bh.urdf_path()
    assert path == bh.urdf_path() and path.read_text() == bh.urdf_text()
    leftovers = [p for p in os.listdir(Path(path).parent) if p.startswith(".tmp-")]
    assert leftovers == []
