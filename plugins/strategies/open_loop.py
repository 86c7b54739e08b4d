"""``open-loop``: run the goal WRT once at the initial MAP pose (the paper's baseline)."""

from __future__ import annotations

import time

from pydantic import BaseModel, ConfigDict

from manipcli.tactile.decision import GRASP, Decision, DecisionContext, Strategy, terminal


class OpenLoop(Strategy):
    """Grasp at once: no sensing, the goal WRT with lift at the MAP pose of the belief."""

    name = "open-loop"
    closed_loop = False

    class Config(BaseModel):
        model_config = ConfigDict(extra="forbid")

    def choose(self, belief, history: list[str], ctx: DecisionContext) -> Decision:
        t0 = time.perf_counter()
        done = terminal(belief, history, ctx, t0)
        if done is not None:
            return done
        return Decision(GRASP, None, time.perf_counter() - t0, {"reason": "open-loop"})
