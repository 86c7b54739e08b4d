"""Motions and judgements shared by the post-grasp task plugins (place, drop, insert).

Every function takes the task's scene dict, which ``manipcli.sim.postgrasp.task_trial``
fills before ``Task.execute`` with ``"object"`` (body id of the held object), ``"axis"``
(its ``manipcli.postgrasp.collect.ObjectAxis``), ``"axis_height"`` (m) and
``"settle_seconds"``.

Guarded moves stand in for the arm's wrist force sensing: the hand moves down in small
set-points and stops when the contact force between the held object (or the hand) and
the task's fixtures exceeds a threshold, as a force-guarded move of the real arm would.
The judgement functions read ground truth (allowed: they judge the outcome).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from manipcli.postgrasp.collect import T_world_hand_for_axis
from manipcli.transforms import inv


def transfer(world: Any, hand: Any, state: Any, scene: dict, p: np.ndarray, target: Any) -> None:
    """Put the hand where a_p starts: the line p vertical (down along +u(θ)), its foot
    point at ``target`` (3,). The transfer from the bin is a rigid teleport of hand and
    object (the arm's path is not simulated), then ``scene["settle_seconds"]`` of physics
    so the grasp settles under the new direction of gravity."""
    T_goal = T_world_hand_for_axis(np.asarray(p, float), scene["axis_height"], target)
    body = scene["object"]
    T_hand_obj = inv(hand.pose(world, state)) @ world.body_pose(body)
    world.set_body_pose(state.body, T_goal)
    world.set_body_pose(body, T_goal @ T_hand_obj)
    hand.move_to(world, state, T_goal)
    scene["T_start"] = T_goal
    world.step(world.steps_for(scene["settle_seconds"]))


def contact_force(world: Any, bodies: list[int], fixtures: list[int]) -> float:
    """Sum of normal forces (N) between any of ``bodies`` and any of ``fixtures``."""
    total = 0.0
    for a in bodies:
        for b in fixtures:
            total += sum(c.normal_force for c in world.contacts(a, b))
    return total


def guarded_move(
    world: Any,
    hand: Any,
    state: Any,
    scene: dict,
    delta: np.ndarray,
    *,
    speed: float,
    force: float,
    fixtures: list[int],
    check_every: int = 2,
) -> bool:
    """Move the hand's target by ``delta`` (3,) m at ``speed``; stop when the contact
    force on the object or hand from ``fixtures`` exceeds ``force`` N. True if it stopped
    on contact."""
    T0 = hand.pose(world, state) if "T_start" not in scene else scene["T_start"]
    delta = np.asarray(delta, dtype=float)
    n = world.steps_for(float(np.linalg.norm(delta)) / speed)
    bodies = [scene["object"], state.body]
    for i in range(1, n + 1):
        T = T0.copy()
        T[:3, 3] += delta * (i / n)
        hand.move_to(world, state, T)
        world.step()
        if i % check_every == 0 and contact_force(world, bodies, fixtures) > force:
            scene["T_stop"] = T
            return True
    scene["T_stop"] = T0.copy()
    scene["T_stop"][:3, 3] += delta
    return False


def lower_onto(
    world: Any,
    hand: Any,
    state: Any,
    scene: dict,
    p: np.ndarray,
    location: Any,
    surface: float,
    clearance: float,
    below: float,
    *,
    speed: float,
    force: float,
) -> bool:
    """Carry the object (axis as p says) over ``location`` (x, y), its lowest possible end
    ``clearance`` above the ``surface`` height, then lower it, force-guarded, until it is
    ``below`` under the surface at most; whether the guard tripped (``guarded_move``)."""
    r = reach(scene)
    x, y = location
    transfer(world, hand, state, scene, p, (x, y, surface + r + clearance))
    return guarded_move(
        world,
        hand,
        state,
        scene,
        np.array([0.0, 0.0, -(clearance + r + below)]),
        speed=speed,
        force=force,
        fixtures=scene["fixtures"],
    )


def release(
    world: Any,
    hand: Any,
    state: Any,
    scene: dict,
    *,
    retract: float,
    wait: float,
    loosen: float = 0.4,
    speed: float = 0.3,
) -> None:
    """Let go of the object without knocking it: loosen every finger by ``loosen`` rad
    (a preshape of the current encoder readings minus ``loosen``: fingers that open towards
    smaller angles, as the simple hand's do), slide the hand straight up by ``retract`` m at
    ``speed`` m/s (off the top of an object standing below it), open fully, then let the
    world run ``wait`` s."""
    from manipcli.sim.hand_motion import move_linear, wait_fingers

    q = hand.encoders(world, state)
    loose = {j: float(v) - loosen for j, v in zip(hand.finger_joints, q, strict=True)}
    hand.open(world, state, loose)
    wait_fingers(world, hand, state, max_seconds=0.3, speed_tol=0.05)
    T = hand.pose(world, state)
    up = T.copy()
    up[2, 3] += retract
    move_linear(world, hand, state, up, speed=speed, T_world_start=T)
    hand.open(world, state)
    world.step(world.steps_for(wait))


def reach(scene: dict) -> float:
    """How far below the foot point the object's lower end can be: its whole length, as
    the action does not know where along the axis the hand holds it (m)."""
    ax = scene["axis"]
    return float(ax.hi - ax.lo)


def axis_ends(world: Any, scene: dict) -> np.ndarray:
    """(2, 3) world points of the object's axis at its two ends (lo, hi)."""
    T = world.body_pose(scene["object"])
    ax = scene["axis"]
    c = T[:3, :3] @ np.asarray(ax.point) + T[:3, 3]
    d = T[:3, :3] @ np.asarray(ax.direction)
    return np.stack([c + ax.lo * d, c + ax.hi * d])


def tilt_from_vertical(world: Any, scene: dict) -> float:
    """Angle (rad) between the object's axis and the vertical."""
    T = world.body_pose(scene["object"])
    d = T[:3, :3] @ np.asarray(scene["axis"].direction)
    return float(math.acos(min(1.0, abs(float(d[2])))))


def add_box(world: Any, size: tuple, centre: tuple, color=(0.4, 0.5, 0.6, 1.0)) -> int:
    """A static box of full sizes ``size`` (3,) centred at ``centre`` (3,)."""
    T = np.eye(4)
    T[:3, 3] = centre
    return world.add_box(size, T, mass=0.0, color=color)


def plate_with_hole(
    world: Any, centre: tuple, outer: float, hole: float, thickness: float, top: float
) -> list[int]:
    """Four static boxes forming a square plate of side ``outer`` with a square hole of
    side ``hole`` at its centre, its top face at height ``top``; body ids."""
    x, y = centre
    z = top - thickness / 2
    side = (outer - hole) / 2
    off = hole / 2 + side / 2
    return [
        add_box(world, (outer, side, thickness), (x, y + off, z)),
        add_box(world, (outer, side, thickness), (x, y - off, z)),
        add_box(world, (side, hole, thickness), (x + off, y, z)),
        add_box(world, (side, hole, thickness), (x - off, y, z)),
    ]
