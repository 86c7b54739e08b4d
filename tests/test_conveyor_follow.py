"""Conveyor: a descending grasp that moves with the belt (``manipcli.conveyor.follow``)."""

from pathlib import Path

import numpy as np
import pytest

from manip_plugins.planners.ompl import OmplPlanner
from manipcli.conveyor import panda
from manipcli.conveyor.follow import GRASP_HOLD, follow_grasp, hand_positions
from manipcli.conveyor.grasping import predict_arrival
from manipcli.conveyor.layout import ConveyorLayout
from manipcli.conveyor.pipeline import ArmPlanner
from manipcli.conveyor.timing import limits
from manipcli.grasps.database import load_database

REPO = Path(__file__).resolve().parents[1]
V = np.array([-0.33, 0.0])


def _derivative(f, t, h=1e-5):
    return (f(t + h) - f(t - h)) / (2 * h)


def test_hand_path_starts_at_rest_and_ends_moving_with_the_object():
    P, G, lift = np.array([0.3, 0.1, 0.7]), np.array([0.3, 0.1, 0.6]), np.array([0, 0, 0.1])
    D, T_e, H, L = 0.4, 0.2, 0.2, 0.45
    v3 = np.array([*V, 0.0])

    def x(t):
        return hand_positions(np.atleast_1d(t), P, G, lift, V, D, T_e, H, L)[0]

    # at rest at the start, v·T_e/2 downstream of the object's pregrasp at that time
    assert np.allclose(_derivative(x, 1e-4), 0.0, atol=1e-3)
    assert np.allclose(x(0.0), P + v3 * (0.0 - D) + v3 * T_e / 2, atol=1e-9)
    # after the blend, on the straight object-fixed line from the pregrasp to the grasp
    for t in np.linspace(T_e, D, 7):
        rel = x(t) - v3 * (t - D)  # where the object is at t, relative to its pose at D
        off = rel - G
        assert np.linalg.norm(np.cross(off, (P - G) / np.linalg.norm(P - G))) < 1e-9
    # at the grasp, and through the hold, at the grasp pose moving with the object
    for t in np.linspace(D, D + H, 5):
        assert np.allclose(x(t), G + v3 * (t - D), atol=1e-9)
        assert np.allclose(_derivative(x, t), v3, atol=1e-3)
    # the lift ends at rest at the planned postgrasp (the grasp pose at D plus the lift)
    end = D + H + L
    assert np.allclose(_derivative(x, end + 0.01), 0.0, atol=1e-6)
    assert np.allclose(x(end), G + lift, atol=1e-9)


def _far_arm():
    layout = ConveyorLayout()
    site = layout.arms[0]
    arm = ArmPlanner(
        site.T_world_base,
        layout.arm_obstacles(site),
        OmplPlanner(),
        time_limit=2.0,
        drop_point=site.drop_point,
        place_obstacles=layout.arm_place_obstacles(site),
    )
    return layout, site, arm


def _shoe_tuple(yaw=2.0):
    layout, site, arm = _far_arm()
    grasps = load_database(REPO / "grasps" / "shoe.toml").for_hand("parallel-jaw")
    arrival = predict_arrival(
        0.9, 0.0, yaw, V[0], V[1], 0.0, site.workspace_centre, direction=layout.direction
    )
    tuples, _ = arm.grasp_set(arrival, grasps, 1, layout.belt_height)
    g = next(t for t in tuples if t.lead > 0.0)
    return arm, g


@pytest.mark.parametrize("yaw", [2.0, -1.5])
def test_followed_grasp_stays_in_the_object_frame_within_the_arm_limits(yaw):
    arm, g = _shoe_tuple(yaw)
    out = follow_grasp(
        arm.T_world_base,
        g.q_pregrasp,
        g.T_pregrasp,
        g.T_grasp,
        g.T_postgrasp[:3, 3] - g.T_grasp[:3, 3],
        V,
        g.lead,
        0.45,
        arm.grasp_collision,
    )
    traj, chosen = out
    assert traj is not None, chosen
    D, beta = chosen["D"], chosen["beta"]
    assert traj.time_at_waypoint(1) == pytest.approx(D)
    assert traj.time_at_waypoint(2) == pytest.approx(D + GRASP_HOLD)
    # it starts where the arm waits, at rest
    q0, qd0 = traj.sample(0.0)
    assert np.allclose(q0, g.q_pregrasp, atol=1e-3) and np.allclose(qd0, 0.0, atol=1e-9)
    # the Panda's velocity, acceleration and jerk limits, by finite differences of what
    # the arm is commanded
    vmax, amax, jmax = limits(1.0)
    dt = 1e-3
    t, Q, Qd = (a[:-1] for a in traj.sample_uniform(dt))  # the last step is shorter
    assert np.all(np.abs(np.diff(Q, axis=0) / dt) <= vmax * 1.01)
    assert np.all(np.abs(Qd) <= vmax * 1.001)
    acc = np.diff(Qd, axis=0) / dt
    assert np.all(np.abs(acc) <= amax * 1.01)
    assert np.all(np.abs(np.diff(acc, axis=0) / dt) <= jmax * 1.05)
    # relative to the moving object: on its straight approach line once the blend is
    # over, never more than v·T_e/2 off it before, at the grasp pose during the hold
    v3 = np.array([*V, 0.0])
    G = g.T_grasp[:3, 3]
    P = g.T_pregrasp[:3, 3] + v3 * g.lead
    a = (P - G) / np.linalg.norm(P - G)
    hand = panda.link_frames_batch(Q, arm.T_world_base)[:, 7, :3, 3]
    rel = hand - v3 * np.minimum(t - D, GRASP_HOLD)[:, None] - G
    off = np.linalg.norm(rel - (rel @ a)[:, None] * a, axis=1)
    descent = t <= D
    assert np.max(off[descent & (t >= beta * D)]) < 1.5e-3
    assert np.max(off[descent]) <= 0.33 * beta * D / 2 + 1.5e-3
    hold = (t >= D) & (t <= D + GRASP_HOLD)
    assert np.max(np.linalg.norm(rel[hold], axis=1)) < 1.5e-3
    # the hand's orientation is the grasp's all along
    R = panda.link_frames_batch(Q[::20], arm.T_world_base)[:, 7, :3, :3]
    assert np.max(np.abs(R - g.T_grasp[:3, :3])) < 1e-3
    # and it ends at rest at the tuple's postgrasp pose
    q_end, qd_end = traj.sample(traj.duration)
    assert np.allclose(arm.kinematics.fk(q_end)[:3, 3], g.T_postgrasp[:3, 3], atol=1e-3)
    assert np.allclose(qd_end, 0.0, atol=1e-9)


def test_follow_refuses_what_it_cannot_do():
    arm, g = _shoe_tuple()
    args = (
        arm.T_world_base,
        g.q_pregrasp,
        g.T_pregrasp,
        g.T_grasp,
        g.T_postgrasp[:3, 3] - g.T_grasp[:3, 3],
        V,
    )

    # a motion in collision everywhere
    class Never:
        def batch(self, Q):
            return np.zeros(len(Q), dtype=bool)

    traj, info = follow_grasp(*args, g.lead, 0.45, Never())
    assert traj is None and info["reason"] == "off its path or in collision"
    # a pregrasp that was not moved upstream: nothing to follow
    traj, info = follow_grasp(*args, 0.0, 0.45, arm.grasp_collision)
    assert traj is None and info["reason"] == "nothing to follow"
    # limits too tight for any blend at this lead (20% of the Panda's)
    traj, info = follow_grasp(*args, g.lead, 0.45, arm.grasp_collision, speed_scale=0.2)
    assert traj is None and info["reason"] == "beyond the limits"


def test_a_moving_descent_is_planned_to_follow_and_a_static_one_is_not():
    layout, site, arm = _far_arm()
    grasps = load_database(REPO / "grasps" / "shoe.toml").for_hand("parallel-jaw")
    moving = predict_arrival(
        0.9, 0.0, 0.0, V[0], V[1], 0.0, site.workspace_centre, direction=layout.direction
    )
    plan, info = arm.plan_pick(moving, grasps, 1, layout.belt_height, np.random.default_rng(0))
    assert plan is not None and plan.follows and info["follow"]["D"] == plan.d_grasp
    # the lift comes back to the tuple's postgrasp, from where the base joint turns the
    # hand over the bin (the preference the tuple was chosen by)
    q_end = plan.traj_g.waypoints[-1]
    assert np.allclose(arm.kinematics.fk(q_end)[:3, 3], plan.tuple.T_postgrasp[:3, 3], atol=1e-3)
    assert arm.base_turn_reaches_bin(q_end)
    static = predict_arrival(
        *site.workspace_centre[:2], 0.0, 0.0, 0.0, 0.0, site.workspace_centre, min_speed=0.1
    )
    plan, info = arm.plan_pick(static, grasps, 1, layout.belt_height, np.random.default_rng(0))
    assert plan is not None and not plan.follows and "follow" not in info
    assert plan.d_grasp == pytest.approx(plan.traj_g.time_at_waypoint(1))


def test_a_descent_that_cannot_follow_is_a_last_resort():
    """A top-down tuple whose pregrasp has no IK upstream keeps the object-fixed pregrasp
    (its hand would come down on the object's upstream part): others go first."""
    layout, site, arm = _far_arm()
    grasps = load_database(REPO / "grasps" / "shoe.toml").for_hand("parallel-jaw")
    arrival = predict_arrival(
        0.9, 0.0, 0.0, V[0], V[1], 0.0, site.workspace_centre, direction=layout.direction
    )
    tuples, _ = arm.grasp_set(arrival, grasps, 1, layout.belt_height)
    followed = [t for t in tuples if t.lead > 0.0]
    assert followed
    blocked = followed[0].T_grasp[:3, 3]
    real = arm._ik_for_grasp

    def ik(T, seed):
        # no solution at a pregrasp moved upstream (+x here) of that grasp point
        p = T[:3, 3]
        if p[0] - blocked[0] > 0.05 and abs(p[1] - blocked[1]) < 0.01 and p[2] > blocked[2]:
            return None
        return real(T, seed)

    arm._ik_for_grasp = ik
    tuples, counts = arm.grasp_set(arrival, grasps, 1, layout.belt_height)
    assert tuples
    unfollowed = [t for t in tuples if t.lead == 0.0 and t.T_grasp[2, 2] < -0.9]
    assert not unfollowed
    # they were solved, and left out by the preference only
    assert counts["feasible"] > counts["preferred"]


def test_past_its_deadline_grasp_selection_looks_on_for_a_preferred_tuple(monkeypatch):
    """ARA*'s longer planning limit leaves grasp selection no time: it kept the first
    tuple solved even when that was a last resort. Past the deadline it now goes on for
    a preferred one, for PREFER_GRACE at most."""
    import time

    from manipcli.conveyor import grasping

    layout, site, arm = _far_arm()
    grasps = load_database(REPO / "grasps" / "candlestick.toml").for_hand("parallel-jaw")
    arrival = predict_arrival(
        0.9, 0.0, 0.3, V[0], V[1], 0.0, site.workspace_centre, direction=layout.direction
    )
    cands = grasping.candidate_poses(
        grasps, arrival.T_world_obj(layout.belt_height), grasping.symmetry_turns(0)
    )

    def select(grace):
        monkeypatch.setattr(grasping, "PREFER_GRACE", grace)
        seen = []

        def prefer(t):  # the second tuple solved is the preferred one
            seen.append(t)
            return len(seen) == 2

        tuples, counts = grasping.feasible_grasps(
            cands,
            arrival.velocity,
            arm._ik_for_grasp,
            arm.q_wait,
            arm.chase_angle,
            6,
            prefer=prefer,
            deadline=time.perf_counter(),  # already past when the second is tried
        )
        return tuples, counts, seen

    tuples, counts, seen = select(grace=60.0)
    assert counts["preferred"] == 1 and tuples == [seen[1]] and counts["stopped"] == 1
    tuples, counts, seen = select(grace=0.0)
    assert len(seen) == 1 and tuples == seen and counts["preferred"] == 0
