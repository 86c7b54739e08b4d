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
