"""Conformance checks for executor, object-source, planner and task plugins.

A plugin author calls the check for their kind in their own tests, as scikit-learn's
``check_estimator`` is used for estimators::

    from manipcli.testing_plugins import check_planner
    from my_package.planner import MyPlanner

    def test_conformance():
        check_planner(MyPlanner)

Each check raises ``AssertionError`` with a message naming what is wrong and returns
None when the plugin conforms. The checks run without a simulator: tasks can only be
checked for their declarations; planners solve a small 2-D problem; executors run a
seeded trial function and must return exactly what running it directly returns.

The trial functions are top-level here so that every executor can pickle them.
"""

from __future__ import annotations

import inspect
import itertools
import re
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

from manipcli.executors.run import TrialError
from manipcli.executors.trials import Trial
from manipcli.extension_points import (
    Executor,
    ObjectSource,
    Planner,
    PlanningProblem,
    PlanResult,
    Task,
)

NAME_PATTERN = re.compile(r"[a-z0-9][a-z0-9._-]*")
CHECK_SEED = 20240917


# ======================================================================================
# trial functions (picklable: top level)


def conformance_trial(trial: Trial) -> dict:
    """A seeded trial: draws from ``trial.rng()`` only, and sleeps a few milliseconds
    (also drawn from it) so that trials finish out of order on several workers.

    ``payload`` ``{"fail": True}`` makes the trial raise ``ValueError``.
    """
    payload = trial.payload if isinstance(trial.payload, dict) else {}
    if payload.get("fail"):
        raise ValueError(f"trial {trial.index} was asked to fail")
    rng = trial.rng()
    time.sleep(float(rng.uniform(0.0, 0.01)))
    draws = rng.normal(size=4)
    return {
        "index": trial.index,
        "seed": trial.seed,
        "payload": trial.payload,
        "draws": draws.tolist(),
        "choice": int(rng.integers(0, 1_000_000)),
    }


def sleep_trial(trial: Trial) -> dict:
    """Sleep ``trial.payload`` seconds and return the worker's process id.

    Not deterministic (the pid): for tests of interruption and worker clean-up only.
    """
    import os

    time.sleep(float(trial.payload or 0.0))
    return {"index": trial.index, "pid": os.getpid()}


def crash_trial(trial: Trial) -> dict:
    """Kill the process running it when ``trial.payload`` is true (``os._exit``), else
    return at once: for tests of how an executor reports a dead worker. Never run it
    in the caller's own process."""
    import os

    if trial.payload:
        os._exit(3)
    return {"index": trial.index}


# ======================================================================================
# shared class checks


def _fail(cls: type, message: str) -> AssertionError:
    return AssertionError(f"{getattr(cls, '__qualname__', cls)}: {message}")


def _positional_parameters(function: Any) -> list[inspect.Parameter]:
    kinds = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    return [p for p in inspect.signature(function).parameters.values() if p.kind in kinds]


def _check_class(cls: Any, interface: type) -> None:
    """What every plugin class must satisfy: interface, name, Config, signatures."""
    if not (isinstance(cls, type) and issubclass(cls, interface)):
        raise AssertionError(
            f"{cls!r} is not a subclass of manipcli.extension_points.{interface.__name__}"
        )
    missing = sorted(getattr(cls, "__abstractmethods__", ()))
    if missing:
        raise _fail(cls, f"abstract method(s) not implemented: {', '.join(missing)}")

    name = getattr(cls, "name", "")
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise _fail(
            cls,
            f"name {name!r} must be the name users type (the entry-point name): "
            "lowercase letters, digits, '.', '_' or '-'",
        )

    config_cls = getattr(cls, "Config", None)
    if not (isinstance(config_cls, type) and issubclass(config_cls, BaseModel)):
        raise _fail(cls, f"Config must be a pydantic BaseModel subclass, not {config_cls!r}")
    try:
        config_cls()
    except ValidationError as exc:
        raise _fail(cls, f"Config() must work with defaults alone, but: {exc}") from None
    try:
        config_cls.model_validate({"not_a_setting_of_this_plugin": 1})
    except ValidationError:
        pass
    else:
        raise _fail(
            cls, "Config must reject unknown keys (model_config = ConfigDict(extra='forbid'))"
        )

    for method in sorted(getattr(interface, "__abstractmethods__", ())):
        wanted = _positional_parameters(getattr(interface, method))
        try:
            inspect.signature(getattr(cls, method)).bind(*([None] * len(wanted)))
        except TypeError:
            names = ", ".join(p.name for p in wanted[1:])
            raise _fail(
                cls, f"{method}() must accept ({names}) like {interface.__name__}.{method}"
            ) from None


def _construct(cls: type, **kwargs: Any) -> Any:
    config = cls.Config()
    try:
        instance = cls(config, **kwargs)
    except Exception as exc:
        raise _fail(
            cls, f"{cls.__name__}(Config(), ...) raised {type(exc).__name__}: {exc}"
        ) from exc
    if not isinstance(getattr(instance, "config", None), cls.Config):
        raise _fail(cls, "the constructor must keep its config as .config (call super().__init__)")
    return instance


# ======================================================================================
# executors


class _PullLimit(Exception):
    """Raised by the check's lazy iterable when an executor consumes it eagerly."""


def _lazy_trials(seed: int, limit: int) -> Iterator[Trial]:
    """Trials 0, 1, ... that raise ``_PullLimit`` when asked for item ``limit``."""
    for index in itertools.count():
        if index >= limit:
            raise _PullLimit
        yield Trial(index=index, seed=seed)


def _collect(executor: Executor, trials: list[Trial], what: str) -> list[dict]:
    """Ordered results of ``trials``; positions must cover every item exactly once."""
    cls = type(executor)
    seen: dict[int, Any] = {}
    for pair in executor.map_unordered(conformance_trial, iter(trials)):
        if not (isinstance(pair, tuple) and len(pair) == 2):
            raise _fail(
                cls, f"map_unordered must yield (position, result) pairs, got {pair!r} ({what})"
            )
        position, result = pair
        if not isinstance(position, (int, np.integer)) or not 0 <= position < len(trials):
            raise _fail(cls, f"position {position!r} is not in 0..{len(trials) - 1} ({what})")
        if int(position) in seen:
            raise _fail(cls, f"position {position} was yielded twice ({what})")
        seen[int(position)] = result
    if len(seen) != len(trials):
        missing = sorted(set(range(len(trials))) - set(seen))
        raise _fail(cls, f"no result for position(s) {missing[:10]} ({what})")
    return [seen[i] for i in range(len(trials))]


def check_executor(
    executor_cls: type[Executor], *, n_trials: int = 20, seed: int = CHECK_SEED, **kwargs: Any
) -> None:
    """Check an executor plugin class (``kwargs`` go to its constructor, e.g. scheduler).

    With 1 and 2 workers, it runs ``conformance_trial`` over ``n_trials`` trials given
    as a lazy iterator and requires: every position exactly once; results, put in
    order, equal to calling the function directly (so identical whatever the worker
    count); the instance reusable for a second run; an empty iterable giving nothing;
    a failing trial raising ``TrialError`` with its position, the instance usable
    afterwards; items taken lazily (a million-trial run must not be submitted at
    once) and an abandoned iteration not hanging; ``close()`` safe to call twice,
    also before any use.
    """
    _check_class(executor_cls, Executor)
    trials = [Trial(index=i, seed=seed, payload={"k": i % 3}) for i in range(n_trials)]
    expected = [conformance_trial(t) for t in trials]

    unused = _construct(executor_cls, workers=1, **kwargs)
    _close_twice(unused, "before any use")

    by_workers: dict[int, list[dict]] = {}
    for workers in (1, 2):
        executor = _construct(executor_cls, workers=workers, **kwargs)
        try:
            what = f"workers={workers}"
            got = _collect(executor, trials, what)
            if got != expected:
                bad = next(i for i, (a, b) in enumerate(zip(got, expected, strict=True)) if a != b)
                raise _fail(
                    executor_cls,
                    f"result at position {bad} differs from calling the function directly "
                    f"({what}): {got[bad]!r} != {expected[bad]!r}",
                )
            by_workers[workers] = got

            again = _collect(executor, trials[:5], f"second run, {what}")
            if again != expected[:5]:
                raise _fail(
                    executor_cls, f"a second map_unordered on the same instance differs ({what})"
                )

            if list(executor.map_unordered(conformance_trial, iter(()))) != []:
                raise _fail(executor_cls, f"an empty iterable must yield nothing ({what})")

            _check_lazy(executor, seed, what)
            _check_failure(executor, seed, what)

            after = _collect(executor, trials[:3], f"run after a failure, {what}")
            if after != expected[:3]:
                raise _fail(executor_cls, f"results after a failed run differ ({what})")
        finally:
            _close_twice(executor, f"after use, workers={workers}")

    if by_workers[1] != by_workers[2]:
        raise _fail(executor_cls, "results with 1 and 2 workers differ")


def _close_twice(executor: Executor, what: str) -> None:
    for attempt in ("first", "second"):
        try:
            executor.close()
        except Exception as exc:
            raise _fail(
                type(executor), f"the {attempt} close() raised {type(exc).__name__}: {exc} ({what})"
            ) from exc


def _check_lazy(executor: Executor, seed: int, what: str) -> None:
    """Take 3 results from an endless-looking iterable, then abandon the iteration."""
    cls = type(executor)
    limit = 1000
    stream: Any = None
    try:
        stream = executor.map_unordered(conformance_trial, _lazy_trials(seed, limit))
        for taken, _ in enumerate(stream, start=1):
            if taken == 3:
                break
    except _PullLimit:
        raise _fail(
            cls,
            f"map_unordered consumed {limit} items to produce 3 results: it must submit lazily, "
            f"with a bounded number in flight ({what})",
        ) from None
    finally:
        close = getattr(stream, "close", None)
        if close is not None:
            close()


def _check_failure(executor: Executor, seed: int, what: str) -> None:
    cls = type(executor)
    items = [Trial(index=i, seed=seed, payload={"fail": i == 3}) for i in range(6)]
    try:
        for _ in executor.map_unordered(conformance_trial, iter(items)):
            pass
    except TrialError as exc:
        if exc.position != 3:
            raise _fail(
                cls, f"the failing item is at position 3, TrialError says {exc.position} ({what})"
            ) from exc
        if "asked to fail" not in str(exc):
            raise _fail(
                cls, f"TrialError must carry the trial's own message, got {exc} ({what})"
            ) from exc
        return
    except Exception as exc:
        raise _fail(
            cls,
            "a failing trial must raise manipcli.executors.run.TrialError(position, exception), "
            f"not {type(exc).__name__}: {exc} ({what})",
        ) from exc
    raise _fail(cls, f"a trial that raised was not reported ({what})")


# ======================================================================================
# object sources


def check_object_source(source_cls: type[ObjectSource]) -> None:
    """Check an object source: class declarations, folders that exist, readable models.

    Every folder from ``object_dirs()`` and ``grasp_dirs()`` must exist; every
    ``<dir>/<name>/model.toml`` and ``<grasp dir>/<name>.toml`` must be TOML with an
    integer ``schema_version``.
    """
    _check_class(source_cls, ObjectSource)
    source = _construct(source_cls)
    for method in ("object_dirs", "grasp_dirs"):
        dirs = getattr(source, method)()
        if not isinstance(dirs, list) or not all(isinstance(d, Path) for d in dirs):
            raise _fail(source_cls, f"{method}() must return a list of pathlib.Path, got {dirs!r}")
        for folder in dirs:
            if not folder.is_dir():
                raise _fail(source_cls, f"{method}() lists {folder}, which is not a folder")
            files = (
                sorted(folder.glob("*/model.toml"))
                if method == "object_dirs"
                else sorted(folder.glob("*.toml"))
            )
            for file in files:
                _check_versioned_toml(source_cls, file)


def _check_versioned_toml(cls: type, file: Path) -> None:
    try:
        data = tomllib.loads(file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise _fail(cls, f"{file} is not readable TOML: {exc}") from None
    version = data.get("schema_version")
    if not isinstance(version, int) or isinstance(version, bool):
        raise _fail(cls, f"{file} has no integer schema_version")


# ======================================================================================
# planners


def detour_problem(time_limit: float = 2.0) -> PlanningProblem:
    """The check's 2-D problem: unit square, a wall in the middle, go around it.

    Start (0.1, 0.5); goal 0 (0.5, 0.5) lies inside the wall (never reachable), goal 1
    (0.9, 0.5) is reachable through the gaps above and below the wall
    (x in [0.4, 0.6], y in [0.2, 0.8]).
    """
    lower = np.zeros(2)
    upper = np.ones(2)

    def is_valid(q: np.ndarray) -> bool:
        q = np.asarray(q, dtype=float)
        if q.shape != (2,) or not np.all(np.isfinite(q)):
            return False
        if np.any(q < lower) or np.any(q > upper):
            return False
        in_wall = 0.4 <= q[0] <= 0.6 and 0.2 <= q[1] <= 0.8
        return not in_wall

    return PlanningProblem(
        start=np.array([0.1, 0.5]),
        goals=[np.array([0.5, 0.5]), np.array([0.9, 0.5])],
        lower=lower,
        upper=upper,
        is_valid=is_valid,
        time_limit=time_limit,
        resolution=0.01,
    )


def check_planner(planner_cls: type[Planner], *, seed: int = CHECK_SEED) -> None:
    """Check a planner on ``detour_problem``, and on the same problem with no reachable goal.

    The path must be a finite (m, 2) array starting at the start, ending at
    ``goals[goal_index]`` (within ``resolution``), every waypoint valid and inside the
    bounds, consecutive waypoints at most 5 × ``resolution`` apart (so validity of the
    waypoints means validity of the motion). With only the unreachable goal, the
    planner must answer ``path=None`` rather than raise or return an invalid path.
    """
    _check_class(planner_cls, Planner)
    planner = _construct(planner_cls)
    problem = detour_problem()
    result = _plan(planner, problem, seed)
    if result.path is None:
        raise _fail(
            planner_cls, f"found no path for the detour problem within {problem.time_limit} s"
        )
    path = np.asarray(result.path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2:
        raise _fail(planner_cls, f"path must be a (m, 2) array with m >= 2, got shape {path.shape}")
    if not np.all(np.isfinite(path)):
        raise _fail(planner_cls, "path holds NaN or infinite values")
    if not np.allclose(path[0], problem.start, atol=1e-9):
        raise _fail(planner_cls, f"path starts at {path[0]}, not at the start {problem.start}")
    index = result.goal_index
    if not isinstance(index, (int, np.integer)) or not 0 <= index < len(problem.goals):
        raise _fail(planner_cls, f"goal_index {index!r} is not an index into problem.goals")
    goal = problem.goals[int(index)]
    if np.linalg.norm(path[-1] - goal) > problem.resolution:
        raise _fail(planner_cls, f"path ends at {path[-1]}, not at goal {index} {goal}")
    if np.any(path < problem.lower - 1e-12) or np.any(path > problem.upper + 1e-12):
        raise _fail(planner_cls, "path leaves the bounds [lower, upper]")
    invalid = [i for i, q in enumerate(path) if not problem.is_valid(q)]
    if invalid:
        raise _fail(
            planner_cls, f"waypoint {invalid[0]} {path[invalid[0]]} is invalid (in collision)"
        )
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    if np.any(steps > 5 * problem.resolution):
        worst = int(np.argmax(steps))
        raise _fail(
            planner_cls,
            f"waypoints {worst} and {worst + 1} are {steps[worst]:.3f} apart, more than "
            f"5 × resolution ({5 * problem.resolution:.3f}): interpolate the path",
        )

    unreachable = detour_problem(time_limit=0.2)
    unreachable.goals = unreachable.goals[:1]
    result = _plan(planner, unreachable, seed)
    if result.path is not None:
        raise _fail(planner_cls, "returned a path although the only goal is in collision")


def _plan(planner: Planner, problem: PlanningProblem, seed: int) -> PlanResult:
    cls = type(planner)
    try:
        result = planner.plan(problem, np.random.default_rng(seed))
    except Exception as exc:
        raise _fail(cls, f"plan() raised {type(exc).__name__}: {exc}") from exc
    if not isinstance(result, PlanResult):
        raise _fail(cls, f"plan() must return a PlanResult, got {type(result).__name__}")
    if not (
        isinstance(result.seconds, (int, float))
        and np.isfinite(result.seconds)
        and result.seconds >= 0
    ):
        raise _fail(cls, f"PlanResult.seconds must be a finite time >= 0, got {result.seconds!r}")
    return result


# ======================================================================================
# tasks


def check_task(task_cls: type[Task]) -> None:
    """Check a task's declarations (running it needs a simulated world, so it is not run).

    Name, ``parameters`` a non-empty tuple of distinct names, ``Config`` valid with
    defaults and strict, every abstract method implemented with the interface's
    arguments, constructible from its default config.
    """
    _check_class(task_cls, Task)
    parameters = task_cls.parameters
    if not isinstance(parameters, tuple) or not parameters:
        raise _fail(task_cls, "parameters must be a non-empty tuple naming the components of p")
    if not all(isinstance(p, str) and p for p in parameters) or len(set(parameters)) != len(
        parameters
    ):
        raise _fail(task_cls, f"parameters must be distinct non-empty names, got {parameters!r}")
    _construct(task_cls)


# ======================================================================================
# strategies


def synthetic_table(name: str, grid: Any, location: Any) -> Any:
    """An ``ObservationTable`` on ``grid`` whose one fingertip always touches, at
    ``location(offsets)`` ((N, 3) offsets -> (N, 3) contact points), normal +z; the guarded
    move never stops early. A constant ``location`` makes an uninformative WRT."""
    from manipcli.tactile.table import ObservationTable

    N = grid.size
    offsets = grid.centres().reshape(-1, 3)
    points = np.asarray(location(offsets), dtype=np.float32).reshape(*grid.shape, 1, 3)
    normals = np.zeros_like(points)
    normals[..., 2] = 1.0
    return ObservationTable(
        wrt=name,
        grid=grid,
        input_hash="synthetic",
        path_u=np.array([0.0, 1.0]),
        first_contact_u=np.full(grid.shape, np.inf, np.float32),
        depth_profile=np.zeros((*grid.shape, 2), np.float32),
        sensor_touch=np.ones((*grid.shape, 1), bool),
        sensor_points=points,
        sensor_normals=normals,
        finger_depth=np.zeros((*grid.shape, 1), np.float32),
        sensors=("tip",),
        info={"cells": N},
    )


def synthetic_wrt(name: str, kind: str, cost: float = 1.0, rotate: float = 0.0) -> Any:
    """A ``WRT`` with one waypoint (its geometry is never used without a simulator)."""
    from manipcli.tactile.wrt import WRT

    return WRT(
        name=name,
        kind=kind,
        T_world_home=np.eye(4),
        waypoints=np.eye(4)[None],
        preshape={},
        cost=cost,
        rotate=rotate,
    )


def strategy_context(
    locations: dict[str, Any] | None = None,
    sigma: tuple[float, float, float] = (0.02, 0.02, 0.2),
    goal_region: tuple[float, float, float] = (0.01, 0.01, 0.3),
    delta: float = 0.1,
    max_actions: int = 10,
    symmetry_order: int = 1,
) -> tuple[Any, Any]:
    """A small decision problem without a simulator: (DecisionContext, initial Belief).

    A 9×9×5 grid (1 cm, 1 cm, 0.2 rad; C1 unless ``symmetry_order`` says otherwise); WRTs
    by name -> contact location function (``synthetic_table``), the one named "goal" is
    the goal WRT. Default: "goal"
    (the contact tells the orientation), "info-xy" (it tells the position) and "info-none"
    (always the same contact). The reduced observation space is built on the belief.
    """
    from manipcli.grasps.database import GoalRegion
    from manipcli.tactile.belief import BeliefParams, initial_belief
    from manipcli.tactile.decision import DecisionContext
    from manipcli.tactile.grid import GridSpec
    from manipcli.tactile.observation_space import build

    if locations is None:
        locations = {
            "goal": lambda e: np.stack([0 * e[:, 0], 0 * e[:, 0], 0.05 * e[:, 2]], -1),
            "info-xy": lambda e: np.stack([e[:, 0], e[:, 1], 0 * e[:, 0]], -1),
            "info-none": lambda e: np.zeros_like(e),
        }
    grid = GridSpec.from_extent((0.04, 0.04, 0.4), (9, 9, 5), symmetry_order=symmetry_order)
    wrts = {n: synthetic_wrt(n, "goal" if n == "goal" else "info") for n in locations}
    tables = {n: synthetic_table(n, grid, f) for n, f in locations.items()}
    belief = initial_belief(grid, np.array([0.5, 0.0, 0.0]), sigma)
    ctx = DecisionContext(
        wrts=wrts,
        tables=tables,
        sdf=None,
        params=BeliefParams(),
        goal_region=GoalRegion(*goal_region, theta_period=grid.theta_period),
        delta=delta,
        max_actions=max_actions,
        space=build(tables, belief, sigma=sigma),
    )
    return ctx, belief


def check_strategy(strategy_cls: type) -> None:
    """Check a decision procedure on a small synthetic problem (no simulator).

    Declarations as every plugin; ``choose`` returns a ``Decision`` whose action is a WRT
    of the context or ``GRASP``, with finite ``seconds``, a finite or None ``value`` and
    JSON-ready ``info``; the same call twice gives the same decision; the belief and the
    history are left unchanged; ``GRASP`` when the risk is below δ and when
    ``max_actions`` actions have run.
    """
    import json
    import math

    from manipcli.tactile.belief import initial_belief, risk
    from manipcli.tactile.decision import GRASP, Decision, Strategy

    _check_class(strategy_cls, Strategy)
    strategy = _construct(strategy_cls)
    ctx, belief = strategy_context()
    if risk(belief, ctx.goal_region) < ctx.delta:  # pragma: no cover - the problem's design
        raise AssertionError("check_strategy's initial belief must have risk >= delta")
    p0 = belief.p.copy()
    history: list[str] = []
    d = strategy.choose(belief, history, ctx)
    if not isinstance(d, Decision):
        raise _fail(strategy_cls, f"choose() must return a Decision, not {type(d).__name__}")
    if d.action != GRASP and d.action not in ctx.wrts:
        raise _fail(strategy_cls, f"choose() returned {d.action!r}: not a WRT of the context")
    if not (isinstance(d.seconds, float) and math.isfinite(d.seconds) and d.seconds >= 0):
        raise _fail(strategy_cls, f"Decision.seconds must be a finite float >= 0: {d.seconds!r}")
    if d.value is not None and not math.isfinite(d.value):
        raise _fail(strategy_cls, f"Decision.value must be finite or None: {d.value!r}")
    try:
        json.dumps(d.info)
    except (TypeError, ValueError) as exc:
        raise _fail(strategy_cls, f"Decision.info must be JSON-ready ({exc})") from None
    again = strategy.choose(belief, history, ctx)
    if (again.action, again.value) != (d.action, d.value):
        raise _fail(
            strategy_cls,
            f"choose() is not deterministic: {d.action!r} ({d.value}) then "
            f"{again.action!r} ({again.value})",
        )
    if not np.array_equal(belief.p, p0) or history:
        raise _fail(strategy_cls, "choose() must not modify the belief or the history")
    sure = initial_belief(belief.grid, belief.origin, (1e-4, 1e-4, 1e-4))
    if strategy.choose(sure, [], ctx).action != GRASP:
        raise _fail(strategy_cls, "choose() must return GRASP when the risk is below delta")
    full = [ctx.goal] * ctx.max_actions
    if strategy.choose(belief, full, ctx).action != GRASP:
        raise _fail(strategy_cls, "choose() must return GRASP after max_actions actions")
