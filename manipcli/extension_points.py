"""Every extension point of manip, in one place.

A plugin is a class exposed through one entry point in its distribution's
``pyproject.toml``::

    [project.entry-points."manip.hands"]
    my-hand = "my_package.hand:MyHand"

The entry-point name is the plugin's name, the one users type (``--hand my-hand``).
Built-in plugins (the ``plugins/`` folder, installed as ``manip_plugins``) register in
manip's own pyproject.toml exactly the same way. Each class has:

- ``Config``: a pydantic model (extra keys forbidden) for its section of the shared
  config, ``plugins.<kind>.<name>``; the core validates the section with it and passes
  the instance to the constructor. A plugin with no settings uses ``NoConfig``.
- the methods of its kind's interface below.

Each kind has a conformance check in ``manipcli.testing`` that a third-party author
runs in their own tests (``manipcli.testing.check_hand(MyHand)``), as scikit-learn's
``check_estimator`` does for estimators.

One entry-point group per kind was chosen over pluggy hooks: a plugin kind here is a
class with a small interface, not a hook that many plugins answer together, and entry
points give the CLI the names without importing the plugins (``manip --help`` stays
fast, and an uninstalled or broken plugin fails only when it is used).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict

# the decision procedures' interface lives with the tactile system (light to import)
from manipcli.tactile.decision import Strategy

if TYPE_CHECKING:  # the sim layer imports pybullet; keep it out of import time
    from manipcli.sim.world import World


class NoConfig(BaseModel):
    """Config model of a plugin without settings."""

    model_config = ConfigDict(extra="forbid")


@dataclass(frozen=True)
class ExtensionPoint:
    """One plugin kind: its entry-point group, interface and conformance check."""

    kind: str
    group: str
    interface: type
    check: str
    doc: str


# ======================================================================================
# hands


@dataclass
class HandState:
    """A hand spawned in a ``World``: the pybullet body and what the plugin needs."""

    body: int
    data: dict[str, Any] = field(default_factory=dict)


class Hand(ABC):
    """A floating hand driven kinematically in the simulated world.

    Frames: the hand frame ``hand`` is where grasp poses in ``grasps/`` point to
    (``T_obj_hand``). Its +z axis is the approach direction and the fingers close
    along ±y, so a pregrasp is the grasp moved back along its own -z.
    """

    name: ClassVar[str] = ""
    Config: ClassVar[type[BaseModel]] = NoConfig
    #: names of the finger joints, in the order of ``encoders``
    finger_joints: ClassVar[tuple[str, ...]] = ()
    #: the largest gap between the fingers when open (m), used by grasp sampling
    max_opening: ClassVar[float] = 0.08
    #: finger depth: distance along +z from the hand frame to the fingertip centre (m)
    finger_depth: ClassVar[float] = 0.05

    def __init__(self, config: BaseModel | None = None) -> None:
        self.config = config if config is not None else self.Config()

    @abstractmethod
    def spawn(self, world: World, T_world_hand: np.ndarray) -> HandState:
        """Load the hand into ``world`` at ``T_world_hand``, open, held kinematically."""

    @abstractmethod
    def move_to(self, world: World, state: HandState, T_world_hand: np.ndarray) -> None:
        """Set the hand's target pose; the world's steps move it there (kinematic drive)."""

    @abstractmethod
    def open(
        self, world: World, state: HandState, preshape: dict[str, float] | None = None
    ) -> None:
        """Command the fingers open (or to a preshape: joint name → position)."""

    @abstractmethod
    def close(self, world: World, state: HandState) -> None:
        """Command the fingers to close with the hand's grasp force (returns at once)."""

    @abstractmethod
    def encoders(self, world: World, state: HandState) -> np.ndarray:
        """(len(finger_joints),) float: finger joint positions as the encoders read them."""

    def with_noise(
        self, q: np.ndarray, sigma: float, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """``q`` as an encoder reads it: plus N(0, sigma²) noise drawn from ``rng``, else
        from the hand's own ``rng`` attribute (``q`` itself when ``sigma`` is 0)."""
        if sigma <= 0:
            return q
        gen = rng if rng is not None else getattr(self, "rng", None)
        if gen is None:
            raise ValueError(f"{self.name}: encoder noise > 0 needs an rng")
        return q + gen.normal(0.0, sigma, size=np.shape(q))

    def pose(self, world: World, state: HandState) -> np.ndarray:
        """(4, 4) pose of the hand frame in the world (proprioception)."""
        return world.body_pose(state.body)

    def describe(self) -> dict[str, Any]:
        """Facts that a run file records about the hand."""
        return {
            "name": self.name,
            "finger_joints": list(self.finger_joints),
            "max_opening": self.max_opening,
            "finger_depth": self.finger_depth,
        }


# ======================================================================================
# objects


class ObjectSource(ABC):
    """A library of object models (folders made by ``manip model-object``)."""

    name: ClassVar[str] = ""
    Config: ClassVar[type[BaseModel]] = NoConfig

    def __init__(self, config: BaseModel | None = None) -> None:
        self.config = config if config is not None else self.Config()

    @abstractmethod
    def object_dirs(self) -> list[Path]:
        """Folders holding one subfolder per object (``<dir>/<name>/model.toml``)."""

    def grasp_dirs(self) -> list[Path]:
        """Folders holding grasp databases ``<name>.toml`` for this source's objects."""
        return []


# ======================================================================================
# planners


@dataclass
class PlanningProblem:
    """A path query in a box-bounded configuration space.

    ``start``: (n,) float; ``goals``: list of (n,) float, any one of which will do
    (the conveyor paper sends the whole feasible pregrasp set); ``lower``/``upper``:
    (n,) float bounds; ``is_valid(q) -> bool`` the collision/constraint check.
    """

    start: np.ndarray
    goals: list[np.ndarray]
    lower: np.ndarray
    upper: np.ndarray
    is_valid: Callable[[np.ndarray], bool]
    time_limit: float = 1.0
    resolution: float = 0.01


@dataclass
class PlanResult:
    """The planner's answer: a (m, n) path from start to one goal, or None."""

    path: np.ndarray | None
    goal_index: int | None
    seconds: float
    info: dict[str, Any] = field(default_factory=dict)


class Planner(ABC):
    """A motion planner for ``PlanningProblem``s."""

    name: ClassVar[str] = ""
    Config: ClassVar[type[BaseModel]] = NoConfig

    def __init__(self, config: BaseModel | None = None) -> None:
        self.config = config if config is not None else self.Config()

    @abstractmethod
    def plan(self, problem: PlanningProblem, rng: np.random.Generator) -> PlanResult:
        """Plan within ``problem.time_limit`` seconds; every random draw from ``rng``."""


# ======================================================================================
# tasks


class Task(ABC):
    """A post-grasp task: a scene, an action parameterised by p, and a success test.

    ``p`` is the in-hand state the action is tuned for (the post-grasp paper's
    state-parameterised action a_p); physics in the world judges success.
    """

    name: ClassVar[str] = ""
    Config: ClassVar[type[BaseModel]] = NoConfig
    #: names of the components of p, e.g. ("r", "theta")
    parameters: ClassVar[tuple[str, ...]] = ()

    def __init__(self, config: BaseModel | None = None) -> None:
        self.config = config if config is not None else self.Config()

    @abstractmethod
    def build_scene(self, world: World, rng: np.random.Generator) -> dict[str, Any]:
        """Add the task's fixtures (platform, hole…) to ``world``; return handles."""

    @abstractmethod
    def execute(
        self, world: World, hand: Hand, hand_state: HandState, scene: dict[str, Any], p: np.ndarray
    ) -> None:
        """Run the action a_p with the object held in the hand."""

    @abstractmethod
    def succeeded(self, world: World, scene: dict[str, Any]) -> bool:
        """Judge the outcome from the world's state (ground truth is allowed here)."""


# ======================================================================================
# executors


class Executor(ABC):
    """Runs independent trials: ``fn(item)`` for each item, results as they finish.

    ``fn`` must be a picklable top-level function and ``item`` picklable data. The
    executor must not affect results: randomness comes from each item (its seed and
    index), never from the worker it ran on.
    """

    name: ClassVar[str] = ""
    Config: ClassVar[type[BaseModel]] = NoConfig

    def __init__(
        self,
        config: BaseModel | None = None,
        workers: int | None = None,
        scheduler: str | None = None,
    ) -> None:
        self.config = config if config is not None else self.Config()
        self.workers = workers
        self.scheduler = scheduler

    @abstractmethod
    def map_unordered(
        self, fn: Callable[[Any], Any], items: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        """Yield ``(position of the item, fn(item))`` as each finishes, in any order.

        A failing item is raised as ``manipcli.executors.run.TrialError(position, exc)``.
        """

    def close(self) -> None:  # noqa: B027 - optional hook: executors without workers skip it
        """Release workers (also called when the caller is interrupted)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


EXTENSION_POINTS: dict[str, ExtensionPoint] = {
    point.kind: point
    for point in [
        ExtensionPoint(
            "hands",
            "manip.hands",
            Hand,
            "manipcli.testing:check_hand",
            "A hand: URDF, finger drive and sensors, spawned in a World.",
        ),
        ExtensionPoint(
            "objects",
            "manip.objects",
            ObjectSource,
            "manipcli.testing:check_object_source",
            "A library of object models that names resolve against.",
        ),
        ExtensionPoint(
            "planners",
            "manip.planners",
            Planner,
            "manipcli.testing:check_planner",
            "A motion planner answering PlanningProblems.",
        ),
        ExtensionPoint(
            "tasks",
            "manip.tasks",
            Task,
            "manipcli.testing:check_task",
            "A post-grasp task: scene, parameterised action, success test.",
        ),
        ExtensionPoint(
            "executors",
            "manip.executors",
            Executor,
            "manipcli.testing:check_executor",
            "Runs independent trials, locally or on a cluster.",
        ),
        ExtensionPoint(
            "strategies",
            "manip.strategies",
            Strategy,
            "manipcli.testing:check_strategy",
            "A tactile decision procedure: the next WRT to run, or grasp.",
        ),
    ]
}
