"""Conveyor manipulation: Panda kinematics, collision model, planners, shortcutting, grasp set."""

from pathlib import Path

import numpy as np
import pytest

from manip_plugins.planners.arastar import AraStarPlanner
from manip_plugins.planners.ompl import OmplPlanner
from manipcli.conveyor import panda
from manipcli.conveyor.collision import ArmCollision
from manipcli.conveyor.grasping import predict_arrival
from manipcli.conveyor.layout import ConveyorLayout
from manipcli.conveyor.pipeline import ArmPlanner
from manipcli.conveyor.planning import DEFAULT_RESOLUTION, densify, path_valid, shortcut
from manipcli.extension_points import PlanningProblem
from manipcli.grasps.database import load_database
from manipcli.objects.model import load_model
from manipcli.testing import check_planner

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("cls", [OmplPlanner, AraStarPlanner])
def test_planners_pass_the_conformance_check(cls):
    check_planner(cls)


def test_fk_matches_pybullet_panda():
    import pybullet_data

    from manipcli.sim.world import World

    rng = np.random.default_rng(3)
    with World() as world:
        urdf = f"{pybullet_data.getDataPath()}/franka_panda/panda.urdf"
        body = world.load_urdf(urdf, np.eye(4), fixed=True)
        joints = world.joint_indices(body, [f"panda_joint{i}" for i in range(1, 8)])
        hand = world.joint_indices(body, ["panda_hand_joint"])[0]
        for _ in range(5):
            q = rng.uniform(panda.LOWER, panda.UPPER)
            world.reset_joints(body, joints, list(q))
            frames = panda.link_frames(q)
            for i, j in enumerate(joints):
                assert np.allclose(world.link_pose(body, j), frames[i], atol=1e-6)
            # manip's hand frame is the palm face, 0.0584 m along panda_hand's z
            T_hand = world.link_pose(body, hand) @ panda.T_PANDAHAND_HAND
            assert np.allclose(T_hand, frames[7], atol=1e-6)


def test_batched_fk_and_collision_agree_with_single():
    rng = np.random.default_rng(0)
    Q = rng.uniform(panda.LOWER, panda.UPPER, (40, 7))
    layout = ConveyorLayout()
    arm = layout.arms[0]
    col = ArmCollision(arm.T_world_base, layout.arm_obstacles(arm))
    frames = panda.link_frames_batch(Q, arm.T_world_base)
    for k in range(len(Q)):
        assert np.allclose(frames[k], panda.link_frames(Q[k], arm.T_world_base))
    single = np.array([col.is_valid(q) for q in Q])
    assert np.array_equal(col.valid_batch(Q), single)
    assert 0 < single.sum() < len(Q)  # the check discriminates


def test_ik_respects_joint_limits_and_reaches_the_pose():
    rng = np.random.default_rng(1)
    for _ in range(10):
        q_true = np.clip(
            panda.READY + rng.normal(0.0, 0.5, 7), panda.LOWER + 0.3, panda.UPPER - 0.3
        )
        T = panda.fk(q_true)
        q = panda.ik_restarts(T, panda.READY, rng, restarts=8)
        assert q is not None
        assert np.all(q >= panda.LOWER) and np.all(q <= panda.UPPER)
        err = panda.pose_error(panda.fk(q), T)
        assert np.linalg.norm(err[:3]) < 1e-3 and np.linalg.norm(err[3:]) < 1e-2
    # a pose out of reach has no answer
    T_far = np.eye(4)
    T_far[:3, 3] = (2.0, 0.0, 0.5)
    assert panda.ik(T_far, panda.READY) is None


def test_shortcut_keeps_endpoints_and_validity():
    def is_valid(q):  # a wall at x in [0.4, 0.6] for y < 0.8
        return not (0.4 <= q[0] <= 0.6 and q[1] < 0.8)

    path = densify(np.array([[0.1, 0.1], [0.1, 0.9], [0.9, 0.9], [0.9, 0.1]]), 0.01)
    short = shortcut(path, is_valid, 0.01)
    assert np.allclose(short[0], path[0]) and np.allclose(short[-1], path[-1])
    assert len(short) < len(path)
    assert path_valid(short, is_valid, 0.01)
    length = np.linalg.norm(np.diff(short, axis=0), axis=1).sum()
    assert length < np.linalg.norm(np.diff(path, axis=0), axis=1).sum()


@pytest.mark.parametrize("cls", [OmplPlanner, AraStarPlanner])
def test_planner_solves_a_panda_pregrasp_query(cls):
    """Waiting configuration → the feasible pregrasp set of a candlestick on the belt."""
    layout = ConveyorLayout()
    site = layout.arms[0]
    planner = cls()
    arm = ArmPlanner(site.T_world_base, layout.arm_obstacles(site), planner, time_limit=2.0)
    model = load_model(REPO / "objects" / "candlestick")
    grasps = load_database(REPO / "grasps" / "candlestick.toml").for_hand("parallel-jaw")
    arrival = predict_arrival(
        0.9, 0.0, 0.3, -0.33, 0.0, 0.0, site.workspace_centre, direction=layout.direction
    )
    plan, info = arm.plan_pick(
        arrival, grasps, model.symmetry_order, layout.belt_height, np.random.default_rng(0)
    )
    assert plan is not None, info
    assert info["goals"] >= 1
    assert np.allclose(plan.path[0], panda.WAIT)
    assert np.allclose(plan.path[-1], plan.tuple.q_pregrasp)
    assert path_valid(plan.path, arm.collision, DEFAULT_RESOLUTION)
    # the chosen pregrasp puts the hand at the tuple's pregrasp pose
    err = panda.pose_error(arm.kinematics.fk(plan.path[-1]), plan.tuple.T_pregrasp)
    assert np.linalg.norm(err[:3]) < 1e-3
    # and its grasp does not chase the object
    d = plan.tuple.T_grasp[:3, 3] - plan.tuple.T_pregrasp[:3, 3]
    assert d[0] > 0  # the hand moves against the belt's motion (−x) or across it
    assert plan.d_pregrasp > 0 and 0 < plan.d_grasp < plan.traj_g.duration


def test_ompl_plan_depends_on_the_callers_generator_not_on_earlier_plans():
    """A worker process plans for whichever trials it is given: a trial's plan must be the
    same whether the process planned for other trials before it or not (OMPL's generator
    is process-wide; the plugin re-seeds it from the trial's generator on every call)."""

    def is_valid(q):  # a wall at x in [0.4, 0.6] for y < 0.8
        return not (0.4 <= q[0] <= 0.6 and q[1] < 0.8)

    problem = PlanningProblem(
        np.array([0.1, 0.1]),
        [np.array([0.9, 0.1])],
        np.zeros(2),
        np.ones(2),
        is_valid,
        time_limit=5.0,
    )
    planner = OmplPlanner()
    first = planner.plan(problem, np.random.default_rng(3)).path
    for seed in (4, 5):  # other trials' plans in the same process
        other = planner.plan(problem, np.random.default_rng(seed)).path
    again = planner.plan(problem, np.random.default_rng(3)).path
    assert first is not None and again is not None
    assert first.shape == again.shape and np.array_equal(first, again)
    # and the generator matters: a sampling planner's path is not the same for every seed
    assert not (other.shape == first.shape and np.array_equal(other, first))


def _far_arm(planner=None):
    layout = ConveyorLayout()
    site = layout.arms[0]
    arm = ArmPlanner(
        site.T_world_base,
        layout.arm_obstacles(site),
        planner or OmplPlanner(),
        time_limit=2.0,
        drop_point=site.drop_point,
        place_obstacles=layout.arm_place_obstacles(site),
    )
    return layout, site, arm


def test_a_descending_grasp_follows_the_moving_object():
    """Top-down shoe grasps: the hand comes down with the object, not on its upstream part."""
    layout, site, arm = _far_arm()
    grasps = load_database(REPO / "grasps" / "shoe.toml").for_hand("parallel-jaw")
    v = np.array([-0.33, 0.0])
    # the shoe lengthwise on the belt: grasps closing across it exist (collar side wall)
    arrival = predict_arrival(
        0.9, 0.0, 0.0, v[0], v[1], 0.0, site.workspace_centre, direction=layout.direction
    )
    plan, info = arm.plan_pick(arrival, grasps, 1, layout.belt_height, np.random.default_rng(0))
    assert plan is not None, info
    T_pre, T_g = plan.tuple.T_pregrasp, plan.tuple.T_grasp
    assert T_g[2, 2] < -0.9  # a top-down grasp was chosen
    # the pregrasp sits upstream of the object's, by the lead grasp selection gave it
    assert plan.tuple.lead > 0.2
    assert np.allclose(T_pre[:2, 3] - T_g[:2, 3], -v * plan.tuple.lead, atol=0.01)
    # and the hand comes down with the object (tests/test_conveyor_follow.py): relative
    # to the moving object it stays near its straight descent
    assert plan.follows
    d = plan.d_grasp
    worst = 0.0
    for t in np.linspace(0.0, d, 30):
        q, _ = plan.traj_g.sample(t)
        hand = arm.kinematics.fk(q)[:2, 3]
        target = T_g[:2, 3] + v * (t - d)  # the grasp point of the object at time t
        worst = max(worst, float(np.linalg.norm(hand - target)))
    assert worst < 0.025  # a hand held still over the grasp point would be v·d ≈ 0.1 off
    # and a moving object is grasped across its motion when the database allows it
    assert info["grasp_counts"]["across"] >= 1
    assert abs(T_g[:2, 1] @ (v / np.linalg.norm(v))) <= 0.5


def test_grasps_prefer_a_base_turn_to_the_bin():
    """Every tuple sent to the planner lets the base joint turn the hand over the bin."""
    layout, site, arm = _far_arm()
    grasps = load_database(REPO / "grasps" / "candlestick.toml").for_hand("parallel-jaw")
    arrival = predict_arrival(
        0.9, 0.0, 0.3, -0.33, 0.0, 0.0, site.workspace_centre, direction=layout.direction
    )
    tuples, counts = arm.grasp_set(arrival, grasps, 0, layout.belt_height)
    assert tuples and counts["preferred"] >= 1
    assert all(arm.base_turn_reaches_bin(g.q_postgrasp) for g in tuples)
    # a postgrasp with the upper arm rolled over (a dynamic pick that found no upright
    # way to the bin): the hand is over the belt, but the base joint lacks the range
    q = np.array([1.6552, -1.3932, -1.7624, -2.0493, 0.0418, 2.1763, -0.9757])
    assert abs(arm.kinematics.fk(q)[1, 3]) < 0.1
    assert not arm.base_turn_reaches_bin(q)


def test_cartesian_line_keeps_the_hand_on_the_line():
    layout, site, arm = _far_arm()
    q0 = panda.ik(_pose(site.workspace_centre + [0.0, 0.0, 0.2]), panda.WAIT, site.T_world_base)
    assert q0 is not None
    T0 = arm.kinematics.fk(q0)
    T1 = T0.copy()
    T1[:3, 3] += [0.1, 0.12, 0.06]
    path = arm.cartesian_line(q0, T1, tolerance=0.003)
    assert path is not None and np.allclose(path[0], q0)
    assert np.allclose(arm.kinematics.fk(path[-1])[:3, 3], T1[:3, 3], atol=1e-3)
    a, b = T0[:3, 3], T1[:3, 3]
    u = (b - a) / np.linalg.norm(b - a)
    for qa, qb in zip(path[:-1], path[1:], strict=True):
        for s in np.linspace(0, 1, 9):
            x = arm.kinematics.fk(qa + (qb - qa) * s)[:3, 3]
            off = (x - a) - ((x - a) @ u) * u
            assert np.linalg.norm(off) < 0.004


def _pose(p):
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # pointing down
    T[:3, 3] = p
    return T


def test_grasp_selection_settles_for_what_it_has_at_the_deadline():
    """A moving object does not wait: past its deadline grasp selection stops at one tuple."""
    layout, site, arm = _far_arm()
    grasps = load_database(REPO / "grasps" / "candlestick.toml").for_hand("parallel-jaw")
    arrival = predict_arrival(
        0.9, 0.0, 0.3, -0.33, 0.0, 0.0, site.workspace_centre, direction=layout.direction
    )
    full, counts = arm.grasp_set(arrival, grasps, 0, layout.belt_height)
    assert len(full) > 1 and "stopped" not in counts
    late, counts = arm.grasp_set(arrival, grasps, 0, layout.belt_height, deadline=0.0)
    assert len(late) == 1 and counts["stopped"] == 1


def test_a_static_pick_keeps_its_pregrasp_motion_clear_of_the_object():
    """A candlestick standing in front of the arm (a static pick of the report that the
    hand knocked over): the straight joint motion to the chosen pregrasp sweeps the
    fingers through it; told the object rests there, traj_p comes round it instead."""
    from manipcli.conveyor.pipeline import RESTING_CLEARANCE, RestingObject

    layout, site, arm = _far_arm()
    arm.time_limit = 0.2
    model = load_model(REPO / "objects" / "candlestick")
    grasps = load_database(REPO / "grasps" / "candlestick.toml").for_hand("parallel-jaw")
    arrival = predict_arrival(
        0.2534,
        0.02,
        3.1373,
        0.0,
        0.0,
        0.0,
        site.workspace_centre,
        min_speed=0.1,
        direction=layout.direction,
    )
    assert arrival.t_pred is None  # at rest: picked at once
    resting = RestingObject(model.sdf(), arrival.T_world_obj(layout.belt_height), arm.collision)

    def closest(plan) -> float:
        _, Q, _ = plan.traj_p.sample_uniform(0.005)
        return float(resting.clearance(Q).min())

    args = (arrival, grasps, model.symmetry_order, layout.belt_height)
    blind, _ = arm.plan_pick(*args, np.random.default_rng(0))
    assert blind is not None and closest(blind) < 0.0  # the sweep the report saw
    plan, info = arm.plan_pick(*args, np.random.default_rng(0), resting=resting)
    assert plan is not None and info["detour"]
    assert closest(plan) >= RESTING_CLEARANCE - 1e-6
    # still a motion to a feasible pregrasp, valid in the cell, charged to planning
    assert np.allclose(plan.path[0], panda.WAIT)
    assert np.allclose(plan.path[-1], plan.tuple.q_pregrasp)
    assert path_valid(plan.path, arm.collision, DEFAULT_RESOLUTION)
    assert info["planning_ms"] >= info["detour_ms"] > 0


def test_a_steep_release_backs_out_along_the_hand_axis():
    """A rim grasp released in the bin, the hand tilted 30° from the vertical (the small
    basket's ``sampled-8``): straight up is out of the arm's reach for a straight hand
    line, so the open hand backs out along its own axis, off the rim, then up."""
    layout, site, arm = _far_arm()
    a = np.array([0.5, 0.0, -np.sqrt(0.75)])  # the approach: the hand's z axis
    T = np.eye(4)
    T[:3, 1] = [0.0, 1.0, 0.0]
    T[:3, 0] = np.cross(T[:3, 1], a)
    T[:3, 2] = a
    T[:3, 3] = [0.62, 0.74, 0.394]  # low in the bin, fingers around the rim
    q = panda.ik(T, arm.q_wait, site.T_world_base, max_iterations=200)
    assert q is not None
    traj = arm.retreat(q, 0.10, up=0.25)
    assert traj is not None
    hand = np.array([arm.kinematics.fk(w)[:3, 3] for w in traj.waypoints])
    # first along −a by 10 cm (within the straight line's tolerance), then only upwards
    k = int(np.argmin(np.linalg.norm(hand - (T[:3, 3] - 0.10 * a), axis=1)))
    assert np.linalg.norm(hand[k] - (T[:3, 3] - 0.10 * a)) < 0.004
    assert np.allclose(hand[k:, :2], hand[k, :2], atol=0.004)
    assert hand[-1, 2] - hand[k, 2] > 0.09


class _Counting:
    """A planner plugin passed through, its calls counted."""

    def __init__(self, planner):
        self.planner, self.calls = planner, 0

    def plan(self, problem, rng):
        self.calls += 1
        return self.planner.plan(problem, rng)


def test_the_place_path_comes_from_the_place_planner():
    """A postgrasp of the report's dynamic ARA* run (the small basket's side grasp, arm
    upper arm rolled over) whose upright path into the bin needs a planner: the place
    planner (OMPL) is asked, not the pick planner, and finds one."""
    layout = ConveyorLayout()
    site = layout.arms[0]
    pick, place = _Counting(AraStarPlanner()), _Counting(OmplPlanner())
    arm = ArmPlanner(
        site.T_world_base,
        layout.arm_obstacles(site),
        pick,
        drop_point=site.drop_point,
        place_obstacles=layout.arm_place_obstacles(site),
        place_planner=place,
        place_time_limit=10.0,  # which planner is asked is the point, not its speed under load
    )
    q_post = np.array([1.6043, -1.2979, -1.7221, -1.9908, -0.0076, 2.2281, -0.9653])
    attached = np.array([0.0, 0.0, 0.045, 0.04])
    traj, info = arm.plan_place(q_post, np.random.default_rng(0), attached, hang=0.1)
    assert info["method"] == "planner" and place.calls >= 1 and pick.calls == 0
    assert traj is not None, info
    # upright all the way: the constraint the planner was given
    valid = arm.upright_valid(arm.kinematics.fk(q_post)[:3, :3], attached)
    assert path_valid(traj.waypoints, valid, DEFAULT_RESOLUTION)
