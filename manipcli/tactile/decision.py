"""Decision procedures of section 3.4: which WRT to run next, or to grasp.

A ``Strategy`` (plugin kind ``strategies``, entry-point group ``manip.strategies``) looks at
the current belief and the history of the episode and returns a ``Decision``: a WRT to run
at the MAP pose, or ``GRASP`` (run the goal WRT at the MAP pose with lift; the episode
ends). The episode loop (``manipcli.tactile.episode``) is::

    while (d := strategy.choose(b, history, ctx)).action != GRASP:
        o = execute(ctx.wrts[d.action] at b's MAP pose)
        b = belief.update(b, ctx.wrts[d.action], o, ctx.tables[d.action], ctx.sdf, ctx.params)
        history.append(d.action)

Every strategy grasps when the risk ρ(b) of the goal WRT at the MAP pose is below δ, or
after ``max_actions`` actions (``terminal``). Built in (``manip_plugins.strategies``):
``open-loop``, ``rrg-goal``, ``rrg-info`` and ``rrg-info-entropy``.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

from pydantic import BaseModel, ConfigDict

if TYPE_CHECKING:  # kept light: manipcli.extension_points re-exports Strategy
    from manipcli.tactile.belief import Belief, BeliefParams

__all__ = ["GRASP", "Decision", "DecisionContext", "Strategy", "terminal"]

#: the decision to run the goal WRT with lift and end the episode
GRASP = "grasp"


@dataclass
class DecisionContext:
    """Everything a strategy may use besides the belief (one per episode, or per run).

    wrts: WRT name -> ``WRT``, exactly one of kind "goal"; tables: WRT name -> its
    ``ObservationTable`` (same grid steps as the belief); sdf: the object's field as
    ``belief.update`` takes it; params: the belief update's parameters; goal_region: the
    goal grasp's ``GoalRegion``; delta: the risk threshold δ (1 - target success);
    max_actions: actions before the goal grasp is run regardless; costs: per-action cost
    (default: each ``WRT.cost``); space: WRT name -> ``ReducedObservations`` (built once
    per run by ``observation_space.build``; needed by rrg-info only). ``cache`` holds what
    strategies build once per context (the lookahead's index maps).
    """

    wrts: dict[str, Any]
    tables: dict[str, Any]
    sdf: Any
    params: BeliefParams | None
    goal_region: Any
    delta: float = 0.1
    max_actions: int = 10
    costs: dict[str, float] = field(default_factory=dict)
    space: dict[str, Any] = field(default_factory=dict)
    cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        goals = [n for n, w in self.wrts.items() if getattr(w, "kind", None) == "goal"]
        if len(goals) != 1:
            raise ValueError(f"the WRT set needs exactly one goal WRT, found {goals}")
        if not 0.0 < self.delta < 1.0:
            raise ValueError(f"delta must be in (0, 1), got {self.delta}")
        for name, w in self.wrts.items():
            self.costs.setdefault(name, float(getattr(w, "cost", 1.0)))

    @property
    def goal(self) -> str:
        """Name of the goal WRT."""
        return next(n for n, w in self.wrts.items() if w.kind == "goal")


@dataclass(frozen=True)
class Decision:
    """What to do next: ``action`` a WRT name or ``GRASP``; ``value`` the expected value
    (risk or entropy plus costs) of the chosen action when evaluated; ``seconds`` the wall
    time of the choice; ``info`` JSON-ready details (reason, per-action values, nodes)."""

    action: str
    value: float | None
    seconds: float
    info: dict[str, Any] = field(default_factory=dict)


class _NoConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Strategy(ABC):
    """A decision procedure: ``choose(belief, history, ctx) -> Decision``.

    ``Config``: a pydantic model of its settings (``plugins.strategies.<name>``). A
    strategy must be deterministic (same belief, history and context, same decision) and
    must not modify its arguments; it must return ``GRASP`` when ``terminal`` says so.
    """

    name: ClassVar[str] = ""
    Config: ClassVar[type[BaseModel]] = _NoConfig
    #: False for a strategy that never acts on what it senses (open-loop): its ``GRASP``
    #: is a goal grasp run and lifted as it is, also when the episode lifts from goal
    #: WRTs (``episode.run_episode``'s ``lift``)
    closed_loop: ClassVar[bool] = True

    def __init__(self, config: BaseModel | None = None) -> None:
        self.config = config if config is not None else self.Config()

    @abstractmethod
    def choose(self, belief: Belief, history: list[str], ctx: DecisionContext) -> Decision:
        """The next action for ``belief`` after the WRTs ``history`` ran this episode."""


def terminal(
    belief: Belief, history: list[str], ctx: DecisionContext, started: float | None = None
) -> Decision | None:
    """``GRASP`` when ρ(b) < δ or ``max_actions`` actions ran; None otherwise.

    started: ``time.perf_counter()`` at the start of the choice (for ``seconds``).
    """
    from manipcli.tactile.belief import risk

    t0 = time.perf_counter() if started is None else started
    r = risk(belief, ctx.goal_region)
    if r < ctx.delta:
        reason = "risk"
    elif len(history) >= ctx.max_actions:
        reason = "max_actions"
    else:
        return None
    info = {"reason": reason, "risk": round(r, 6), "actions": len(history)}
    return Decision(GRASP, None, time.perf_counter() - t0, info)


def json_value(v: float) -> float | None:
    """A float for JSON (None for non-finite values)."""
    return round(float(v), 6) if math.isfinite(v) else None
