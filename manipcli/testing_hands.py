"""Conformance check for hand plugins: ``check_hand(MyHand)`` in a third-party test suite.

It simulates the hand in fresh ``World``s and raises ``AssertionError`` with a message
naming the first failed expectation:

1. class attributes: ``name``, a pydantic ``Config`` forbidding extra keys whose
   defaults validate, ``finger_joints``, ``max_opening`` > 0, ``finger_depth`` > 0;
2. ``spawn`` puts the hand frame where asked, it holds there against gravity, and
   ``move_to`` moves it to a new pose once the world steps;
3. opened then closed on nothing, every finger encoder moves monotonically towards its
   closed value and stops;
4. closed on a box 0.5 × ``max_opening`` wide placed between the fingers (at
   ``finger_depth``), the fingers stop on the box (touching it, not fully closed), and
   lifting the hand lifts the box;
5. ``encoders`` always returns finite values of shape ``(len(finger_joints),)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import BaseModel

from manipcli.config import SimConfig
from manipcli.transforms import T_from_xyz_rpy, inv, rpy_from_R

#: the pose the checks spawn the hand at: fingers pointing down, tilted and yawed a bit
_T_SPAWN = T_from_xyz_rpy([0.10, -0.20, 0.50], [np.pi - 0.2, 0.15, 0.7])
_POS_TOL = 0.002  # m
_ROT_TOL = 0.02  # rad


def _fail(hand_cls: type, message: str) -> AssertionError:
    return AssertionError(f"check_hand({hand_cls.__name__}): {message}")


def _pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """Translation (m) and rotation angle (rad) between two poses."""
    dT = inv(T_a) @ T_b
    cos = np.clip((np.trace(dT[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.linalg.norm(dT[:3, 3])), float(np.arccos(cos))


def _check_attributes(hand_cls: type) -> Any:
    from manipcli.extension_points import Hand

    if not (isinstance(hand_cls, type) and issubclass(hand_cls, Hand)):
        raise _fail(hand_cls, "is not a subclass of manipcli.extension_points.Hand")
    if not isinstance(hand_cls.name, str) or not hand_cls.name:
        raise _fail(hand_cls, "class attribute `name` must be a non-empty string")
    config_cls = hand_cls.Config
    if not (isinstance(config_cls, type) and issubclass(config_cls, BaseModel)):
        raise _fail(hand_cls, "`Config` must be a pydantic BaseModel subclass")
    if config_cls.model_config.get("extra") != "forbid":
        raise _fail(
            hand_cls, "`Config` must forbid extra keys: model_config = ConfigDict(extra='forbid')"
        )
    try:
        config = config_cls()
        config_cls.model_validate(config.model_dump())
    except Exception as exc:  # noqa: BLE001 - any failure means the defaults are unusable
        raise _fail(hand_cls, f"`Config()` defaults do not validate ({exc})") from None
    joints = hand_cls.finger_joints
    if (
        not isinstance(joints, tuple | list)
        or not joints
        or not all(isinstance(j, str) and j for j in joints)
    ):
        raise _fail(hand_cls, "`finger_joints` must be a non-empty tuple of joint names")
    if len(set(joints)) != len(joints):
        raise _fail(hand_cls, "`finger_joints` has duplicate names")
    for attr in ("max_opening", "finger_depth"):
        value = getattr(hand_cls, attr)
        if not isinstance(value, int | float) or not np.isfinite(value) or value <= 0:
            raise _fail(hand_cls, f"`{attr}` must be a finite number > 0 (m), got {value!r}")
    if hand_cls.max_opening > 0.5 or hand_cls.finger_depth > 0.5:
        raise _fail(
            hand_cls, "`max_opening` and `finger_depth` are in metres; got values over 0.5 m"
        )
    try:
        hand = hand_cls(config)
    except Exception as exc:  # noqa: BLE001
        raise _fail(hand_cls, f"cannot be constructed with its default Config ({exc})") from None
    return hand


def _encoders(hand_cls: type, hand: Any, world: Any, state: Any) -> np.ndarray:
    e = np.asarray(hand.encoders(world, state), dtype=float)
    if e.shape != (len(hand_cls.finger_joints),):
        raise _fail(
            hand_cls, f"encoders() has shape {e.shape}, expected ({len(hand_cls.finger_joints)},)"
        )
    if not np.all(np.isfinite(e)):
        raise _fail(hand_cls, f"encoders() returned non-finite values {e}")
    return e


def _record_fingers(
    hand_cls: type, hand: Any, world: Any, state: Any, seconds: float
) -> np.ndarray:
    """(n, len(finger_joints)) encoder readings, one per step for ``seconds``."""
    out = []
    for _ in range(world.steps_for(seconds)):
        world.step()
        out.append(_encoders(hand_cls, hand, world, state))
    return np.array(out)


def _check_pose_and_move(hand_cls: type, hand: Any, sim_config: SimConfig) -> None:
    from manipcli.sim.world import World

    with World(sim_config) as world:
        state = hand.spawn(world, _T_SPAWN)
        dp, dr = _pose_error(_T_SPAWN, hand.pose(world, state))
        if dp > _POS_TOL or dr > _ROT_TOL:
            raise _fail(hand_cls, f"pose() after spawn is {dp * 1000:.1f} mm / {dr:.3f} rad off")
        _encoders(hand_cls, hand, world, state)
        world.step(world.steps_for(0.5))
        dp, dr = _pose_error(_T_SPAWN, hand.pose(world, state))
        if dp > _POS_TOL or dr > _ROT_TOL:
            raise _fail(
                hand_cls,
                f"the hand does not hold its pose: {dp * 1000:.1f} mm / {dr:.3f} rad off "
                "after 0.5 s",
            )
        T_goal = _T_SPAWN @ T_from_xyz_rpy([0.03, -0.02, 0.04], [0.1, -0.15, 0.2])
        hand.move_to(world, state, T_goal)
        world.step(world.steps_for(1.0))
        dp, dr = _pose_error(T_goal, hand.pose(world, state))
        if dp > _POS_TOL or dr > _ROT_TOL:
            raise _fail(
                hand_cls,
                f"move_to does not reach its target: {dp * 1000:.1f} mm / {dr:.3f} rad off "
                "after 1 s",
            )


def _check_close_on_nothing(hand_cls: type, hand: Any, sim_config: SimConfig) -> tuple:
    from manipcli.sim.world import World

    with World(sim_config) as world:
        state = hand.spawn(world, _T_SPAWN)
        hand.open(world, state)
        world.step(world.steps_for(1.0))
        e_open = _encoders(hand_cls, hand, world, state)
        hand.close(world, state)
        trace = _record_fingers(hand_cls, hand, world, state, 2.0)
    e_closed = trace[-1]
    span = np.abs(e_closed - e_open)
    if np.max(span) < 1e-3:
        raise _fail(hand_cls, f"close() did not move the fingers (encoders {e_open} -> {e_closed})")
    direction = np.sign(e_closed - e_open)
    steps = np.diff(np.vstack([e_open, trace]), axis=0) * direction
    tol = 1e-4 + 0.01 * span
    worst = int(np.argmin(np.min(steps + tol, axis=1)))
    if np.any(steps < -tol):
        raise _fail(
            hand_cls,
            f"closing on nothing is not monotonic: step {worst} moves the fingers back "
            f"({steps[worst] * direction})",
        )
    tail = trace[-max(1, round(0.2 / sim_config.timestep)) :]
    if np.max(np.ptp(tail, axis=0)) > _still_tol(float(np.linalg.norm(span))):
        raise _fail(hand_cls, "the fingers still move 2 s after close() on nothing")
    return e_open, e_closed


def _still_tol(span: float) -> float:
    """Largest encoder change over 0.2 s of fingers that count as stopped.

    Contacts under the grasp force jitter by a fraction of a millimetre in pybullet;
    moving fingers cover centimetres in 0.2 s.
    """
    return max(5e-4, 0.02 * span)


def _check_close_on_box(
    hand_cls: type, hand: Any, sim_config: SimConfig, e_open: np.ndarray, e_empty: np.ndarray
) -> None:
    from manipcli.sim.world import World

    width = 0.5 * hand_cls.max_opening
    size = [width, width, min(width, hand_cls.finger_depth)]  # x, y (closing), z (approach)
    T_world_box = _T_SPAWN @ T_from_xyz_rpy([0.0, 0.0, hand_cls.finger_depth])
    with World(sim_config) as world:
        state = hand.spawn(world, _T_SPAWN)
        hand.open(world, state)
        world.step(world.steps_for(0.5))
        box = world.add_box(size, T_world_box, mass=0.1)
        if world.penetration(state.body, box, 0.0) > 1e-3:
            raise _fail(
                hand_cls,
                f"the open hand overlaps a {width:.3f} m box placed at finger_depth between the "
                "fingers: check max_opening and finger_depth",
            )
        # held in place while the fingers close, softly, so that it can centre itself
        hold = world.add_fixed_constraint(box, T_world_box, 20.0)
        hand.close(world, state)
        trace = _record_fingers(hand_cls, hand, world, state, 2.0)
        e_box = trace[-1]
        if not world.contacts(state.body, box):
            raise _fail(hand_cls, "closed on a box between the fingers, the hand does not touch it")
        empty_span = np.linalg.norm(e_empty - e_open)
        if np.linalg.norm(e_box - e_empty) < 0.2 * empty_span:
            raise _fail(
                hand_cls,
                f"closed on a box, the encoders read {e_box}, as if closed on nothing ({e_empty})",
            )
        if np.max(np.ptp(trace[-world.steps_for(0.2) :], axis=0)) > _still_tol(span=empty_span):
            raise _fail(hand_cls, "the fingers keep moving 2 s after closing on a box")
        world.remove_constraint(hold)
        world.step(world.steps_for(0.2))
        z0 = world.body_pose(box)[2, 3]
        lift = 0.10
        start = hand.pose(world, state)
        for k in range(1, world.steps_for(0.5) + 1):
            T = start.copy()
            T[2, 3] += lift * min(1.0, k / world.steps_for(0.4))
            hand.move_to(world, state, T)
            world.step()
        world.step(world.steps_for(0.5))
        rise = world.body_pose(box)[2, 3] - z0
        if rise < 0.8 * lift:
            raise _fail(
                hand_cls,
                f"lifting the hand by {lift:.2f} m lifted the grasped box by only {rise:.3f} m",
            )
        _encoders(hand_cls, hand, world, state)
        angles = rpy_from_R(world.body_pose(box)[:3, :3])
        if not np.all(np.isfinite(angles)):
            raise _fail(hand_cls, "the lifted box's pose is not finite")


def check_hand(hand_cls: type, *, sim_config: SimConfig | None = None) -> None:
    """Raise ``AssertionError`` unless ``hand_cls`` behaves as a manip ``Hand`` must.

    Runs in a few seconds of wall time (about 6 s of simulated time).
    """
    sim_config = sim_config if sim_config is not None else SimConfig()
    hand = _check_attributes(hand_cls)
    _check_pose_and_move(hand_cls, hand, sim_config)
    e_open, e_empty = _check_close_on_nothing(hand_cls, hand, sim_config)
    _check_close_on_box(hand_cls, hand, sim_config, e_open, e_empty)
