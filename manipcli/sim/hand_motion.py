"""Driving any ``Hand`` in a ``World``: straight-line moves and waiting for the fingers.

These helpers only use the ``Hand`` interface (``move_to``, ``finger_joints``) and the
world's joint readings, so they work for third-party hands too.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from manipcli.extension_points import Hand, HandState
from manipcli.sim.world import World


def interpolate_poses(T_a: np.ndarray, T_b: np.ndarray, n: int) -> np.ndarray:
    """(n, 4, 4) poses from ``T_a`` (excluded) to ``T_b`` (included): lerp and slerp."""
    s = np.arange(1, n + 1) / n
    rots = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T_a[:3, :3], T_b[:3, :3]])))(s)
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, :3] = rots.as_matrix()
    out[:, :3, 3] = (1.0 - s)[:, None] * T_a[:3, 3] + s[:, None] * T_b[:3, 3]
    return out


def move_linear(
    world: World,
    hand: Hand,
    state: HandState,
    T_world_goal: np.ndarray,
    *,
    speed: float = 0.2,
    angular_speed: float = 1.5,
    T_world_start: np.ndarray | None = None,
    check: Callable[[], str | None] | None = None,
    check_every: int = 4,
    settle_steps: int = 0,
) -> str | None:
    """Move the hand's target along a straight line (and a slerp) to ``T_world_goal``.

    The target advances at ``speed`` m/s and ``angular_speed`` rad/s, one set-point per
    timestep. ``check()`` runs every ``check_every`` steps; a non-None answer (a reason)
    stops the move there and is returned. ``settle_steps`` extra steps at the goal let
    the drive catch up. ``T_world_start`` defaults to the hand's current pose.
    """
    T_a = hand.pose(world, state) if T_world_start is None else np.asarray(T_world_start)
    distance = float(np.linalg.norm(T_world_goal[:3, 3] - T_a[:3, 3]))
    angle = float(Rotation.from_matrix(T_a[:3, :3].T @ T_world_goal[:3, :3]).magnitude())
    seconds = max(distance / speed, angle / angular_speed)
    n = world.steps_for(seconds)
    for i, T in enumerate(interpolate_poses(T_a, np.asarray(T_world_goal), n)):
        hand.move_to(world, state, T)
        world.step()
        if check is not None and (i + 1) % check_every == 0:
            reason = check()
            if reason is not None:
                return reason
    for i in range(settle_steps):
        world.step()
        if check is not None and (i + 1) % check_every == 0:
            reason = check()
            if reason is not None:
                return reason
    return None


def wait_fingers(
    world: World,
    hand: Hand,
    state: HandState,
    *,
    max_seconds: float = 1.5,
    speed_tol: float = 2e-3,
    still_seconds: float = 0.05,
    min_seconds: float = 0.02,
) -> bool:
    """Step until every finger joint moves slower than ``speed_tol`` for ``still_seconds``.

    Returns True when the fingers stopped, False after ``max_seconds`` without stopping.
    Joint speeds come from the simulator (this is the controller's motion-done test,
    not a sensor reading).
    """
    joints = world.joint_indices(state.body, hand.finger_joints)
    still_needed = world.steps_for(still_seconds)
    min_steps = world.steps_for(min_seconds)
    still = 0
    for i in range(world.steps_for(max_seconds)):
        world.step()
        moving = np.max(np.abs(world.joint_velocities(state.body, joints))) > speed_tol
        still = 0 if moving else still + 1
        if still >= still_needed and i + 1 >= min_steps:
            return True
    return False


def wait_encoders(
    world: World,
    hand: Hand,
    state: HandState,
    *,
    max_seconds: float,
    tol: float,
    window: float = 0.05,
) -> bool:
    """Step until no finger encoder has moved by more than ``tol`` rad over the last
    ``window`` s: the motion-done test of a controller that reads encoders (positions),
    unlike ``wait_fingers``'s instantaneous joint speeds, which a finger squeezing an
    object keeps above any small threshold by its jitter. True when the fingers stopped,
    False after ``max_seconds``.
    """
    joints = world.joint_indices(state.body, hand.finger_joints)
    lag = world.steps_for(window)
    history = [world.joint_positions(state.body, joints)]
    for _ in range(world.steps_for(max_seconds)):
        world.step()
        history.append(world.joint_positions(state.body, joints))
        if len(history) > lag:
            if np.max(np.abs(history[-1] - history[-1 - lag])) <= tol:
                return True
            del history[0]
    return False
