"""The episode loop (choose, execute at the MAP pose, update, grasp), without a simulator.

Strategies, WRTs, tables and observations are stand-ins; the belief update is manip's.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from manipcli.grasps.database import GoalRegion
from manipcli.tactile.belief import initial_belief, regrid, risk
from manipcli.tactile.decision import GRASP, Decision, DecisionContext, Strategy
from manipcli.tactile.episode import STOP_LIFTED, STOP_MAX_ACTIONS, run_episode
from manipcli.tactile.grid import GridSpec
from manipcli.transforms import T_planar

GRID = GridSpec((9, 9, 7), (0.01, 0.01, 0.05), 2 * np.pi)
REGION = GoalRegion(0.01, 0.01, 0.15, 2 * np.pi)


def _wrt(name, kind, rotate=0.0):
    return SimpleNamespace(name=name, kind=kind, rotate=rotate, cost=1.0)


def _table(name, grid=GRID):
    k = 5
    return SimpleNamespace(
        wrt=name,
        grid=grid,
        path_u=np.linspace(0.0, 2.0, k),
        depth_profile=np.zeros((*grid.shape, k), np.float32),
        finger_depth=np.zeros((*grid.shape, 3), np.float32),
    )


WRTS = {
    "goal": _wrt("goal", "goal"),
    "info-0": _wrt("info-0", "info"),
    "reorient+1.57": _wrt("reorient+1.57", "reorient", rotate=1.57),
}


def _ctx(max_actions=3, delta=0.1, grid=GRID):
    return DecisionContext(
        wrts=WRTS,
        tables={n: _table(n, grid) for n in WRTS},
        sdf=None,
        params=None,
        goal_region=REGION,
        delta=delta,
        max_actions=max_actions,
    )


class Always(Strategy):
    """Chooses the same action every time (a test double, not a real strategy)."""

    name = "always"

    def __init__(self, action):
        super().__init__()
        self.action = action

    def choose(self, belief, history, ctx):
        return Decision(self.action, 0.5, 0.0, {})


def _no_contact(wrt, T_est):
    """An observation in which the move completed without touching anything."""
    return SimpleNamespace(
        wrt=wrt.name,
        T_world_obj_est=np.asarray(T_est),
        stop_u=2.0,
        arm_contact=False,
        T_world_hand=np.eye(4),
        joints=np.zeros(7),
        contacts=(),
        touched=lambda: set(),
    )


def _belief():
    return initial_belief(GRID, (0.3, -0.1, 0.2), (0.01, 0.01, 0.1))


def test_grasp_at_once_executes_nothing_and_grasps_at_the_map_pose():
    calls, grasps = [], []
    b = _belief()
    episode, out = run_episode(
        Always(GRASP),
        b,
        _ctx(),
        lambda w, T: calls.append(w.name),
        lambda w, T: grasps.append((w.name, T)) or "judged",
    )
    assert calls == [] and len(grasps) == 1
    name, T = grasps[0]
    assert name == "goal"
    np.testing.assert_allclose(T, T_planar(*b.map_pose()))
    assert episode.actions == 1 and episode.grasp_result == "judged"
    assert out is b


def test_after_max_actions_the_goal_grasp_runs_whatever_the_strategy_wants():
    poses = []

    def execute(wrt, T):
        poses.append(T)
        return _no_contact(wrt, T)

    seen = []
    episode, _ = run_episode(
        Always("info-0"),
        _belief(),
        _ctx(max_actions=3),
        execute,
        lambda w, T: None,
        on_belief=lambda i, b: seen.append(i),
    )
    assert len(poses) == 3 and episode.stop == STOP_MAX_ACTIONS
    assert [s.action for s in episode.steps] == ["info-0"] * 3
    assert seen == [0, 1, 2, 3]  # the initial belief, then one per step
    assert episode.actions == 4  # three touches and the grasp
    assert all(np.isfinite(s.risk_after) for s in episode.steps)


def test_an_unreachable_goal_is_replaced_by_the_reorientation():
    state = {"reoriented": False}

    def execute(wrt, T):
        if wrt.kind == "reorient":
            state["reoriented"] = True
        return _no_contact(wrt, T)

    def reachable(wrt, T):
        return state["reoriented"]

    episode, belief = run_episode(
        Always(GRASP), _belief(), _ctx(), execute, lambda w, T: "done", reachable=reachable
    )
    assert [s.action for s in episode.steps] == ["reorient+1.57"]
    assert episode.steps[0].forced and episode.infeasible_goal_skips == 1
    # the reorientation recentres the belief on where it turned the object
    assert belief.origin[2] != pytest.approx(_belief().origin[2])
    assert episode.grasp_result == "done"


def test_a_refined_belief_and_its_context_take_over_from_the_step_it_is_offered():
    fine_grid = GridSpec((9, 9, 7), (0.002, 0.002, 0.01), 2 * np.pi)
    fine_ctx = _ctx(max_actions=3, grid=fine_grid)
    asked, offered, poses = [], [], []

    def refine(b):
        asked.append(b.grid)
        if len(asked) < 2:
            return None
        offered.append(regrid(b, fine_grid, b.map_pose() + (0.001, 0.0, 0.0)))
        return offered[0], fine_ctx

    def execute(wrt, T):
        poses.append(T)
        return _no_contact(wrt, T)

    episode, belief = run_episode(
        Always("info-0"), _belief(), _ctx(max_actions=3), execute, lambda w, T: None, refine=refine
    )
    # asked after the first and the second update; the second answer is used, and never
    # asked again
    assert asked == [GRID, GRID] and episode.refined_after == 2
    assert belief.grid == fine_grid
    # the third touch runs at the offered belief's MAP
    np.testing.assert_allclose(poses[2], T_planar(*offered[0].map_pose()))
    # the step's risk is the refined belief's
    assert episode.steps[1].risk_after == pytest.approx(risk(offered[0], REGION))


def test_the_risk_of_a_grasp_made_elsewhere_than_the_map():
    sure = initial_belief(GRID, (0.3, -0.1, 0.2), (1e-4, 1e-4, 1e-4))
    at_map = risk(sure, REGION)
    assert risk(sure, REGION, at=sure.map_pose()) == pytest.approx(at_map, abs=1e-12)
    assert at_map < 0.1
    # 2 cm off along x: outside the region's ±1 cm, whatever the belief says
    off = sure.map_pose() + (0.02, 0.0, 0.0)
    assert risk(sure, REGION, at=off) > 0.9
    # turned by 0.1 rad: inside its ±0.15 rad; by 0.3: outside
    assert risk(sure, REGION, at=sure.map_pose() + (0, 0, 0.1)) < 0.1
    assert risk(sure, REGION, at=sure.map_pose() + (0, 0, 0.3)) > 0.9


def test_a_goal_wrt_that_leaves_its_grasp_safe_is_lifted_as_the_grasp():
    sure = initial_belief(GRID, (0.3, -0.1, 0.2), (1e-4, 1e-4, 1e-4))
    runs, grasps, lifts = [], [], []

    def execute(wrt, T):
        runs.append(wrt.name)
        return _no_contact(wrt, T)

    def episode_with(strategy, lift):
        runs.clear(), grasps.clear(), lifts.clear()
        return run_episode(
            strategy,
            sure,
            _ctx(max_actions=3),
            execute,
            lambda w, T: grasps.append(T) or "grasped anew",
            lift=lift,
        )[0]

    episode = episode_with(Always("goal"), lambda: lifts.append(1) or "lifted")
    assert runs == ["goal"] and lifts == [1] and grasps == []
    assert episode.stop == STOP_LIFTED and episode.grasp_result == "lifted"
    assert episode.actions == 1  # that goal WRT was the grasp
    np.testing.assert_allclose(episode.grasp_pose, episode.steps[0].map_pose)
    # GRASP once the risk is under δ is that goal WRT (the paper's step 4)
    episode = episode_with(Always(GRASP), lambda: lifts.append(1) or "lifted")
    assert runs == ["goal"] and lifts == [1] and grasps == [] and episode.actions == 1
    # a strategy that never acts on what it senses grasps as it is
    blind = Always(GRASP)
    blind.closed_loop = False
    episode = episode_with(blind, lambda: lifts.append(1) or "lifted")
    assert runs == [] and lifts == [] and len(grasps) == 1 and episode.actions == 1
    assert episode.grasp_result == "grasped anew" and not episode.lifted
    # without lift the same episode touches until the limit, then grasps anew
    episode = episode_with(Always("goal"), None)
    assert runs == ["goal"] * 3 and len(grasps) == 1 and episode.actions == 4
    # an information WRT is never lifted from
    episode = episode_with(Always("info-0"), lambda: lifts.append(1) or "lifted")
    assert runs == ["info-0"] * 3 and lifts == [] and len(grasps) == 1
    assert episode.stop == STOP_MAX_ACTIONS and episode.actions == 4
