"""Grasp verification in simulation: a trial function for the executors.

``verify_grasp(trial)`` plays one recorded grasp on the table: the object rests
upright as authored (its frame's z = 0 on the table), the hand appears at the pregrasp,
moves in a straight line to the grasp, closes with its grasp force, lifts by
``record_grasp.lift_height`` and holds for ``record_grasp.hold_seconds``. The outcome is
judged from the object's pose relative to the hand, ground truth being allowed for
judging. Reasons for rejecting a grasp, in the order they are tested:

- ``"object not stable upright"``: the object does not rest as authored;
- ``"collision at pregrasp"``: the hand overlaps the object or the table at the pregrasp;
- ``"collision on approach"``: on the way to the grasp the hand pushed the object by
  more than ``APPROACH_PUSH`` m (or turned it ``APPROACH_TURN`` rad) or touched the table;
- ``"no contact"``: closed, no finger touches the object;
- ``"slipped"``: lifted and held, the object fell or moved more than ``SLIP_LIMIT`` m
  (or turned more than ``SLIP_TURN`` rad) in the hand.

With ``hold_only`` (measuring a goal region, ``manipcli.grasps.tolerance``) a grasp is
judged as the tactile trial judges its goal grasp (``manipcli.sim.tactile_trial``), by
``held``: the object still touches the hand and rose by more than half the lift; the
reason is then ``"dropped"``. A grasp the object moves or turns in is still a grasp
that succeeds, and a region measured with a stricter test than the trial's would be
smaller than the errors the trial's grasps survive.

The payload is plain data (see ``verify_payload``) so the function runs in any worker
process; the hand class is found by name through ``manipcli.plugins``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from manipcli import plugins
from manipcli.config import RecordGraspConfig, SimConfig
from manipcli.executors.trials import Trial
from manipcli.transforms import inv

APPROACH_SPEED = 0.2  # m/s, straight line pregrasp -> grasp
LIFT_SPEED = 0.2  # m/s
APPROACH_PUSH = 0.004  # m the object may be pushed while the hand approaches
APPROACH_TURN = 0.05  # rad
PENETRATION_TOL = 0.001  # m of overlap still counted as touching, not colliding
SLIP_LIMIT = 0.01  # m the object may move in the hand
SLIP_TURN = 0.2  # rad
APPROACH_REACH = 0.005  # m: how close to the grasp pose the hand must get
SETTLE_SECONDS = 0.1
HELD_RISE = 0.5  # share of the lift the object must rise by to count as held


def held(touching: bool, rise: float, lift: float) -> bool:
    """Whether a lifted object is held: still touching the hand, risen with it by more
    than ``HELD_RISE`` of the lift (the success test of verification with ``hold_only``
    and of the tactile trial's goal grasp)."""
    return bool(touching) and float(rise) > HELD_RISE * float(lift)


def _rotation_angle(R: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def verify_payload(
    *,
    object_name: str,
    object_root: Path | str,
    urdf_file: str,
    hand_cls: type,
    hand_config: dict[str, Any],
    grasp_name: str,
    T_obj_grasp: np.ndarray,
    T_obj_pregrasp: np.ndarray,
    preshape: dict[str, float],
    sim_config: SimConfig,
    record_config: RecordGraspConfig,
    T_world_obj: np.ndarray | None = None,
    T_obj_est: np.ndarray | None = None,
    hold_only: bool = False,
) -> dict[str, Any]:
    """The picklable, JSON-ready payload of one ``verify_grasp`` trial.

    ``T_world_obj``: where the object is placed (default the origin); ``T_obj_est``: where
    the hand believes it is, relative to that (default exactly there): the hand runs the
    grasp for ``T_world_obj @ T_obj_est``, the object being truly at ``T_world_obj`` (how a
    grasp's tolerance to pose error is measured). ``hold_only``: judge only whether the
    object ends up held (a push on the approach, or a hand stopped short of the grasp
    pose, is not a failure by itself: what a pose error allows the grasp to survive).
    """
    return {
        "object": object_name,
        "object_root": str(object_root),
        "urdf_file": urdf_file,
        "hand": hand_cls.name,
        # lets a worker without the entry point (a test's registered hand) import it
        "hand_target": plugins.target_of(hand_cls),
        "hand_config": dict(hand_config),
        "sim": sim_config.model_dump(mode="json"),
        "record": record_config.model_dump(mode="json"),
        "grasp": {
            "name": grasp_name,
            "T_obj_grasp": np.asarray(T_obj_grasp, float).tolist(),
            "T_obj_pregrasp": np.asarray(T_obj_pregrasp, float).tolist(),
            "preshape": {str(k): float(v) for k, v in preshape.items()},
        },
        "T_world_obj": np.asarray(
            np.eye(4) if T_world_obj is None else T_world_obj, dtype=float
        ).tolist(),
        "T_obj_est": np.asarray(np.eye(4) if T_obj_est is None else T_obj_est, float).tolist(),
        "hold_only": bool(hold_only),
    }


def _hand_class(payload: dict[str, Any]) -> type:
    from manipcli import plugins

    return plugins.class_for("hands", payload["hand"], payload.get("hand_target"))


def verify_grasp(trial: Trial) -> dict[str, Any]:
    """Simulate one grasp; ``{"kept", "reason", "lift", "slip_mm", …}`` (JSON-ready).

    ``lift``: how far the object rose (m); ``slip_mm``: how far it moved in the hand
    between closing and the end of the hold (mm); ``slip_rad``: how far it turned.
    Deterministic: the simulation draws no random numbers (``trial.rng()`` is unused).
    """
    from manipcli.sim.hand_motion import move_linear, wait_fingers
    from manipcli.sim.world import World

    p = trial.payload
    sim_config = SimConfig.model_validate(p["sim"])
    record = RecordGraspConfig.model_validate(p["record"])
    hand_cls = _hand_class(p)
    hand = hand_cls(hand_cls.Config.model_validate(p["hand_config"]))
    T_obj_grasp = np.asarray(p["grasp"]["T_obj_grasp"], dtype=float)
    T_obj_pregrasp = np.asarray(p["grasp"]["T_obj_pregrasp"], dtype=float)
    out: dict[str, Any] = {
        "grasp": p["grasp"]["name"],
        "kept": False,
        "reason": None,
        "lift": 0.0,
        "slip_mm": 0.0,
        "slip_rad": 0.0,
        "sim_seconds": 0.0,
    }

    def finish(reason: str | None, world: World) -> dict[str, Any]:
        out["kept"] = reason is None
        out["reason"] = reason
        out["sim_seconds"] = round(world.time, 6)
        return out

    with World(sim_config) as world:
        table = world.add_plane()
        T_world_obj_nominal = np.asarray(p["T_world_obj"], dtype=float)
        obj = world.load_urdf(Path(p["object_root"]) / p["urdf_file"], T_world_obj_nominal)
        world.set_friction(obj, sim_config.lateral_friction, links=world.link_indices(obj))
        world.step(world.steps_for(SETTLE_SECONDS))
        T_world_obj = world.body_pose(obj)
        moved = np.linalg.norm(T_world_obj[:3, 3] - T_world_obj_nominal[:3, 3])
        tilted = _rotation_angle(T_world_obj_nominal[:3, :3].T @ T_world_obj[:3, :3])
        if moved > 0.005 or tilted > 0.05:
            return finish("object not stable upright", world)

        T_world_est = T_world_obj @ np.asarray(p.get("T_obj_est", np.eye(4)), dtype=float)
        T_world_pregrasp = T_world_est @ T_obj_pregrasp
        T_world_grasp = T_world_est @ T_obj_grasp
        state = hand.spawn(world, T_world_pregrasp)
        hand.open(world, state, p["grasp"]["preshape"] or None)
        if (
            world.penetration(state.body, obj) > PENETRATION_TOL
            or world.penetration(state.body, table) > PENETRATION_TOL
        ):
            return finish("collision at pregrasp", world)
        wait_fingers(world, hand, state, max_seconds=1.0)

        hold_only = bool(p.get("hold_only", False))

        def approach_guard() -> str | None:
            if hold_only:
                return "collision on approach" if world.contacts(state.body, table) else None
            T = world.body_pose(obj)
            pushed = np.linalg.norm(T[:3, 3] - T_world_obj[:3, 3])
            turned = _rotation_angle(T_world_obj[:3, :3].T @ T[:3, :3])
            if pushed > APPROACH_PUSH or turned > APPROACH_TURN:
                return "collision on approach"
            if world.contacts(state.body, table):
                return "collision on approach"
            return None

        reason = move_linear(
            world,
            hand,
            state,
            T_world_grasp,
            speed=APPROACH_SPEED,
            T_world_start=T_world_pregrasp,
            check=approach_guard,
            settle_steps=world.steps_for(0.05),
        )
        if reason is not None:
            return finish(reason, world)
        # A hand stopped short of the grasp (its palm resting on the object, say) would
        # grasp somewhere else than the pose being recorded.
        T_reached = hand.pose(world, state)
        far = np.linalg.norm(T_reached[:3, 3] - T_world_grasp[:3, 3]) > APPROACH_REACH
        if far and not hold_only:
            return finish("collision on approach", world)

        hand.close(world, state)
        wait_fingers(world, hand, state, max_seconds=1.5)
        fingers = set(world.joint_indices(state.body, hand.finger_joints))
        touching = {c.link_a for c in world.contacts(state.body, obj) if c.link_a in fingers}
        out["fingers_touching"] = len(touching)
        out["encoders"] = [float(v) for v in hand.encoders(world, state)]
        if not touching:
            return finish("no contact", world)

        T_hand_obj0 = inv(hand.pose(world, state)) @ world.body_pose(obj)
        z0 = world.body_pose(obj)[2, 3]

        def slip() -> tuple[float, float]:
            T_hand_obj = inv(hand.pose(world, state)) @ world.body_pose(obj)
            return (
                float(np.linalg.norm(T_hand_obj[:3, 3] - T_hand_obj0[:3, 3])),
                _rotation_angle(T_hand_obj0[:3, :3].T @ T_hand_obj[:3, :3]),
            )

        def hold_guard() -> str | None:
            if hold_only:  # judged once, after the hold
                return None
            moved, turned = slip()
            return "slipped" if moved > SLIP_LIMIT or turned > SLIP_TURN else None

        T_lifted = hand.pose(world, state)
        T_lifted[2, 3] += record.lift_height
        reason = move_linear(
            world,
            hand,
            state,
            T_lifted,
            speed=LIFT_SPEED,
            check=hold_guard,
            check_every=10,
            settle_steps=world.steps_for(record.hold_seconds),
        )
        moved, turned = slip()
        out["lift"] = round(float(world.body_pose(obj)[2, 3] - z0), 6)
        out["slip_mm"] = round(1000.0 * moved, 3)
        out["slip_rad"] = round(turned, 5)
        if hold_only:
            rise = float(world.body_pose(obj)[2, 3] - z0)
            touching_now = bool(world.contacts(state.body, obj))
            reason = None if held(touching_now, rise, record.lift_height) else "dropped"
        return finish(reason, world)
