"""The ``ompl`` planner: OMPL's geometric planners by name (RRTConnect by default).

The whole goal set (the conveyor paper's feasible pregrasps) goes in as one
``ompl.base.GoalStates``; the planner returns a path to whichever it reaches, densified
to ``problem.resolution``. Shortcutting is the caller's (``manipcli.conveyor.planning``),
as in the paper, so every planner is post-processed the same way; set
``simplify = true`` to run OMPL's own ``reduceVertices`` + ``smoothBSpline`` as well.

Randomness. The Python binding of OMPL exposes no hook for the state sampler, so OMPL
draws from its own process-wide generator. Every ``plan`` call re-seeds it from the
``rng`` it is given (``ou.RNG.setSeed`` before the space, samplers and planner are made:
each takes its seed from that generator when it is created), so a plan depends on the
problem and the caller's generator only, not on what the process planned before: the
same trial gives the same plan on any number of workers. (OMPL logs "changing seed now
will not lead to deterministic sampling" on every re-seed after the first; that is true
of RNG instances already made, none of which a new plan uses, so the message is
silenced.) The ``arastar`` planner draws nothing.
"""

from __future__ import annotations

import time
from typing import ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from manipcli.extension_points import Planner, PlanningProblem, PlanResult

#: planners of ``ompl.geometric`` offered by name (all accept a goal set)
ALGORITHMS = (
    "RRTConnect",
    "RRT",
    "RRTstar",
    "InformedRRTstar",
    "BITstar",
    "PRM",
    "PRMstar",
    "KPIECE1",
    "BKPIECE1",
    "LBKPIECE1",
    "FMT",
    "BFMT",
    "AORRTC",
)


def _seed(rng: np.random.Generator) -> None:
    """Re-seed OMPL's seed generator from ``rng`` (see the module docstring)."""
    from ompl import util as ou

    seed = int(rng.integers(1, 2**31 - 1))
    ou.setLogLevel(ou.LogLevel.LOG_NONE)  # the re-seeding warning (module docstring)
    try:
        ou.RNG.setSeed(seed)
    finally:
        ou.setLogLevel(ou.LogLevel.LOG_ERROR)


def _motion_validator_class():
    from ompl import base as ob

    from manipcli.conveyor.planning import segment_valid

    class BatchMotionValidator(ob.MotionValidator):
        """Checks a motion's points in one vectorised call (``is_valid.batch``)."""

        def __init__(self, si, problem: PlanningProblem, n: int) -> None:
            super().__init__(si)
            self.problem = problem
            self.n = n

        def checkMotion(self, s1, s2, *last) -> bool:  # noqa: N802 - OMPL's name
            a = np.array(s1[0 : self.n])
            b = np.array(s2[0 : self.n])
            return segment_valid(a, b, self.problem.is_valid, self.problem.resolution)

    return BatchMotionValidator


def _BatchMotionValidator(si, problem: PlanningProblem, n: int):  # noqa: N802 - a class factory
    global _MV_CLASS
    if _MV_CLASS is None:
        _MV_CLASS = _motion_validator_class()
    return _MV_CLASS(si, problem, n)


_MV_CLASS = None


class OmplConfig(BaseModel):
    """Settings of the OMPL planner (config section ``plugins.planners.ompl``)."""

    model_config = ConfigDict(extra="forbid")

    algorithm: str = Field("RRTConnect", description="OMPL geometric planner by name.")
    range: float = Field(
        0.0, ge=0, description="Longest tree extension (rad); 0 keeps OMPL's default."
    )
    simplify: bool = Field(False, description="Also run OMPL's reduceVertices and smoothBSpline.")


class OmplPlanner(Planner):
    """OMPL geometric planners (``Config.algorithm``) on a real-vector joint space."""

    name: ClassVar[str] = "ompl"
    Config: ClassVar[type[BaseModel]] = OmplConfig

    def __init__(self, config: BaseModel | None = None) -> None:
        super().__init__(config)
        import ompl.geometric  # noqa: F401 - load the library now, not in the first timed plan

        if self.config.algorithm not in ALGORITHMS:
            from manipcli.errors import unknown

            raise unknown("OMPL planner", self.config.algorithm, list(ALGORITHMS))

    def plan(self, problem: PlanningProblem, rng: np.random.Generator) -> PlanResult:
        from ompl import base as ob
        from ompl import geometric as og

        from manipcli.conveyor.planning import densify

        t0 = time.perf_counter()
        _seed(rng)
        start = np.asarray(problem.start, dtype=float)
        n = len(start)
        goals = [(k, np.asarray(g, dtype=float)) for k, g in enumerate(problem.goals)]
        goals = [(k, g) for k, g in goals if problem.is_valid(g)]
        info = {"algorithm": self.config.algorithm, "goals_valid": len(goals)}
        if not goals or not problem.is_valid(start):
            return PlanResult(None, None, time.perf_counter() - t0, info)

        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for i in range(n):
            bounds.setLow(i, float(problem.lower[i]))
            bounds.setHigh(i, float(problem.upper[i]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        is_valid = problem.is_valid
        ss.setStateValidityChecker(lambda s: bool(is_valid(np.array(s[0:n]))))
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(
            min(0.5, problem.resolution / max(space.getMaximumExtent(), 1e-9))
        )
        batch = getattr(is_valid, "batch", None)
        if batch is not None:  # a vectorised checker: one call per motion, not per state
            si.setMotionValidator(_BatchMotionValidator(si, problem, n))
        s0 = space.allocState()
        for i in range(n):
            s0[i] = float(start[i])
        ss.setStartState(s0)
        goal_set = ob.GoalStates(si)
        for _, g in goals:
            gs = space.allocState()
            for i in range(n):
                gs[i] = float(g[i])
            goal_set.addState(gs)
        ss.setGoal(goal_set)
        planner = getattr(og, self.config.algorithm)(si)
        if self.config.range > 0 and hasattr(planner, "setRange"):
            planner.setRange(float(self.config.range))
        ss.setPlanner(planner)
        remaining = max(1e-3, problem.time_limit - (time.perf_counter() - t0))
        ss.solve(remaining)
        if not ss.haveExactSolutionPath():
            return PlanResult(None, None, time.perf_counter() - t0, info)
        path_obj = ss.getSolutionPath()
        if self.config.simplify:
            simplifier = ss.getPathSimplifier()
            simplifier.reduceVertices(path_obj)
            simplifier.smoothBSpline(path_obj)
        path = np.array([path_obj.getState(i)[0:n] for i in range(path_obj.getStateCount())])
        d = [float(np.linalg.norm(path[-1] - g)) for _, g in goals]
        j = int(np.argmin(d))
        path[-1] = goals[j][1]
        path[0] = start
        path = densify(path, problem.resolution)
        return PlanResult(path, goals[j][0], time.perf_counter() - t0, info)
