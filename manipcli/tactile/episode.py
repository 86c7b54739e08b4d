"""One tactile grasping episode: choose, touch, update, until the goal grasp is safe.

The loop of the tactile paper's section 3.4, independent of the simulator:

1. the strategy chooses, from the current belief b, a WRT to run at the MAP pose or
   ``GRASP``;
2. a chosen WRT is executed for the MAP pose (``execute``: in manip, guarded moves in
   pybullet) and its observation o updates the belief, b ← SE(b, a, o) (Eq. 1);
3. ``GRASP`` runs the goal WRT at the MAP pose with its lift (``grasp``), which ends the
   episode; the caller judges the outcome.

With ``lift``, the tactile paper's step 4 ("terminate when ρ(b) < δ after having grasped
the object using π*, and pick it up"): a goal WRT whose own observation leaves the risk
of the grasp it made under δ is lifted as it is (``lift``), the episode's last action; one
that does not (the belief moved) leaves the episode going. ``GRASP`` chosen once ρ < δ
(after another WRT, or after a goal WRT that moved the MAP) runs the goal WRT so, a touch
like any other until it leaves itself safe. A ``GRASP`` chosen while ρ ≥ δ, by a
strategy that is not ``closed_loop`` (open-loop) or after ``max_actions`` is a goal grasp
run anew at the MAP and lifted whatever it feels.

Two rules sit outside the strategies, because they are facts of the robot, not choices:
a goal grasp out of the hand's reach at the MAP pose is never executed (the
reorientation WRT runs instead, when there is one: the paper's reason for having it),
and after ``max_actions`` WRTs the goal grasp is executed whatever the risk.

Only the observation enters the belief: ``execute`` must return what the sensors and
proprioception give (``manipcli.sim.tactile.execute_wrt``), never the object's pose.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manipcli.tactile.belief import Belief, risk, update
from manipcli.tactile.decision import GRASP, DecisionContext, Strategy
from manipcli.tactile.observation import Observation
from manipcli.tactile.wrt import WRT
from manipcli.transforms import T_planar

#: why an episode stopped touching (besides the strategy choosing GRASP)
STOP_MAX_ACTIONS = "max actions"
STOP_BELIEF_LOST = "belief lost"
STOP_LIFTED = "lifted from the goal WRT"


@dataclass
class Step:
    """One executed WRT: what was chosen, for which pose, what was felt, what it did."""

    index: int
    action: str
    kind: str
    forced: bool  # run by a rule (unreachable goal), not chosen by the strategy
    selection_ms: float
    value: float | None
    map_pose: np.ndarray  # (3,) the world pose (x, y, θ) the WRT was run for
    observation: Observation
    risk_after: float
    entropy_after: float
    update_ms: float

    def to_dict(self) -> dict[str, Any]:
        o = self.observation
        return {
            "index": self.index,
            "action": self.action,
            "kind": self.kind,
            "forced": self.forced,
            "selection_ms": round(self.selection_ms, 3),
            "value": None if self.value is None else float(self.value),
            "map_pose": [float(v) for v in self.map_pose],
            "risk_after": float(self.risk_after),
            "entropy_after": float(self.entropy_after),
            "update_ms": round(self.update_ms, 3),
            "observation": {
                "stop_u": float(o.stop_u),
                "arm_contact": bool(o.arm_contact),
                "touched": sorted(o.touched()),
                "T_world_hand": np.asarray(o.T_world_hand).round(6).tolist(),
                "joints": [round(float(v), 6) for v in o.joints],
                "contacts": [c.to_dict() for c in o.contacts],
            },
        }


@dataclass
class Episode:
    """What one episode did; ``grasp_pose`` is the MAP pose the final grasp was run for."""

    steps: list[Step] = field(default_factory=list)
    selections_ms: list[float] = field(default_factory=list)
    stop: str = ""  # "risk below δ" | "chosen" | STOP_MAX_ACTIONS | STOP_BELIEF_LOST
    initial_risk: float = 1.0
    final_risk: float = 1.0
    grasp_pose: np.ndarray | None = None
    grasp_result: Any = None
    infeasible_goal_skips: int = 0
    refined_after: int | None = None  # the step after which the belief moved to a finer grid
    lifted: bool = False  # the last goal WRT was the grasp (``run_episode``'s ``lift``)

    @property
    def actions(self) -> int:
        """Number of WRTs executed, the final grasp included."""
        extra = 1 if self.grasp_pose is not None and not self.lifted else 0
        return len(self.steps) + extra


def grid_observation_params(grid: Any, radius: float, base: Any) -> Any:
    """``base`` (``ObservationParams``) with its σ widened by the grid's cell size.

    A cell stands for every pose within it, but the table holds the nominal observation
    at its centre: a contact on an object truly elsewhere in the cell is off by up to half
    a cell (and, turned, by the radius times half the θ step). Treating that offset as
    uniform noise adds δ² = (sx² + sy²)/12 + (r·sθ)²/12 to every distance variance, so a
    coarse grid does not turn one observation into certainty about the wrong cell (the
    tactile paper's note on its 1 cm grid, section 5.1). Negligible on fine grids (2 mm
    cells: δ < 1 mm).
    """
    import dataclasses
    import math

    sx, sy, st = (float(v) for v in grid.step)
    d2 = (sx * sx + sy * sy) / 12.0 + (radius * st) ** 2 / 12.0
    return dataclasses.replace(
        base,
        sigma_depth=math.sqrt(base.sigma_depth**2 + d2),
        sigma_position={k: math.sqrt(v * v + d2) for k, v in base.sigma_position.items()},
    )


def _timed_choice(strategy: Strategy, belief: Belief, history: list[str], ctx: DecisionContext):
    t = time.perf_counter()
    decision = strategy.choose(belief, history, ctx)
    return decision, (time.perf_counter() - t) * 1e3


def run_episode(
    strategy: Strategy,
    belief: Belief,
    ctx: DecisionContext,
    execute: Callable[[WRT, np.ndarray], Observation],
    grasp: Callable[[WRT, np.ndarray], Any],
    *,
    reachable: Callable[[WRT, np.ndarray], bool] | None = None,
    on_belief: Callable[[int, Belief], None] | None = None,
    refine: Callable[[Belief], tuple[Belief, DecisionContext] | None] | None = None,
    lift: Callable[[], Any] | None = None,
) -> tuple[Episode, Belief]:
    """Run one episode from ``belief``; (what happened, the final belief).

    ``execute(wrt, T_world_obj_est)`` runs a WRT for an estimated pose (4, 4) and returns
    its ``Observation``; ``grasp(wrt, T_world_obj_est)`` runs the goal WRT with its lift
    and returns whatever the caller judges (kept in ``Episode.grasp_result``).
    ``reachable(wrt, T_world_obj_est)``: whether the hand can run the WRT there (default:
    always). ``on_belief(step, belief)`` sees the initial belief (step 0) and the belief
    after every step. ``refine(belief)``, asked after every update until it answers,
    returns a finer belief and the context of its grid (tables on its steps) or None:
    the episode then goes on with both (the paper's suggested adaptive grid, section 5.1;
    ``manipcli.sim.tactile_trial`` moves a concentrated belief onto the low-uncertainty
    grid). ``lift()``: after a goal WRT, when the risk of the grasp it made (``risk`` at
    the pose it ran for, under the belief its observation updated) is below δ, lift the
    object from that grasp and return what ``grasp`` would (the episode ends, that WRT
    its grasp; the tactile paper's step 4), and ``GRASP`` runs the goal WRT so while
    ρ < δ (the module docstring). None: the episode grasps anew at the MAP once the
    strategy says ``GRASP``, whatever ran last.
    """
    episode = Episode()
    history: list[str] = []
    goal = ctx.wrts[ctx.goal]
    reorient = next((w for w in ctx.wrts.values() if w.kind == "reorient"), None)
    episode.initial_risk = risk(belief, ctx.goal_region)
    if on_belief is not None:
        on_belief(0, belief)
    while True:
        pose = belief.map_pose()
        T_est = T_planar(*pose)
        if len(history) >= ctx.max_actions:
            episode.stop = STOP_MAX_ACTIONS
            break
        decision, ms = _timed_choice(strategy, belief, history, ctx)
        episode.selections_ms.append(ms)
        action, forced = decision.action, False
        unreachable = reachable is not None and not reachable(goal, T_est)
        # with no reorientation WRT nothing can bring the goal in reach: try it anyway
        if action in (GRASP, ctx.goal) and unreachable and reorient is not None:
            action, forced = reorient.name, True
            episode.infeasible_goal_skips += 1
        if action == GRASP:
            safe = risk(belief, ctx.goal_region) < ctx.delta
            if not (lift is not None and safe and strategy.closed_loop):
                episode.stop = "risk below δ" if safe else "chosen"
                break
            action = ctx.goal  # the grasp is a goal WRT, lifted if it leaves itself safe
        wrt = ctx.wrts[action]
        observation = execute(wrt, T_est)
        t = time.perf_counter()
        try:
            belief = update(belief, wrt, observation, ctx.tables[action], ctx.sdf, ctx.params)
        except ValueError:
            # The observation is impossible under the belief (the object left the grid or
            # fell over): the model cannot follow; grasp where it last believed.
            history.append(action)
            episode.stop = STOP_BELIEF_LOST
            episode.steps.append(
                Step(
                    len(history),
                    action,
                    wrt.kind,
                    forced,
                    ms,
                    decision.value,
                    pose,
                    observation,
                    1.0,
                    float("nan"),
                    (time.perf_counter() - t) * 1e3,
                )
            )
            break
        update_ms = (time.perf_counter() - t) * 1e3
        history.append(action)
        step = Step(
            index=len(history),
            action=action,
            kind=wrt.kind,
            forced=forced,
            selection_ms=ms,
            value=decision.value,
            map_pose=pose,
            observation=observation,
            risk_after=risk(belief, ctx.goal_region),
            entropy_after=belief.entropy(),
            update_ms=update_ms,
        )
        if refine is not None and episode.refined_after is None:
            finer = refine(belief)
            if finer is not None:
                belief, ctx = finer
                episode.refined_after = step.index
                step.risk_after = risk(belief, ctx.goal_region)
                step.entropy_after = belief.entropy()
        episode.steps.append(step)
        if on_belief is not None:
            on_belief(step.index, belief)
        if lift is not None and wrt.kind == "goal":
            made = risk(belief, ctx.goal_region, at=pose)
            if made < ctx.delta:
                episode.stop, episode.lifted = STOP_LIFTED, True
                episode.final_risk, episode.grasp_pose = made, pose
                episode.grasp_result = lift()
                return episode, belief
    episode.final_risk = risk(belief, ctx.goal_region)
    episode.grasp_pose = belief.map_pose()
    episode.grasp_result = grasp(goal, T_planar(*episode.grasp_pose))
    return episode, belief
