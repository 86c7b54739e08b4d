"""Tactile sensing and guarded WRT execution in pybullet, and the Observation records."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import trimesh

from manip_plugins.hands.barrett import PROX_MAX, BarrettHand
from manipcli.objects.model import load_model
from manipcli.sim import tactile
from manipcli.sim.world import World
from manipcli.tactile.observation import ContactReading, Observation
from manipcli.transforms import T_from_xyz_rpy, T_planar, inv, transform_points

REPO = Path(__file__).resolve().parents[1]
DOWN = T_from_xyz_rpy([0, 0, 0], [np.pi, 0, 0])  # hand +z pointing down, fingers close along y
HOME = T_from_xyz_rpy([0.0, 0.0, 0.45]) @ DOWN
BOX = (0.05, 0.05, 0.25)  # a tall static post: the palm can land on its top


@dataclass(frozen=True)
class StandInWRT:
    """The WRT contract's attributes (manipcli.tactile.wrt is written in parallel)."""

    name: str
    T_world_home: np.ndarray
    waypoints: np.ndarray
    preshape: dict = field(default_factory=dict)
    close: bool = True
    rotate: float = 0.0

    def world_path(self, T_world_obj_est: np.ndarray) -> np.ndarray:
        return np.concatenate([self.T_world_home[None], T_world_obj_est @ self.waypoints])


def _top_grasp(z_hand: float, name: str = "top", **kw) -> StandInWRT:
    """Above the object, then straight down to a hand origin at height ``z_hand``."""
    wps = np.stack([T_from_xyz_rpy([0, 0, 0.3]) @ DOWN, T_from_xyz_rpy([0, 0, z_hand]) @ DOWN])
    return StandInWRT(name, HOME, wps, **kw)


@pytest.fixture(scope="module")
def tea_box():
    return load_model(REPO / "objects" / "box")


def _scene(world: World, model=None, T_world_obj=None, post=False):
    world.add_plane()
    T = np.eye(4) if T_world_obj is None else T_world_obj
    if post:
        body = world.add_box(BOX, T @ T_from_xyz_rpy([0, 0, BOX[2] / 2]), mass=0.0)
        mesh = trimesh.creation.box(BOX, transform=T @ T_from_xyz_rpy([0, 0, BOX[2] / 2]))
    else:
        body = world.load_object(model, T)
        mesh = model.mesh().copy().apply_transform(T)
    return body, mesh


def _run(model, wrt, T_true, T_est=None, seed=0, post=False, **kw):
    hand = kw.pop("hand", None) or BarrettHand()
    with World() as world:
        body, mesh = _scene(world, model, T_true, post=post)
        state = hand.spawn(world, wrt.T_world_home)
        obs = tactile.execute_wrt(
            world,
            hand,
            state,
            wrt,
            np.eye(4) if T_est is None else T_est,
            body,
            np.random.default_rng(seed),
            **kw,
        )
        moved = world.body_pose(body)
    return obs, mesh, moved


def test_grasp_closes_fingers_one_by_one_on_the_object(tea_box) -> None:
    hand = BarrettHand()
    with World() as world:
        body, _ = _scene(world, tea_box)
        wrt = _top_grasp(0.135)  # fingertips 1 cm above the table, around the 7 cm side
        state = hand.spawn(world, HOME)
        tactile._go_home(world, hand, state, HOME, {})
        u, stopped = tactile.guarded_path(
            world,
            hand,
            state,
            wrt.world_path(np.eye(4)),
            sensed=lambda: bool(tactile.touched_sensors(world, hand, state)),
        )
        assert (u, stopped) == (2.0, False)
        q0 = hand.encoders(world, state)
        assert tactile.close_fingers_guarded(world, hand, state, order=(0,)) == ["contact"]
        q1 = hand.encoders(world, state)
        # only F1 moved, and it stopped well before fully closed
        assert 0.02 < q1[1] < 0.5 and np.isclose(q1[2], q1[1] / 3, atol=0.01)
        assert np.allclose(q1[3:], q0[3:], atol=1e-3)
        assert tactile.close_fingers_guarded(world, hand, state, order=(1, 2)) == [
            "contact",
            "contact",
        ]
        felt = tactile.touched_sensors(world, hand, state)
        assert {"f1_tip", "f2_tip", "f3_tip"} <= set(felt)
        assert np.all(hand.encoders(world, state)[[1, 3, 5]] < 0.5)


def test_noise_free_readings_lie_on_the_object_surface(tea_box) -> None:
    T_true = T_planar(0.01, -0.002, 0.02)  # still fits between the open fingers
    obs, mesh, _ = _run(tea_box, _top_grasp(0.135), T_true, noise=False)
    assert obs.stop_u == 2.0 and not obs.arm_contact
    tips = [c for c in obs.contacts if c.kind == "fingertip"]
    assert len(tips) == 3
    for c in tips:
        dist = abs(trimesh.proximity.signed_distance(mesh, c.position[None])[0])
        assert dist < 0.002, (c.sensor, dist)
        # the normal is the box's outward face normal (±y of the box)
        _, _, tri = trimesh.proximity.closest_point(mesh, c.position[None])
        face_n = mesh.face_normals[tri[0]]
        assert np.degrees(np.arccos(np.clip(c.normal @ face_n, -1, 1))) < 10.0, c.sensor
        assert np.isclose(np.linalg.norm(c.normal), 1.0)


def test_fingertip_noise_has_the_papers_spread(tea_box) -> None:
    """σ 0.5 cm per axis on location, 30° per tangent axis on the normal."""
    hand = BarrettHand()
    with World() as world:
        body, mesh = _scene(world, tea_box)
        state = hand.spawn(world, HOME)
        tactile.execute_wrt(
            world, hand, state, _top_grasp(0.135), np.eye(4), body, np.random.default_rng(1)
        )
        exact = {
            c.sensor: c
            for c in tactile.read_sensors(
                world, hand, state, body, np.random.default_rng(0), noise=False
            )
        }
        rng = np.random.default_rng(7)
        draws = [tactile.read_sensors(world, hand, state, body, rng) for _ in range(300)]
    dp = np.array(
        [[c.position - exact[c.sensor].position for c in d if c.kind == "fingertip"] for d in draws]
    ).reshape(-1, 3)
    assert np.all(np.abs(dp.mean(0)) < 0.001)
    assert np.allclose(dp.std(0), 0.005, rtol=0.15)
    # within 3σ of the true surface (distance along the normal is one Gaussian axis)
    tips = [c for d in draws for c in d if c.kind == "fingertip"]
    dist = np.abs(trimesh.proximity.signed_distance(mesh, np.array([c.position for c in tips])))
    assert np.mean(dist < 0.015) > 0.99
    ang = np.array([np.arccos(np.clip(c.normal @ exact[c.sensor].normal, -1, 1)) for c in tips])
    # a 2-D Gaussian tangent rotation of σ per axis: Rayleigh angle, mean σ √(π/2)
    assert np.isclose(ang.mean(), np.deg2rad(30) * np.sqrt(np.pi / 2), rtol=0.1)


def test_palm_lands_on_a_post_and_the_pad_reports_its_centre() -> None:
    wrt = _top_grasp(0.05, close=False)  # the path would push the palm 20 cm into the post
    hand = BarrettHand()
    with World() as world:
        body, _ = _scene(world, post=True)
        state = hand.spawn(world, HOME)
        obs = tactile.execute_wrt(
            world, hand, state, wrt, np.eye(4), body, np.random.default_rng(0), noise=False
        )
        T_hand = hand.pose(world, state)
        noisy = [
            tactile.read_sensors(world, hand, state, body, np.random.default_rng(s))
            for s in range(50)
        ]
    assert obs.arm_contact and 1.0 < obs.stop_u < 2.0
    # stopped with the palm face on the post's top (z = 0.25), not pushed into it
    assert abs(obs.T_world_hand[2, 3] - BOX[2]) < 0.004
    sensors = {c.sensor: c for c in obs.contacts}
    assert set(sensors) == {"palm_pad"}
    assert np.allclose(sensors["palm_pad"].position, T_hand[:3, 3], atol=1e-6)
    assert np.allclose(sensors["palm_pad"].normal, T_hand[:3, 2], atol=1e-6)
    err = np.array([r[0].position - T_hand[:3, 3] for r in noisy])
    assert np.all(np.linalg.norm(err, axis=1) < 0.05) and np.allclose(err.std(0), 0.01, rtol=0.4)


def test_sideways_path_through_the_object_stops_at_contact(tea_box) -> None:
    """A sweep at 5 cm height across the box stops on touching it (and may bump it)."""
    side = T_from_xyz_rpy([0, 0, 0], [0, np.pi / 2, 0])  # hand +z along world +x
    start = T_from_xyz_rpy([-0.25, 0.0, 0.05]) @ side
    wps = np.stack([start, T_from_xyz_rpy([0.15, 0.0, 0.05]) @ side])
    wrt = StandInWRT("sweep", start, wps, close=False)
    obs, _, T_after = _run(tea_box, wrt, np.eye(4))
    assert obs.arm_contact and obs.stop_u < 2.0
    # the palm face (hand origin) stopped at or just past the box's -x face (x = -0.0675)
    assert -0.08 < obs.T_world_hand[0, 3] < -0.06
    assert obs.contacts, "the contact that stopped the motion is in the readings"
    assert np.linalg.norm(T_after[:2, 3]) < 0.01  # a gentle touch does not shove the box away


@pytest.mark.parametrize("guard", ["any", "sensors"])
def test_guard_any_stops_on_unsensed_contact(guard: str) -> None:
    """F1's and F2's proximal outer faces (no pads) run into a static bar in the air:
    "any" stops there, "sensors" does not feel it (the hand is blocked, the path ends)."""
    start = T_from_xyz_rpy([0.0, 0.2, 0.3]) @ DOWN  # proximal links span z 0.23..0.30
    end = T_from_xyz_rpy([0.0, -0.1, 0.3]) @ DOWN
    wrt = StandInWRT("push", start, end[None], close=False)
    hand = BarrettHand()
    with World() as world:
        world.add_plane()
        bar = world.add_box((0.2, 0.05, 0.05), T_from_xyz_rpy([0.0, 0.0, 0.265]), mass=0.0)
        state = hand.spawn(world, start)
        obs = tactile.execute_wrt(
            world, hand, state, wrt, np.eye(4), bar, np.random.default_rng(0), guard=guard
        )
        links = tactile.touched_links(world, hand, state)
    # F1/F2's outer faces are at y = hand y - 0.058; the bar's +y face at y = 0.025
    if guard == "any":
        assert obs.arm_contact and obs.stop_u < 1.0
        assert abs(obs.T_world_hand[1, 3] - (0.025 + 0.058)) < 0.004
    else:
        assert not obs.arm_contact and obs.stop_u == 1.0
        assert obs.T_world_hand[1, 3] > 0.07  # blocked by the bar without feeling it
        assert links == {"f1_proximal", "f2_proximal"}
    assert obs.contacts == ()


def test_a_miss_completes_the_path_and_closes_fully(tea_box) -> None:
    T_true = T_planar(0.0, 0.35, 0.0)  # far from where the estimate says
    obs, _, _ = _run(tea_box, _top_grasp(0.135), T_true)
    assert obs.stop_u == 2.0 and not obs.arm_contact
    assert obs.contacts == ()
    assert np.all(obs.joints[[1, 3, 5]] > PROX_MAX - 0.02)
    # φ is where the path ended: the estimate's grasp pose
    assert np.allclose(obs.T_world_hand[:3, 3], [0, 0, 0.135], atol=0.002)


def test_execution_is_deterministic_given_the_seed(tea_box) -> None:
    T_true = T_planar(0.01, 0.004, 0.1)
    a, _, _ = _run(tea_box, _top_grasp(0.135), T_true, seed=11, record_path=True)
    b, _, _ = _run(tea_box, _top_grasp(0.135), T_true, seed=11, record_path=True)
    c, _, _ = _run(tea_box, _top_grasp(0.135), T_true, seed=12, record_path=True)
    assert json.dumps(a.to_dict()) == json.dumps(b.to_dict())
    assert json.dumps(a.to_dict()) != json.dumps(c.to_dict())
    assert a.swept_path is not None and len(a.swept_path) > 10


def test_reorientation_turns_the_object(tea_box) -> None:
    wrt = _top_grasp(0.135, name="reorient+0.6", rotate=0.6)
    obs, _, T_after = _run(tea_box, wrt, np.eye(4))
    assert {"f1_tip", "f2_tip", "f3_tip"} <= obs.touched()
    yaw = np.arctan2(T_after[1, 0], T_after[0, 0])
    assert 0.3 < yaw < 0.8  # physics decides; the object turned with the hand


def test_free_space_skips_change_nothing_the_hand_feels(tea_box) -> None:
    """The box's goal and two information WRTs at three offsets, with and without the
    free-space skips: the same stop, the same sensors, the same readings (to within the
    sensor noise), hand pose and joints, the same simulated time (to a step or two); and
    the skips integrate far fewer physics steps."""
    from manipcli.config import resolve
    from manipcli.grasps.database import load_database
    from manipcli.library import find_grasps
    from manipcli.tactile.wrt import generate_wrts

    resolved = resolve(env={})
    hand = BarrettHand()
    database = load_database(find_grasps("box", resolved))
    wrts = generate_wrts(tea_box, hand, database, resolved.config.tactile.wrt)[:3]
    stepped = {True: 0, False: 0}
    for offset in [(0.0, 0.0, 0.0), (0.012, -0.008, 0.15), (-0.02, 0.015, -0.3)]:
        for wrt in wrts:
            out = {}
            for skip in (False, True):
                with World() as world:
                    body = _scene(world, tea_box, T_planar(*offset))[0]
                    world.step(world.steps_for(0.2))
                    state = hand.spawn(world, wrt.T_world_home)
                    obs = tactile.execute_wrt(
                        world, hand, state, wrt, np.eye(4), body, np.random.default_rng(0),
                        noise=False, only_object=True, guard="sensors", skip=skip,
                    )  # fmt: skip
                    out[skip] = obs, world.time, world.body_pose(body)
                    stepped[skip] += world.stepped
            (a, time_a, obj_a), (b, time_b, obj_b) = out[False], out[True]
            assert b.stop_u == a.stop_u and b.arm_contact == a.arm_contact, (wrt.name, offset)
            # a finger may touch a step apart (0.3 mm of fingertip travel)
            assert abs(time_b - time_a) <= 2.5 * world.config.timestep
            assert [c.sensor for c in b.contacts] == [c.sensor for c in a.contacts]
            for x, y in zip(a.contacts, b.contacts, strict=True):
                # a fingertip flat on a face reports the mean of pybullet's contact
                # points over the patch, which shifts by millimetres when a finger
                # arrives a step apart: within twice the sensor's own noise (5 mm)
                sigma = hand.config.fingertip_position_sigma
                assert np.linalg.norm(x.position - y.position) < 2 * sigma, wrt.name
            assert np.allclose(b.T_world_hand, a.T_world_hand, atol=1e-3)
            assert np.allclose(b.joints, a.joints, atol=0.02)
            assert np.linalg.norm(obj_b[:3, 3] - obj_a[:3, 3]) < 2e-3
    assert stepped[True] < 0.4 * stepped[False], stepped


# ---------------------------------------------------------------- Observation records


def _observation() -> Observation:
    rng = np.random.default_rng(5)
    contacts = tuple(
        ContactReading(
            f"s{i}",
            "fingertip" if i else "pad",
            rng.normal(size=3),
            (n := rng.normal(size=3)) / np.linalg.norm(n),
        )
        for i in range(3)
    )
    return Observation(
        wrt="info-0",
        T_world_obj_est=T_planar(0.4, -0.2, 0.7),
        stop_u=1.25,
        arm_contact=True,
        T_world_hand=T_from_xyz_rpy([0.3, 0.1, 0.2], [3.0, 0.1, -0.4]),
        joints=np.linspace(0, 1, 7),
        contacts=contacts,
    )


def test_observation_json_round_trip() -> None:
    obs = _observation()
    back = Observation.from_dict(json.loads(json.dumps(obs.to_dict())))
    assert back.wrt == obs.wrt and back.stop_u == obs.stop_u and back.arm_contact
    assert np.array_equal(back.T_world_hand, obs.T_world_hand)
    assert np.array_equal(back.joints, obs.joints)
    for x, y in zip(back.contacts, obs.contacts, strict=True):
        assert x.sensor == y.sensor and x.kind == y.kind
        assert np.array_equal(x.position, y.position) and np.array_equal(x.normal, y.normal)
    doc = obs.to_dict()
    doc["schema_version"] = 99
    with pytest.raises(ValueError, match="schema_version"):
        Observation.from_dict(doc)


def test_relative_observation_is_in_the_estimated_object_frame() -> None:
    obs = _observation()
    rel = obs.relative()
    T_est_world = inv(obs.T_world_obj_est)
    assert np.allclose(rel.T_world_obj_est, np.eye(4))
    assert np.allclose(rel.T_world_hand, T_est_world @ obs.T_world_hand)
    for r, c in zip(rel.contacts, obs.contacts, strict=True):
        assert np.allclose(r.position, transform_points(T_est_world, c.position[None])[0])
        assert np.allclose(r.normal, T_est_world[:3, :3] @ c.normal)
    # the same contact seen for two estimates that differ by a world motion is the same
    # relative observation: moving everything rigidly leaves relative() unchanged
    M = T_planar(-0.3, 0.5, 1.1)
    moved = Observation(
        obs.wrt,
        M @ obs.T_world_obj_est,
        obs.stop_u,
        obs.arm_contact,
        M @ obs.T_world_hand,
        obs.joints,
        tuple(c.transformed(M) for c in obs.contacts),
    )
    assert np.allclose(moved.relative().T_world_hand, rel.T_world_hand)
    assert np.allclose(moved.relative().contacts[1].position, rel.contacts[1].position)
