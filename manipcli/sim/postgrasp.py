"""Post-grasp data collection in simulation: blind bin grasps and task executions.

Trial functions for the executors (picklable, top level, plain-data payloads, every
random draw from ``trial.rng()``):

- ``grasp_trial``: a fresh bin of objects (``manipcli.sim.bin_scene``), one blind
  open-loop grasp, and the record of ``manip collect grasps``;
- ``task_trial``: grasps until exactly one object is held (at most ``max_attempts``
  grasps, each from a freshly refilled bin, so that they follow the distribution of
  ``grasp_trial``'s),
  chooses p (x + ε, or the predictor's best action from z), runs the task plugin's
  action a_p and lets physics judge it.

The blind grasp (paper, section 6: "an open-loop grasping strategy that singulates a
marker out of the bin approximately one third of the time"): the open hand, fingers
down, yawed uniformly at random, above a uniformly random point of the bin's central
region; it descends to ``grasp_height`` (palm face above the floor), closes, lifts by
``lift_height`` and holds still. An object counts as held when its centre of mass is
above the walls by ``held_margin`` and within reach of the hand: ground truth judges,
and it labels the trial; the record's z is what the encoders read.

Before ``Task.execute`` the trial adds to the task's scene dict: ``"object"`` (the held
body), ``"axis"`` (its ``ObjectAxis``), ``"axis_height"`` (the action's assumed height of
the axis above the palm, m) and ``"settle_seconds"``; the built-in tasks move the object
there with ``manipcli.sim.tasks.transfer``.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator
from typing import Any

import numpy as np

from manipcli import plugins
from manipcli.config import SimConfig
from manipcli.executors.trials import Trial
from manipcli.postgrasp.collect import ObjectAxis, in_hand_state, perturb
from manipcli.transforms import inv, rot_x, rot_z


def collect_payload(
    *,
    model: Any,
    hand_cls: type,
    hand_config: dict[str, Any],
    collect: Any,
    sim: SimConfig,
    task_cls: type | None = None,
    task_config: dict[str, Any] | None = None,
    perturb: tuple[float, float] | None = None,
    policy: str = "perturb",
    sensing_model: str | None = None,
    task_model: str | None = None,
) -> dict[str, Any]:
    """The plain-data payload shared by every trial of one ``manip collect`` run.

    ``model``: the ``ObjectModel``; ``collect``: the ``CollectConfig``; the physics runs
    with ``sim`` but ``collect.timestep`` and ``collect.solver_iterations``.
    """
    from manipcli.postgrasp.collect import object_axis

    axis = object_axis(model.center_of_mass, model.inertia, np.asarray(model.mesh().vertices))
    sim_used = sim.model_copy(
        update={"timestep": collect.timestep, "solver_iterations": collect.solver_iterations}
    )
    out: dict[str, Any] = {
        "object": model.name,
        "object_urdf": str(model.urdf_path),
        "axis": {
            "point": list(axis.point),
            "direction": list(axis.direction),
            "lo": axis.lo,
            "hi": axis.hi,
            "radius": axis.radius,
        },
        "hand": hand_cls.name,
        "hand_target": plugins.target_of(hand_cls),
        "hand_config": dict(hand_config),
        "sim": sim_used.model_dump(mode="json"),
        "settle": {"timestep": collect.settle_timestep, "iterations": collect.settle_iterations},
        "bin": collect.bin.model_dump(mode="json"),
        "grasp": collect.grasp.model_dump(mode="json"),
        "axis_height": collect.axis_height,
        "policy": policy,
    }
    if task_cls is not None:
        out.update(
            {
                "task": task_cls.name,
                "task_target": plugins.target_of(task_cls),
                "task_config": dict(task_config or {}),
                "perturb": list(perturb) if perturb is not None else None,
                "sensing_model": sensing_model,
                "task_model": task_model,
            }
        )
    return out


@functools.lru_cache(maxsize=16)
def _plugin_class(kind: str, name: str, target: str | None) -> type:
    """``plugins.class_for``, once per worker process: reading the entry points costs
    10-15 ms, as much as 30 physics steps."""
    return plugins.class_for(kind, name, target)


def _hand(payload: dict, rng: np.random.Generator) -> Any:
    cls = _plugin_class("hands", payload["hand"], payload.get("hand_target"))
    config = cls.Config.model_validate(payload["hand_config"])
    try:
        return cls(config, rng=rng)
    except TypeError:  # a hand without encoder noise takes no generator
        return cls(config)


def _encoders(hand: Any, world: Any, state: Any, rng: np.random.Generator) -> np.ndarray:
    try:
        return np.asarray(hand.encoders(world, state, rng=rng), dtype=float)
    except TypeError:
        return np.asarray(hand.encoders(world, state), dtype=float)


def _axis(payload: dict) -> ObjectAxis:
    a = payload["axis"]
    return ObjectAxis(tuple(a["point"]), tuple(a["direction"]), a["lo"], a["hi"], a["radius"])


#: the worker process's world, emptied and reused by the next trial (``World.reset``)
_SPARE: list[Any] = []


@contextlib.contextmanager
def _world(payload: dict) -> Iterator[Any]:
    """A fresh world for one trial: the process's spare one reset (a new physics server
    costs more than a grasp's physics), else a new one. A trial that raises closes it."""
    from manipcli.sim.world import World

    config = SimConfig.model_validate(payload["sim"])
    if _SPARE:
        world = _SPARE.pop()
        world.reset(config)
    else:
        world = World(config)
    try:
        yield world
    except BaseException:
        world.close()
        raise
    _SPARE.append(world)


def set_physics(world: Any, timestep: float, iterations: int) -> None:
    """Change the world's step and solver iterations from now on (``world.config`` too, so
    ``steps_for`` stays right; ``world.time`` then counts steps of mixed lengths)."""
    world.client.setTimeStep(float(timestep))
    world.client.setPhysicsEngineParameter(numSolverIterations=int(iterations))
    world.config = world.config.model_copy(
        update={"timestep": float(timestep), "solver_iterations": int(iterations)}
    )


def _bin(world: Any, payload: dict, rng: np.random.Generator) -> Any:
    from manipcli.sim.bin_scene import BinSpec, build_bin

    b = payload["bin"]
    fine = (world.config.timestep, world.config.solver_iterations)
    # the pile needs no precision, only to come to rest: settle it coarsely
    set_physics(world, payload["settle"]["timestep"], payload["settle"]["iterations"])
    spec = BinSpec(
        urdf=payload["object_urdf"],
        count=int(b["count"]),
        inner_size=tuple(b["inner_size"]),
        wall_height=float(b["wall_height"]),
        half_length=float(payload["axis"]["hi"] - payload["axis"]["lo"]) / 2,
        settle_seconds=float(b["settle_seconds"]),
    )
    scene = build_bin(world, spec, rng)
    set_physics(world, *fine)
    return scene


def _T_down(x: float, y: float, yaw: float, z: float) -> np.ndarray:
    """Hand pose with the approach (+z) pointing down, at palm height ``z``."""
    T = np.eye(4)
    T[:3, :3] = rot_z(yaw) @ rot_x(np.pi)
    T[:3, 3] = [x, y, z]
    return T


def held_objects(world: Any, hand_state: Any, objects: list[int], payload: dict) -> list[int]:
    """Objects above the walls by ``held_margin`` and near the hand (ground truth)."""
    g = payload["grasp"]
    top = float(payload["bin"]["wall_height"]) + float(g["held_margin"])
    T_hand = world.body_pose(hand_state.body)
    out = []
    for b in objects:
        T = world.body_pose(b)
        if T[2, 3] > top and np.linalg.norm(T[:3, 3] - T_hand[:3, 3]) < 0.2:
            out.append(b)
    return out


def grasp_pose(payload: dict, rng: np.random.Generator) -> tuple[float, float, float]:
    """The blind grasp's random (x, y, yaw): a uniform point of the bin's central region."""
    hx, hy = payload["grasp"]["region"]
    x, y = rng.uniform(-1.0, 1.0, size=2) * np.array([hx, hy])
    return float(x), float(y), float(rng.uniform(0.0, np.pi))


def blind_grasp(
    world: Any,
    hand: Any,
    scene: Any,
    payload: dict,
    rng: np.random.Generator,
    state: Any = None,
    pose: tuple[float, float, float] | None = None,
) -> tuple[Any, list[int]]:
    """One open-loop grasp from the bin; (hand state, held objects). Spawns the hand
    on the first call (``state`` None); later calls reuse it. ``pose`` (x, y, yaw) is
    drawn from ``rng`` unless given."""
    from manipcli.sim.hand_motion import move_linear, wait_encoders

    g = payload["grasp"]

    def wait() -> None:
        wait_encoders(
            world,
            hand,
            state,
            max_seconds=float(g["close_seconds"]),
            tol=float(g["stop_tol"]),
            window=float(g["stop_window"]),
        )

    x, y, yaw = grasp_pose(payload, rng) if pose is None else pose
    start = float(g["start_height"])
    T_above = _T_down(x, y, yaw, start)
    if state is None:
        state = hand.spawn(world, T_above)  # spawns open
    else:
        world.set_body_pose(state.body, T_above)
        hand.move_to(world, state, T_above)
        hand.open(world, state)
        wait()
    speed = float(g["speed"])
    move_linear(world, hand, state, _T_down(x, y, yaw, float(g["grasp_height"])), speed=speed)
    hand.close(world, state)
    wait()
    T_lift = _T_down(x, y, yaw, float(g["grasp_height"]) + float(g["lift_height"]))
    walls = float(payload["bin"]["wall_height"])

    def nothing_can_be_held() -> str | None:
        # the whole hand above the walls and every object below their top: nothing is in
        # the hand, and nothing can rise to it (ground truth, as the judgement itself)
        if world.aabb(state.body)[0, 2] <= walls:
            return None
        if any(world.body_com(b)[2] > walls for b in scene.objects):
            return None
        return "empty"

    if move_linear(world, hand, state, T_lift, speed=speed, check=nothing_can_be_held):
        return state, []  # certainly empty: the rest of the lift and the hold change nothing
    world.step(world.steps_for(float(g["hold_seconds"])))
    return state, held_objects(world, state, scene.objects, payload)


def _state_record(world: Any, hand: Any, state: Any, body: int, axis: ObjectAxis) -> dict:
    T_hand_obj = inv(hand.pose(world, state)) @ world.body_pose(body)
    return in_hand_state(T_hand_obj, axis)


def _failure(n_held: int) -> str | None:
    if n_held == 1:
        return None
    return "empty" if n_held == 0 else "multiple"


def grasp_trial(trial: Trial) -> dict[str, Any]:
    """One blind grasp from a fresh bin: the record of ``manip collect grasps``.

    ``{"held", "n_held", "z", "x", "failure", "s", "height", "tilt", "settled"}``: z the
    encoders (always read), x (r, θ) only when exactly one object is held (failure then
    None; otherwise "empty" or "multiple").
    """
    rng = trial.rng()
    payload = trial.payload
    axis = _axis(payload)
    hand = _hand(payload, rng)
    with _world(payload) as world:
        scene = _bin(world, payload, rng)
        state, held = blind_grasp(world, hand, scene, payload, rng)
        z = _encoders(hand, world, state, rng)
        out: dict[str, Any] = {
            "held": len(held) == 1,
            "n_held": len(held),
            "z": [float(v) for v in z],
            "x": None,
            "failure": _failure(len(held)),
            "s": None,
            "height": None,
            "tilt": None,
            "settled": bool(scene.settled),
        }
        if len(held) == 1:
            st = _state_record(world, hand, state, held[0], axis)
            out.update({k: st[k] for k in ("x", "s", "height", "tilt")})
    return out


# ------------------------------------------------------------------------------ tasks


@functools.lru_cache(maxsize=4)
def _predictor(sensing: str, task: str) -> Any:
    from pathlib import Path

    from manipcli.postgrasp.action import ActionPredictor

    return ActionPredictor.load(Path(sensing), Path(task))


def task_trial(trial: Trial) -> dict[str, Any]:
    """Grasp one object, choose p, execute the task's a_p, judge: ``manip collect task``.

    ``{"task", "held", "n_held", "attempts", "attempt_held", "z", "x", "p", "eps",
    "success", "policy", "predicted", "predicted_raw", "failure", "s", "height", "tilt"}``
    (contract in docs/post-grasp.md); ``attempt_held``: the number of objects each grasp
    attempt lifted. success is None when no single object could be grasped.
    """
    from manipcli.sim.bin_scene import refill

    rng = trial.rng()
    payload = trial.payload
    axis = _axis(payload)
    hand = _hand(payload, rng)
    task_cls = _plugin_class("tasks", payload["task"], payload.get("task_target"))
    task = task_cls(task_cls.Config.model_validate(payload["task_config"]))
    policy = payload["policy"]
    out: dict[str, Any] = {
        "task": payload["task"],
        "held": False,
        "n_held": 0,
        "attempts": 0,
        "attempt_held": [],
        "z": None,
        "x": None,
        "p": None,
        "eps": None,
        "success": None,
        "policy": policy,
        "predicted": None,
        "predicted_raw": None,
        "failure": None,
        "s": None,
        "height": None,
        "tilt": None,
    }
    with _world(payload) as world:
        scene = _bin(world, payload, rng)
        park = _T_down(0.0, 0.0, 0.0, 0.4)
        state = hand.spawn(world, park)
        held: list[int] = []
        coarse = (payload["settle"]["timestep"], payload["settle"]["iterations"])
        fine = (payload["sim"]["timestep"], payload["sim"]["solver_iterations"])
        for attempt in range(1, int(payload["grasp"]["max_attempts"]) + 1):
            out["attempts"] = attempt
            _, held = blind_grasp(world, hand, scene, payload, rng, state)
            out["attempt_held"].append(len(held))
            if len(held) == 1:
                break
            # a fresh pile for the next attempt, so that every grasp of a task trial comes
            # from the same distribution as those of `collect grasps`
            hand.open(world, state)
            world.set_body_pose(state.body, park)
            hand.move_to(world, state, park)
            set_physics(world, *coarse)
            refill(world, scene, rng)
            set_physics(world, *fine)
        out["n_held"] = len(held)
        z = _encoders(hand, world, state, rng)
        out["z"] = [float(v) for v in z]
        if len(held) != 1:
            out["failure"] = f"no single object held in {out['attempts']} grasps"
            return out
        body = held[0]
        out["held"] = True
        st = _state_record(world, hand, state, body, axis)
        out.update({k: st[k] for k in ("x", "s", "height", "tilt")})
        x = np.asarray(st["x"], dtype=float)
        # the rest of the bin plays no part in the task
        for other in scene.objects:
            if other != body:
                world.remove_body(other)
        if policy == "predicted":
            choice = _predictor(payload["sensing_model"], payload["task_model"]).predict(z)
            from manipcli.postgrasp.state import canonical, difference

            p = canonical(np.asarray(choice.p, dtype=float))
            eps = difference(p, x)
            out["predicted"] = float(choice.probability)
            out["predicted_raw"] = float(choice.raw_probability)
        else:
            p, eps = perturb(x, tuple(payload["perturb"]), rng)
        out["p"] = [float(v) for v in p]
        out["eps"] = [float(v) for v in eps]

        fixtures = task.build_scene(world, rng)
        fixtures["object"] = body
        fixtures["axis"] = axis
        fixtures["axis_height"] = float(payload["axis_height"])
        fixtures["settle_seconds"] = float(payload["grasp"]["settle_seconds"])
        task.execute(world, hand, state, fixtures, p)
        out["success"] = bool(task.succeeded(world, fixtures))
        if not out["success"]:
            out["failure"] = fixtures.get("outcome") or "task failed"
    return out
