"""``rrg-info`` and ``rrg-info-entropy``: depth-d lookahead over every WRT (section 3.4.2).

The search (``manipcli.tactile.lookahead.Lookahead``) alternates action layers (every WRT,
each run at the node's MAP pose) and observation layers (the reduced observation space
of section 4.4.1, ``manipcli.tactile.observation_space``), with the fast approximate
belief update inside; leaves are valued by the risk ρ (``rrg-info``) or the belief's
entropy (``rrg-info-entropy``, the paper's comparison), plus the actions' costs. The
action of least expected value is chosen; the robot's belief is still updated with the
full Eq. 1 after each real observation.
"""

from __future__ import annotations

import time
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from manipcli.tactile.belief import risk
from manipcli.tactile.decision import Decision, DecisionContext, Strategy, json_value, terminal

#: how little the risk may change for a WRT run at an unchanged MAP to count as stale
STALE_RISK = 0.01


class RRGInfo(Strategy):
    """Lookahead over all WRTs; GRASP when ρ < δ or after ``max_actions``."""

    name = "rrg-info"

    class Config(BaseModel):
        model_config = ConfigDict(extra="forbid")
        depth: int = Field(1, ge=1, le=4, description="Lookahead depth d (action layers).")
        leaf: Literal["risk", "entropy"] = Field(
            "risk", description="Value of the leaves: the risk ρ or the belief's entropy."
        )
        keep_mass: float = Field(
            0.5,
            gt=0,
            le=1,
            description="Per node, branch on the likeliest observation "
            "clusters whose summed probability exceeds this (paper: 0.5).",
        )
        max_branches: int = Field(7, ge=1, description="At most this many branches per action.")
        cell_tol: float = Field(
            1e-3, ge=0, lt=1, description="Belief mass dropped per search node, at most."
        )

    def lookahead(self, belief, ctx: DecisionContext):
        """The search engine for this context and belief grid (built once, cached in ctx)."""
        from manipcli.tactile.lookahead import Lookahead
        from manipcli.tactile.observation_space import build

        c = self.config
        g = belief.grid
        key = ("lookahead", g.n, g.step, g.theta_period, c.keep_mass, c.max_branches, c.cell_tol)
        engine = ctx.cache.get(key)
        if engine is None:
            space = ctx.space
            if not space:  # built once, from the first belief seen (the initial one)
                space = ctx.cache.get("space")
                if space is None:
                    observation = getattr(ctx.params, "observation", None)
                    space = ctx.cache["space"] = build(ctx.tables, belief, observation=observation)
            tp = getattr(ctx.params, "transition", None)
            engine = Lookahead(
                g,
                space,
                ctx.goal_region,
                ctx.delta,
                ctx.costs,
                ctx.goal,
                kinds={n: w.kind for n, w in ctx.wrts.items()},
                rotate={n: float(getattr(w, "rotate", 0.0)) for n, w in ctx.wrts.items()},
                reorient_weights=getattr(tp, "reorient_weights", (0.2, 0.6, 0.2)),
                reorient_between=getattr(tp, "reorient_between", 0.5),
                keep_mass=c.keep_mass,
                max_branches=c.max_branches,
                cell_tol=c.cell_tol,
            )
            ctx.cache[key] = engine
        return engine

    def choose(self, belief, history: list[str], ctx: DecisionContext) -> Decision:
        t0 = time.perf_counter()
        done = terminal(belief, history, ctx, t0)
        if done is not None:
            return done
        engine = self.lookahead(belief, ctx)
        engine.nodes = 0
        values = engine.evaluate(belief, self.config.depth, self.config.leaf)
        pose, r = belief.map_pose(), risk(belief, ctx.goal_region)
        stale = self._stale(pose, r, history, ctx)
        # least value; ties: the goal WRT first, then by name (deterministic)
        best = min(values, key=lambda a: (a in stale, values[a], a != ctx.goal, a))
        self._last = (pose, best, r)
        info = {
            "reason": "lookahead",
            "depth": self.config.depth,
            "leaf": self.config.leaf,
            "values": {a: json_value(v) for a, v in sorted(values.items())},
            "nodes": engine.nodes,
            "stale": sorted(stale),
        }
        return Decision(best, float(values[best]), time.perf_counter() - t0, info)

    def _stale(self, pose, r: float, history: list[str], ctx: DecisionContext) -> set[str]:
        """The WRTs not to run again at this MAP: each ran at it last and left the belief
        where it was (the same MAP, the risk within ``STALE_RISK``). The world is
        deterministic, so the same WRT at the same pose would give the same observation
        and change nothing again, while the lookahead, from the same belief, would choose
        it again (an information WRT passing beside a pitcher 11 cm off, seven times).
        The goal WRT is never stale; a MAP that moves clears the set. A deviation from
        the paper (docs/tactile.md). pose, r: the belief's MAP pose and risk now."""
        if not history or getattr(self, "_last", None) is None:
            self._stale_set: set[str] = set()
            self._last = None
            return self._stale_set
        last_pose, action, before = self._last
        if not np.allclose(pose, last_pose, atol=1e-9):  # the MAP moved
            self._stale_set = set()
        elif history[-1] == action and action != ctx.goal and abs(r - before) < STALE_RISK:
            self._stale_set.add(action)
        return self._stale_set


class RRGInfoEntropy(RRGInfo):
    """``rrg-info`` with the belief's entropy at the leaves."""

    name = "rrg-info-entropy"

    class Config(RRGInfo.Config):
        leaf: Literal["risk", "entropy"] = Field(
            "entropy", description="Value of the leaves: the risk ρ or the belief's entropy."
        )
