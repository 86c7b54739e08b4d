"""WRTs: generation from an object and a hand, the set file, the goal grasp requirement."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_tactile_precompute import FAST, StandInHand

from manipcli.errors import BadInput
from manipcli.grasps.database import GoalRegion, Grasp, GraspDatabase
from manipcli.objects.build import build_model
from manipcli.tactile.wrt import (
    WRT,
    WRTConfig,
    WRTSet,
    generate_wrts,
    goal_wrt,
    hand_points,
    info_wrts,
    interpolate_path,
    load_wrts,
    open_joints,
    parallel_face_pairs,
    reorient_wrt,
    save_wrts,
    sweep_wrt,
)
from manipcli.transforms import T_from_xyz_rpy, transform_points

HAND = StandInHand()
FINGERS = {1: ("f1_prox", "f1_dist"), 2: ("f2_prox", "f2_dist"), 3: ("f3_prox", "f3_dist")}


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    # 12 x 5 x 6 cm: only the y faces (5 cm apart) fit the stand-in's 8.8 cm opening
    model, _ = build_model(
        "box", primitive="box 0.12 0.05 0.06", out_root=tmp_path_factory.mktemp("o"), config=FAST
    )
    return model


def _database(hand: str = "stand-in") -> GraspDatabase:
    T_grasp = T_from_xyz_rpy([0.0, 0.0, 0.17], [math.pi, 0.0, 0.0])
    T_pre = T_grasp.copy()
    T_pre[2, 3] += 0.1
    grasp = Grasp(
        name="g0",
        hand=hand,
        T_obj_grasp=T_grasp,
        T_obj_pregrasp=T_pre,
        postgrasp_lifts=np.array([[0, 0, 0.05], [0, 0, 0.12]]),
        preshape={"spread": 0.2},
        goal_region=GoalRegion(0.01, 0.01, 0.15, math.pi),
        source="explicit",
        verified=True,
    )
    return GraspDatabase(object="box", object_hash="x" * 64, grasps=[grasp])


def test_goal_wrt_comes_from_the_grasp_database(box):
    db = _database()
    config = WRTConfig(costs={"goal": 2.5, "info": 1.0, "sweep": 1.0, "reorient": 1.0})
    w = goal_wrt(box, HAND, db, config)
    g = db.grasps[0]
    assert w.kind == "goal" and w.name == "goal" and w.close
    np.testing.assert_array_equal(w.waypoints[-2:], np.stack([g.T_obj_pregrasp, g.T_obj_grasp]))
    if w.k == 3:  # a low pregrasp is reached from straight above it, clear of the box
        via = w.waypoints[0]
        np.testing.assert_allclose(via[:3, :3], g.T_obj_pregrasp[:3, :3])
        np.testing.assert_allclose(via[:2, 3], g.T_obj_pregrasp[:2, 3])
        assert via[2, 3] > box.mesh().bounds[1, 2] + 0.1
    assert w.preshape == {"spread": 0.2}
    assert w.lift == pytest.approx(0.12) and w.cost == 2.5
    # the path: home, then the waypoints moved with the estimated pose
    T_est = T_from_xyz_rpy([0.4, 0.1, 0.0], [0, 0, 0.3])
    path = w.world_path(T_est)
    assert path.shape == (w.k + 1, 4, 4)
    np.testing.assert_allclose(path[0], w.T_world_home)
    np.testing.assert_allclose(path[-1], T_est @ g.T_obj_grasp)


def test_missing_goal_grasp_names_the_command_that_records_one(box):
    for db in (None, _database(hand="parallel-jaw")):
        with pytest.raises(BadInput) as err:
            generate_wrts(box, HAND, db)
        assert "no goal grasp" in err.value.problem
        assert "manip record-grasp box --hand stand-in --grasp" in err.value.fix
        assert "--verify" in err.value.fix


def test_parallel_face_pairs_of_a_box(box):
    pairs = parallel_face_pairs(box.mesh(), max_separation=0.08)
    assert pairs, "the y faces of the box are a pair"
    for a, b, sep in pairs:
        assert abs(a.normal[1]) > 0.99 and a.normal @ b.normal < -0.99
        assert sep == pytest.approx(0.05, abs=1e-6)
    # with a wider opening the x faces (12 cm apart) count too
    seps = sorted({round(s, 4) for *_, s in parallel_face_pairs(box.mesh(), 0.2)})
    assert seps == [0.05, 0.12]


def test_information_wrts_put_the_fingers_on_either_side_of_parallel_faces(box):
    goal = goal_wrt(box, HAND, _database())
    wrts = info_wrts(box, HAND, WRTConfig(info_count=4), goal)
    assert 3 <= len(wrts) <= 4
    assert [w.name for w in wrts] == [f"info-{i}" for i in range(len(wrts))]
    finals = np.array([w.waypoints[-1][:3, 3] for w in wrts])
    # diverse: no two end poses within 1 cm of each other
    gaps = np.linalg.norm(finals[:, None] - finals[None], axis=2) + np.eye(len(wrts))
    assert gaps.min() > 0.01
    pts = hand_points(HAND, open_joints(HAND), 0.005)
    for w in wrts:
        T = w.waypoints[-1]
        # the fingers close along the box's y axis, the normal of the 5 cm faces
        assert abs(T[:3, 1] @ [0.0, 1.0, 0.0]) > 0.99
        sides = {}
        for f, links in FINGERS.items():
            p = transform_points(T, np.concatenate([pts[k] for k in links]))
            sides[f] = p
        y1 = np.concatenate([sides[1][:, 1], sides[2][:, 1]])
        y3 = sides[3][:, 1]
        # F1/F2 on one side of the box, F3 on the other, each clear of its face (2.5 cm)
        assert (y1.min() > 0.025 and y3.max() < -0.025) or (y1.max() < -0.025 and y3.min() > 0.025)
        # and close to it: the open fingers' inner faces within 2.5 cm of the faces
        gap1 = np.abs(y1).min() - 0.025
        gap3 = np.abs(y3).min() - 0.025
        assert 0 < gap1 < 0.025 and 0 < gap3 < 0.025
        # some finger reaches the faces' height range (0..6 cm) at the end
        every = np.concatenate(list(sides.values()))
        assert every[:, 2].min() < 0.06 and every[:, 2].min() > -0.03
        # the approach is a straight line along the hand's own axis
        step = w.waypoints[-1][:3, 3] - w.waypoints[-2][:3, 3]
        np.testing.assert_allclose(step / np.linalg.norm(step), T[:3, 2], atol=1e-9)
    # candidates far from the goal grasp come first: the first differs from the goal pose
    assert np.linalg.norm(finals[0] - goal.waypoints[-1][:3, 3]) > 0.02


def test_sweep_and_reorientation(box):
    config = WRTConfig(sweep_height=0.02, reorient_angle=1.2)
    s = sweep_wrt(box, HAND, config)
    assert s.kind == "sweep" and not s.close
    pts = np.concatenate(list(hand_points(HAND, open_joints(HAND), 0.005).values()))
    start, end = s.waypoints[-2], s.waypoints[-1]
    for T in (start, end):
        assert transform_points(T, pts)[:, 2].min() == pytest.approx(0.02, abs=1e-6)
    assert start[0, 3] < box.bounds[0, 0] - 0.1 and end[0, 3] > box.bounds[1, 0] + 0.1
    # the pass crosses the estimated pose: points along it cover x = 0 at low height
    mid = interpolate_path(s.waypoints, [1.5])[0]
    assert abs(mid[0, 3]) < 1e-9
    r = reorient_wrt(box, HAND, config)
    assert r.kind == "reorient" and r.rotate == pytest.approx(1.2) and r.name == "reorient+1.20"
    T = r.waypoints[-1]
    np.testing.assert_allclose(T[:2, 3], box.center_of_mass[:2], atol=1e-9)
    assert T[:3, 2] @ [0, 0, -1.0] > 0.999  # from above
    assert abs(T[:3, 1] @ [0, 1.0, 0]) > 0.999  # closing across the narrow (5 cm) side
    # the palm stays above the top of the box
    palm = transform_points(T, hand_points(HAND, open_joints(HAND), 0.005)["palm"])
    assert palm[:, 2].min() > box.bounds[1, 2]


def test_set_file_round_trip_and_staleness(box, tmp_path):
    wrts = generate_wrts(box, HAND, _database())
    kinds = [w.kind for w in wrts]
    assert kinds[0] == "goal" and kinds[-2:] == ["sweep", "reorient"] and "info" in kinds
    assert len({w.name for w in wrts}) == len(wrts)
    costs = WRTConfig().costs
    assert all(w.cost == costs[w.kind] for w in wrts)
    path = save_wrts(WRTSet("box", box.input_hash, HAND.name, wrts), tmp_path / "box.wrt.toml")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]
    back = load_wrts(path)
    assert back.object == "box" and back.hand == "stand-in" and not back.is_stale(box.input_hash)
    assert back.is_stale("0" * 64)
    for a, b in zip(wrts, back.wrts, strict=True):
        assert a.to_dict() == b.to_dict()
    assert back.get("sweep").kind == "sweep"
    with pytest.raises(BadInput, match="did you mean"):
        back.get("sweeep")
    text = path.read_text().replace("schema_version = 1", "schema_version = 9")
    (tmp_path / "new.toml").write_text(text)
    with pytest.raises(BadInput, match="schema_version 9"):
        load_wrts(tmp_path / "new.toml")
    with pytest.raises(BadInput, match="does not exist"):
        load_wrts(tmp_path / "none.toml")


def test_wrt_rejects_bad_shapes_and_kinds():
    home = np.eye(4)
    with pytest.raises(ValueError, match="kind"):
        WRT("x", "dance", home, np.eye(4)[None], {})
    with pytest.raises(ValueError, match="waypoints"):
        WRT("x", "info", home, np.eye(4), {})


def test_interpolation_is_lerp_and_slerp():
    a = T_from_xyz_rpy([0, 0, 0], [0, 0, 0])
    b = T_from_xyz_rpy([1, 2, 0], [0, 0, 1.0])
    T = interpolate_path(np.stack([a, b]), [0.0, 0.25, 1.0])
    np.testing.assert_allclose(T[0], a, atol=1e-12)
    np.testing.assert_allclose(T[2], b, atol=1e-12)
    np.testing.assert_allclose(T[1][:3, 3], [0.25, 0.5, 0])
    np.testing.assert_allclose(
        T[1][:3, :3], T_from_xyz_rpy([0, 0, 0], [0, 0, 0.25])[:3, :3], atol=1e-12
    )
