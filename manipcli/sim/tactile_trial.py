"""One simulated tactile grasping trial: a trial function for the executors.

``tactile_trial(trial)`` plays the tactile paper's experiment once (section 5):

1. the true pose is drawn from the initial belief (a cell by its probability, then
   uniformly inside the cell) with the trial's own generator, and the object is placed
   there on the table; this is the only use of the truth before judging;
2. the strategy runs its episode (``manipcli.tactile.episode.run_episode``): every WRT
   executes in pybullet for the current MAP pose (guarded moves, fingers closing one by
   one, the object free to be bumped), its observation comes from the contacts through
   the sensor model, and the belief is updated with manip's models;
3. the final goal grasp runs at the MAP pose and lifts; the trial succeeds when the grasp
   was inside the goal region of the object's true pose at the moment of closing and the
   object is still in the hand after lifting and holding.

Failure reasons, in the order they are tested: ``"knocked over"`` (the object no longer
stands as it rests: tilted by more than ``TILT_LIMIT``), ``"stopped short"`` (a contact
stopped the goal WRT's guarded move before its final approach began: the hand never
reached the pregrasp), ``"outside goal region"`` (the
object's pose error as the grasp met it: the goal grasp against where the hand stopped,
relative to the object's true pose as the fingers start closing), ``"dropped"`` (the hand
lifted but the object did not come along or fell).

The payload is plain data (``trial_payload``) so the function runs in any worker; each
process keeps the loaded tables and decision context of the last few set-ups; the reduced
observation space is kept on disk beside the tables (``observation_space.cached_build``).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np

from manipcli import plugins
from manipcli.config import SimConfig
from manipcli.executors.trials import Trial
from manipcli.transforms import inv

TILT_LIMIT = 0.35  # rad: tilted further than this the object counts as knocked over
HOLD_SECONDS = 0.5
LIFT_SPEED = 0.1  # m/s
_CACHE: OrderedDict[str, Any] = OrderedDict()
_CACHE_SIZE = 3


def planar_of(T: np.ndarray) -> np.ndarray:
    """(3,) the planar pose (x, y, θ) of a (4, 4) pose whose z axis is about vertical."""
    T = np.asarray(T, dtype=float)
    return np.array([T[0, 3], T[1, 3], float(np.arctan2(T[1, 0], T[0, 0]))])


def tilt_of(T: np.ndarray) -> float:
    """Angle (rad) between a pose's z axis and the vertical."""
    return float(np.arccos(np.clip(np.asarray(T, dtype=float)[2, 2], -1.0, 1.0)))


def sensor_fingers(hand: Any) -> dict[str, int]:
    """Sensor name → index of the finger it sits on (palm sensors: none)."""
    out = {}
    for i, chain in enumerate(hand.finger_chains):
        prefix = chain[0].split("_")[0] + "_"
        for s in hand.sensors:
            if s.link.startswith(prefix):
                out[s.name] = i
    return out


def finger_closed(hand: Any) -> dict[int, tuple[tuple[int, float], ...]]:
    """Finger index → (index in the encoders, value fully closed) of each of its joints."""
    names = list(hand.joint_names)
    out = {}
    for f, chain in enumerate(hand.finger_chains):
        closed = np.asarray(hand.closing_path(f, 2), dtype=float)[-1]
        out[f] = tuple((names.index(j), float(closed[names.index(j)])) for j in chain)
    return out


def trial_payload(
    *,
    object_name: str,
    object_root: Path | str,
    hand_cls: type,
    hand_config: dict[str, Any],
    strategy_cls: type,
    strategy_config: dict[str, Any],
    wrt_file: Path | str,
    tables: dict[str, Path | str],
    grid: Any,
    sigma: tuple[float, float, float],
    goal_region: Any,
    delta: float,
    max_actions: int,
    sim_config: SimConfig,
    guard: str = "sensors",
    speed: float = 0.1,
    snapshots: bool = True,
    refine: dict[str, Any] | None = None,
    lift_from_goal: bool = True,
) -> dict[str, Any]:
    """The picklable, JSON-ready payload of one ``tactile_trial``.

    ``refine``: None, or the finer grid the belief moves onto once ``mass`` of it lies
    inside that grid around the MAP: ``{"grid": GridSpec, "tables": {name: path},
    "sigma": (σx, σy, σθ) of the grid's own initial belief (for its reduced observation
    space), "mass": float}``. ``lift_from_goal``: lift from a goal WRT whose observation
    leaves its grasp's risk under δ (``run_episode``'s ``lift``).
    """
    return {
        "object": object_name,
        "object_root": str(object_root),
        "hand": hand_cls.name,
        "hand_target": plugins.target_of(hand_cls),
        "hand_config": dict(hand_config),
        "strategy": strategy_cls.name,
        "strategy_target": plugins.target_of(strategy_cls),
        "strategy_config": dict(strategy_config),
        "wrt_file": str(wrt_file),
        "tables": {k: str(v) for k, v in tables.items()},
        "grid": _grid_payload(grid),
        "sigma": [float(s) for s in sigma],
        "goal_region": goal_region.to_dict(),
        "delta": float(delta),
        "max_actions": int(max_actions),
        "sim": sim_config.model_dump(mode="json"),
        "guard": guard,
        "speed": float(speed),
        "snapshots": bool(snapshots),
        "lift_from_goal": bool(lift_from_goal),
        "refine": None
        if refine is None
        else {
            "grid": _grid_payload(refine["grid"]),
            "tables": {k: str(v) for k, v in refine["tables"].items()},
            "sigma": [float(v) for v in refine["sigma"]],
            "mass": float(refine["mass"]),
        },
    }


def _grid_payload(grid: Any) -> dict[str, Any]:
    return {"n": list(grid.n), "step": list(grid.step), "period": grid.theta_period}


def _context(
    p: dict[str, Any],
    grid_doc: dict[str, Any],
    table_paths: dict[str, str],
    sigma: tuple[float, float, float],
    common: dict[str, Any],
) -> tuple[Any, Any]:
    """The ``DecisionContext`` and initial belief of one grid and its tables."""
    from manipcli.tactile.belief import BeliefParams, initial_belief
    from manipcli.tactile.decision import DecisionContext
    from manipcli.tactile.episode import grid_observation_params
    from manipcli.tactile.grid import GridSpec
    from manipcli.tactile.likelihood import READING_FLOOR, ObservationParams
    from manipcli.tactile.observation_space import cached_build
    from manipcli.tactile.table import ObservationTable

    model, hand, wrts = common["model"], common["hand"], common["wrts"]
    tables = {name: ObservationTable.load(path) for name, path in table_paths.items()}
    grid = GridSpec(tuple(grid_doc["n"]), tuple(grid_doc["step"]), float(grid_doc["period"]))
    belief0 = initial_belief(grid, (0.0, 0.0, 0.0), sigma)
    vertices = np.asarray(model.mesh().vertices)
    radius = float(np.linalg.norm(vertices[:, :2], axis=1).max())
    base = float(vertices[:, 2].min())  # the object rests on the table
    observation = grid_observation_params(
        grid,
        radius,
        ObservationParams(
            sensor_finger=sensor_fingers(hand),
            finger_closed=finger_closed(hand),
            floor_z=base + READING_FLOOR,
        ),
    )
    params = BeliefParams(observation)
    space = cached_build(
        Path(next(iter(table_paths.values()))).parent,
        tables,
        belief0,
        sigma=sigma,
        observation=params.observation,
    )
    ctx = DecisionContext(
        wrts=wrts,
        tables=tables,
        sdf=common["sdf"],
        params=params,
        goal_region=common["goal_region"],
        delta=float(p["delta"]),
        max_actions=int(p["max_actions"]),
        costs={name: float(w.cost) for name, w in wrts.items()},
        space=space,
    )
    return ctx, belief0


def _setup(p: dict[str, Any]) -> dict[str, Any]:
    """Model, hand, WRTs, tables and decision context(s) of a payload (cached per process)."""
    import json

    key = json.dumps({k: p[k] for k in sorted(p) if k not in ("snapshots",)}, sort_keys=True)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    from manipcli.grasps.database import GoalRegion
    from manipcli.objects.model import load_model
    from manipcli.tactile.likelihood import sdf_sampler
    from manipcli.tactile.precompute import touch_field
    from manipcli.tactile.wrt import load_wrts

    model = load_model(Path(p["object_root"]), name=p["object"])
    hand_cls = plugins.class_for("hands", p["hand"], p["hand_target"])
    hand = hand_cls(hand_cls.Config.model_validate(p["hand_config"]))
    strategy_cls = plugins.class_for("strategies", p["strategy"], p["strategy_target"])
    strategy = strategy_cls(strategy_cls.Config.model_validate(p["strategy_config"]))
    common = {
        "model": model,
        "hand": hand,
        "wrts": {w.name: w for w in load_wrts(p["wrt_file"]).wrts},
        "goal_region": GoalRegion.from_dict(p["goal_region"]),
        "sdf": sdf_sampler(touch_field(model)),
    }
    ctx, belief0 = _context(p, p["grid"], p["tables"], tuple(p["sigma"]), common)
    fine = None
    r = p.get("refine")
    if r:
        fine_ctx, fine0 = _context(p, r["grid"], r["tables"], tuple(r["sigma"]), common)
        fine = {"ctx": fine_ctx, "grid": fine0.grid, "mass": float(r["mass"])}
    out = {
        "model": model,
        "hand": hand,
        "strategy": strategy,
        "ctx": ctx,
        "belief0": belief0,
        "fine": fine,
        "sim": SimConfig.model_validate(p["sim"]),
    }
    _CACHE[key] = out
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return out


def draw_true_offset(belief: Any, rng: np.random.Generator) -> np.ndarray:
    """(3,) a pose offset drawn from the belief: a cell by its mass, uniform inside it."""
    flat = belief.p.reshape(-1)
    cell = int(rng.choice(flat.size, p=flat / flat.sum()))
    idx = np.array(np.unravel_index(cell, belief.p.shape))
    jitter = rng.uniform(-0.5, 0.5, size=3) * np.asarray(belief.grid.step, dtype=float)
    return belief.grid.offset_of(idx) + jitter


def _lift_and_hold(world: Any, hand: Any, state: Any, lift: float) -> None:
    from manipcli.sim.hand_motion import move_linear

    hand.close(world, state)  # squeeze with the grasp torque
    world.step(world.steps_for(0.3))
    T = hand.pose(world, state)
    up = T.copy()
    up[2, 3] += lift
    move_linear(world, hand, state, up, speed=LIFT_SPEED, settle_steps=world.steps_for(0.05))
    world.step(world.steps_for(HOLD_SECONDS))


def run_goal_grasp(
    world: Any,
    hand: Any,
    state: Any,
    wrt: Any,
    T_world_est: np.ndarray,
    body: int,
    execute: Any,
) -> dict[str, Any]:
    """The goal grasp as a trial executes it, and what the judge needs to know.

    ``execute(wrt, T_world_est, before_close=...)`` runs the WRT (guarded approach,
    fingers closing one by one: ``manipcli.sim.tactile.execute_wrt``); the hand then
    squeezes, lifts by ``wrt.lift`` and holds. Returns ``error`` (the true object's planar
    pose error as the grasp met it: the hand where it stopped, relative to the object's
    true pose as the fingers start closing, against the goal grasp's pose), ``short``,
    ``tilt``, ``held`` (``manipcli.sim.verify.held``) and ``rise``. Ground truth is read
    here for judging only, after the observation is taken.
    """
    obs, T_true = run_watched(world, body, execute, wrt, T_world_est)
    return lift_goal_grasp(world, hand, state, wrt, obs, T_true, body)


def run_watched(
    world: Any, body: int, execute: Any, wrt: Any, T_world_est: np.ndarray
) -> tuple[Any, np.ndarray]:
    """``execute`` a closing WRT; (its observation, the object's true pose as the fingers
    started closing: read for judging only, nothing of it enters the observation)."""
    arrived: dict[str, np.ndarray] = {}

    def look() -> None:
        arrived["T"] = world.body_pose(body)

    obs = execute(wrt, T_world_est, before_close=look)
    return obs, arrived["T"]


def lift_goal_grasp(
    world: Any, hand: Any, state: Any, wrt: Any, obs: Any, T_true: np.ndarray, body: int
) -> dict[str, Any]:
    """The rest of ``run_goal_grasp`` once the goal WRT ran (its observation ``obs``, the
    object's true pose ``T_true`` as the fingers started closing, for judging only):
    squeeze, lift, hold, and what the judge needs."""
    from manipcli.sim.verify import held

    e = planar_of(wrt.waypoints[-1] @ inv(obs.T_world_hand) @ T_true)
    lift = wrt.lift or 0.1
    z0 = world.body_pose(body)[2, 3]
    _lift_and_hold(world, hand, state, lift)
    rise = float(world.body_pose(body)[2, 3] - z0)
    touching = bool(world.contacts(state.body, body))
    return {
        "error": e,
        "short": bool(obs.arm_contact and obs.stop_u < wrt.k - 1),
        "tilt": tilt_of(T_true),
        "held": held(touching, rise, lift),
        "rise": rise,
    }


def judge(judged: dict[str, Any]) -> str | None:
    """The failure reason of a judged goal grasp (``run_goal_grasp`` plus ``inside``), in
    the module docstring's order; None for a success. Without ``inside`` (measuring a
    goal region) the region is not tested."""
    if judged["tilt"] > TILT_LIMIT:
        return "knocked over"
    if judged["short"]:
        return "stopped short"
    if not judged.get("inside", True):
        return "outside goal region"
    if not judged["held"]:
        return "dropped"
    return None


def goal_grasp_payload(
    *,
    object_name: str,
    object_root: Path | str,
    hand_cls: type,
    hand_config: dict[str, Any],
    wrt: Any,
    sim_config: SimConfig,
    error: tuple[float, float, float],
    guard: str = "sensors",
    speed: float = 0.1,
) -> dict[str, Any]:
    """The payload of one ``goal_grasp_trial``: the goal WRT ``wrt`` run for an estimate
    off by the planar error ``error`` (the true pose in the estimate's frame)."""
    return {
        "object": object_name,
        "object_root": str(object_root),
        "hand": hand_cls.name,
        "hand_target": plugins.target_of(hand_cls),
        "hand_config": dict(hand_config),
        "wrt": wrt.to_dict(),
        "sim": sim_config.model_dump(mode="json"),
        "error": [float(v) for v in error],
        "guard": guard,
        "speed": float(speed),
    }


def goal_grasp_trial(trial: Trial) -> dict[str, Any]:
    """The goal grasp of a tactile trial alone, for an estimate off by a known error.

    How ``record-grasp --goal-region auto`` measures the pose error a goal grasp
    tolerates (``manipcli.grasps.tolerance``): the object rests at the origin, the goal
    WRT runs as at the end of ``tactile_trial`` (guarded moves, the fingers closing one by
    one, squeeze, lift, hold) for the estimate ``T_planar(error)⁻¹``, starting from its
    first waypoint rather than the far home pose, and ``kept`` is the trial's own success
    test without the region (``judge``); ``error_seen`` is the error that test measures.
    """
    import dataclasses

    from manipcli.objects.model import load_model
    from manipcli.sim.world import World
    from manipcli.tactile.wrt import WRT
    from manipcli.transforms import T_planar

    p = trial.payload
    model = load_model(Path(p["object_root"]), name=p["object"])
    hand_cls = plugins.class_for("hands", p["hand"], p["hand_target"])
    hand = hand_cls(hand_cls.Config.model_validate(p["hand_config"]))
    wrt = WRT.from_dict(p["wrt"])
    rng = trial.rng()
    with World(SimConfig.model_validate(p["sim"])) as world:
        world.add_plane()
        body = world.load_object(model, np.eye(4))
        world.step(world.steps_for(0.2))
        T_world_obj = world.body_pose(body)
        T_world_est = T_world_obj @ inv(T_planar(*p["error"]))
        # the hand starts at the WRT's first waypoint (above the pregrasp, clear of the
        # object whatever the error) instead of the far home pose: the same guarded
        # moves near the object, without simulating the long way there
        wrt = dataclasses.replace(wrt, T_world_home=T_world_est @ wrt.waypoints[0])
        state = hand.spawn(world, wrt.T_world_home)

        execute = _executor(world, hand, state, body, rng, p)
        judged = run_goal_grasp(world, hand, state, wrt, T_world_est, body, execute)
    reason = judge(judged)
    return {
        "kept": reason is None,
        "reason": reason,
        "error": p["error"],
        "error_seen": [float(v) for v in judged["error"]],
        "lift": round(judged["rise"], 6),
        "tilt": round(judged["tilt"], 5),
    }


def _executor(world: Any, hand: Any, state: Any, body: int, rng: Any, p: dict) -> Any:
    """``execute(wrt, T_est, before_close=None)``: a WRT run in ``world`` as a trial runs it
    (guarded moves sensing only the object, the payload's speed and guard)."""
    from manipcli.sim.tactile import execute_wrt

    def execute(wrt: Any, T_est: np.ndarray, before_close: Any = None):
        return execute_wrt(
            world,
            hand,
            state,
            wrt,
            T_est,
            body,
            rng,
            speed=p["speed"],
            only_object=True,
            guard=p["guard"],
            before_close=before_close,
        )

    return execute


def tactile_trial(trial: Trial) -> dict[str, Any]:
    """Simulate one episode; the JSON-ready record (``success``, ``failure``, steps…).

    The record's ``_scenes`` holds the belief snapshots (``foxglove.SceneUpdate``) for
    the caller to write on its own channel; it is not part of the trial record.
    """
    from manipcli.sim.world import World
    from manipcli.tactile.belief import concentration, regrid
    from manipcli.tactile.episode import run_episode
    from manipcli.tactile.grid import compose
    from manipcli.tactile.viz import belief_scene
    from manipcli.transforms import T_planar

    wall = time.perf_counter()
    p = trial.payload
    s = _setup(p)
    hand, ctx, model = s["hand"], s["ctx"], s["model"]
    rng = trial.rng()
    belief0 = s["belief0"]
    offset = draw_true_offset(belief0, rng)
    true_pose = compose(belief0.origin, offset)
    T_world_true = T_planar(*true_pose)
    scenes: list[dict] = []
    with World(s["sim"]) as world:
        world.add_plane()
        body = world.load_object(model, T_world_true)  # the truth: only to place it
        world.step(world.steps_for(0.2))  # let it settle on the table
        goal = ctx.wrts[ctx.goal]
        state = hand.spawn(world, goal.T_world_home)

        run = _executor(world, hand, state, body, rng, p)
        last_goal: dict[str, Any] = {}

        def execute(wrt: Any, T_est: np.ndarray) -> Any:
            if wrt.kind != "goal" or not p["lift_from_goal"]:
                return run(wrt, T_est)
            obs, T_true = run_watched(world, body, run, wrt, T_est)  # should it be lifted
            last_goal.update(wrt=wrt, obs=obs, T_true=T_true)
            return obs

        def in_region(out: dict[str, Any]) -> dict[str, Any]:
            out["inside"] = bool(ctx.goal_region.contains(*out["error"]))
            return out

        def grasp(wrt: Any, T_est: np.ndarray) -> dict[str, Any]:
            return in_region(run_goal_grasp(world, hand, state, wrt, T_est, body, run))

        def lift() -> dict[str, Any]:  # from the goal WRT that just ran
            g = last_goal
            return in_region(
                lift_goal_grasp(world, hand, state, g["wrt"], g["obs"], g["T_true"], body)
            )

        def reachable(wrt: Any, T_est: np.ndarray) -> bool:
            check = getattr(hand, "reachable", None)
            return True if check is None else all(check(T) for T in wrt.world_path(T_est)[1:])

        def snapshot(step: int, belief: Any) -> None:
            if p["snapshots"]:
                T_now = world.body_pose(body)
                scenes.append(
                    belief_scene(
                        belief,
                        f"trial-{trial.index}",
                        ns=int(world.time * 1e9),
                        true_pose=planar_of(T_now),
                        metadata={"trial": str(trial.index), "step": str(step)},
                    )
                )

        fine = s["fine"]

        def refine(belief: Any) -> Any:
            if fine is None or concentration(belief, fine["grid"]) < fine["mass"]:
                return None
            return regrid(belief, fine["grid"], belief.map_pose()), fine["ctx"]

        episode, belief = run_episode(
            s["strategy"],
            belief0,
            ctx,
            execute,
            grasp,
            reachable=reachable,
            on_belief=snapshot,
            refine=refine,
            lift=lift if p["lift_from_goal"] else None,
        )
        judged = episode.grasp_result
        sim_seconds = world.time

    failure = judge(judged)
    return {
        "object": p["object"],
        "strategy": p["strategy"],
        "strategy_config": p["strategy_config"],
        "sigma": p["sigma"],
        "true_offset": [float(v) for v in offset],
        "true_pose": [float(v) for v in true_pose],
        "success": failure is None,
        "failure": failure,
        "actions": episode.actions,
        "stop": episode.stop,
        "initial_risk": float(episode.initial_risk),
        "final_risk": float(episode.final_risk),
        "selection_ms": [round(v, 3) for v in episode.selections_ms],
        "grasp_pose": [float(v) for v in episode.grasp_pose],
        "grasp_error": [float(v) for v in judged["error"]],
        "lift_rise": round(judged["rise"], 5),
        "unreachable_goal_skips": episode.infeasible_goal_skips,
        "refined_after": episode.refined_after,
        "steps": [st.to_dict() for st in episode.steps],
        "sim_seconds": round(sim_seconds, 4),
        "wall_seconds": round(time.perf_counter() - wall, 4),
        "_scenes": scenes,
    }
