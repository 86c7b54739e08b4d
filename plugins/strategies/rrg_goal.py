"""``rrg-goal``: repeat the goal WRT at the current MAP pose until ρ < δ (section 3.4.1)."""

from __future__ import annotations

import time

from pydantic import BaseModel, ConfigDict

from manipcli.tactile.decision import Decision, DecisionContext, Strategy, terminal


class RRGGoal(Strategy):
    """The single-WRT procedure: the goal WRT, as a sensing action, until the risk of
    grasping at the MAP pose is below δ (or ``max_actions`` ran); then grasp and lift."""

    name = "rrg-goal"

    class Config(BaseModel):
        model_config = ConfigDict(extra="forbid")

    def choose(self, belief, history: list[str], ctx: DecisionContext) -> Decision:
        t0 = time.perf_counter()
        done = terminal(belief, history, ctx, t0)
        if done is not None:
            return done
        return Decision(ctx.goal, None, time.perf_counter() - t0, {"reason": "goal"})
