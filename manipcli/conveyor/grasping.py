"""Grasp selection (section IV-A): predicted arrival, chase-grasp filter, IK feasibility, X_pg.

From a track (planar pose and velocity of an object on the belt) and an arm's workspace
centre, ``predict_arrival`` gives t_pred and the predicted object pose x_pred. Every
grasp of the object's database (``manipcli.grasps.database``; copies turned by the
object's rotational symmetry, since the estimated yaw of a symmetric object is only
known modulo its period) is put at x_pred; ``feasible_grasps`` keeps the tuples that
are not *chase* grasps (approach within ``chase_angle`` of the object's velocity) and
that do not put a finger in the moving object's path (closing axis along the
velocity), and whose pregrasp and grasp both have a collision-free IK solution for the arm, with the
postgrasp chosen as the highest kinematically feasible lift (the paper's rule).
The whole set goes to the planner as a goal set.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from manipcli.grasps.database import Grasp
from manipcli.transforms import T_planar, rot_z

#: how long (s) grasp selection may go on past its deadline for a preferred tuple when
#: it has only others (ARA*'s longer planning limit leaves its grasp selection no time
#: at all: it kept the first tuple solved, for the shoe a descent that could not follow)
PREFER_GRACE = 0.15


@dataclass(frozen=True)
class Arrival:
    """When and where the object will be at the workspace centre.

    ``t_pred`` (s, None for a static object: pick at once); ``x``, ``y``, ``yaw`` the
    predicted planar pose; ``velocity`` (2,) m/s.
    """

    t_pred: float | None
    x: float
    y: float
    yaw: float
    velocity: np.ndarray

    def T_world_obj(self, z: float) -> np.ndarray:
        return T_planar(self.x, self.y, self.yaw, z)


@dataclass
class GraspTuple:
    """One feasible pregrasp–grasp tuple: world poses and the arm's joints at each.

    ``T_*``: (4, 4) hand poses; ``q_*``: (7,) joints; ``lift``: (3,) the chosen lift.
    """

    grasp: Grasp
    turn: float  # symmetry rotation applied about the object's vertical (rad)
    T_pregrasp: np.ndarray
    T_grasp: np.ndarray
    T_postgrasp: np.ndarray
    q_pregrasp: np.ndarray
    q_grasp: np.ndarray
    q_postgrasp: np.ndarray
    #: seconds of the object's motion the pregrasp was moved upstream by (``follow_pregrasp``)
    lead: float = 0.0


def predict_arrival(
    x: float,
    y: float,
    yaw: float,
    vx: float,
    vy: float,
    t: float,
    centre: np.ndarray,
    min_speed: float = 0.02,
    direction: np.ndarray | None = None,
) -> Arrival:
    """Arrival of an object at (x, y, yaw) moving at (vx, vy) at time t, at ``centre`` (2+,).

    Constant velocity: t_pred is when the object's position, projected on its direction
    of motion, passes the centre; slower than ``min_speed`` counts as static
    (t_pred None, the pose as it is). A negative lead (already past) gives t_pred < t.
    ``direction`` (2,): the belt's direction; when given, only the velocity along it is
    used (objects on a belt do not drift sideways; a young track's lateral velocity is
    mostly noise, and over a 3 s horizon 1 cm/s of it is 3 cm of error).
    """
    v = np.array([vx, vy], dtype=float)
    if direction is not None:
        d = np.asarray(direction, dtype=float)[:2]
        d = d / np.linalg.norm(d)
        v = float(v @ d) * d
    speed = float(np.linalg.norm(v))
    if speed < min_speed:  # static: no motion to chase or to block
        return Arrival(None, float(x), float(y), float(yaw), np.zeros(2))
    u = v / speed
    s = float(np.dot(np.asarray(centre[:2], dtype=float) - (x, y), u))
    dt = s / speed
    return Arrival(t + dt, float(x + v[0] * dt), float(y + v[1] * dt), float(yaw), v)


def symmetry_turns(symmetry_order: int, copies_for_cinf: int = 8) -> list[float]:
    """Rotations about the object's vertical that leave it unchanged (one per copy)."""
    n = copies_for_cinf if symmetry_order == 0 else max(1, int(symmetry_order))
    return [2.0 * math.pi * k / n for k in range(n)]


def is_chase(
    T_pregrasp: np.ndarray, T_grasp: np.ndarray, velocity: np.ndarray, angle: float
) -> bool:
    """Whether the pregrasp→grasp motion runs within ``angle`` (rad) of the object's velocity."""
    v = np.asarray(velocity, dtype=float)[:2]
    speed = float(np.linalg.norm(v))
    if speed < 1e-6:
        return False
    d = (T_grasp[:3, 3] - T_pregrasp[:3, 3])[:2]
    n = float(np.linalg.norm(d))
    if n < 1e-6:  # a vertical approach does not chase
        return False
    return float(np.dot(d / n, v / speed)) > math.cos(angle)


def blocks_path(T_grasp: np.ndarray, velocity: np.ndarray, limit: float = 0.9) -> bool:
    """Whether the fingers' closing axis (hand y) runs along the object's velocity.

    Then one finger stands in the moving object's path as the hand arrives: the object
    runs into it before it is between the fingers. ``limit``: |cos| above which the
    tuple is rejected.
    """
    v = np.asarray(velocity, dtype=float)[:2]
    speed = float(np.linalg.norm(v))
    if speed < 1e-6:
        return False
    y = T_grasp[:3, 1]
    return abs(float(y[:2] @ (v / speed))) > limit


def head_on(T_pregrasp: np.ndarray, T_grasp: np.ndarray, velocity: np.ndarray) -> float:
    """Cosine between the approach and the object's oncoming motion (1: head on; 0 static)."""
    v = np.asarray(velocity, dtype=float)[:2]
    speed = float(np.linalg.norm(v))
    d = T_grasp[:3, 3] - T_pregrasp[:3, 3]
    n = float(np.linalg.norm(d))
    if speed < 1e-6 or n < 1e-9:
        return 0.0
    return float(-(d[:2] / n) @ (v / speed))


def descends(T_pregrasp: np.ndarray, T_grasp: np.ndarray, limit: float = 0.5) -> bool:
    """Whether the pregrasp → grasp motion points downwards (more than ``limit`` of it)."""
    d = T_grasp[:3, 3] - T_pregrasp[:3, 3]
    n = float(np.linalg.norm(d))
    return n > 1e-9 and float(d[2]) / n < -limit


def follow_pregrasp(T_pregrasp: np.ndarray, velocity: np.ndarray, lead: float) -> np.ndarray:
    """The pregrasp moved back along the object's motion by ``lead`` seconds of it: where
    the object-fixed pregrasp is ``lead`` before the object reaches its predicted pose."""
    T = np.array(T_pregrasp, dtype=float, copy=True)
    T[:2, 3] -= np.asarray(velocity, dtype=float)[:2] * float(lead)
    return T


def candidate_poses(
    grasps: Sequence[Grasp], T_world_obj: np.ndarray, turns: Sequence[float]
) -> list[tuple[Grasp, float, np.ndarray, np.ndarray]]:
    """Every (grasp, turn, T_world_pregrasp, T_world_grasp) of the grasps at the object pose."""
    out = []
    for g in grasps:
        for turn in turns:
            T_obj = np.asarray(T_world_obj) @ _turn(turn)
            out.append((g, turn, T_obj @ g.T_obj_pregrasp, T_obj @ g.T_obj_grasp))
    return out


def _turn(a: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rot_z(a)
    return T


def feasible_grasps(
    candidates: Sequence[tuple[Grasp, float, np.ndarray, np.ndarray]],
    velocity: np.ndarray,
    ik: Callable[[np.ndarray, np.ndarray], np.ndarray | None],
    q_wait: np.ndarray,
    chase_angle: float,
    max_tuples: int = 24,
    duration: Callable[[np.ndarray, np.ndarray], float] | None = None,
    prefer: Callable[[GraspTuple], bool] | None = None,
    deadline: float | None = None,
) -> tuple[list[GraspTuple], dict[str, int]]:
    """X_pg: the tuples passing the chase filter and IK (pregrasp, grasp, a postgrasp lift).

    ``ik(T_world_hand, q_seed) -> q or None`` must already reject configurations in
    collision. The pregrasp is solved from the waiting configuration, the grasp from the
    pregrasp (so the grasp motion is short), the lifts from the grasp, highest first.
    Returns the tuples and counts of rejections by reason.

    ``duration(q_pregrasp, q_grasp) -> s``: the timed pregrasp → grasp motion. Given, a
    descending approach to a moving object *follows* it: the pregrasp is put where the
    object's pregrasp will be when the grasp motion starts (``follow_pregrasp``), so the
    hand comes down on the part it grasps instead of on the part that is under the grasp
    pose while the object is still upstream.

    ``prefer(tuple) -> bool``: when given, up to ``max_tuples`` preferred tuples are
    collected (at most twice as many tuples are solved) and returned if there is one;
    otherwise the first ``max_tuples`` feasible ones. ``counts["preferred"]`` says how many.

    ``deadline`` (``time.perf_counter()`` seconds): once passed, no further candidate is
    solved if a tuple has been found (the belt does not wait; ``counts["stopped"]``);
    with ``prefer``, if a preferred one has been found, or ``PREFER_GRACE`` later.
    """
    import time

    counts = {"candidates": len(candidates), "chase": 0, "blocked": 0, "ik": 0, "feasible": 0}
    out: list[GraspTuple] = []
    preferred: list[GraspTuple] = []
    for g, turn, T_pre, T_grasp in candidates:
        if len(preferred) >= max_tuples or len(out) >= (
            max_tuples if prefer is None else 2 * max_tuples
        ):
            break
        # with a preference, only once a preferred tuple is found, or a grace later
        now = time.perf_counter()
        if (
            deadline is not None
            and out
            and now > deadline
            and (prefer is None or preferred or now > deadline + PREFER_GRACE)
        ):
            counts["stopped"] = 1
            break
        if is_chase(T_pre, T_grasp, velocity, chase_angle):
            counts["chase"] += 1
            continue
        if blocks_path(T_grasp, velocity):
            counts["blocked"] += 1
            continue
        if T_pre[2, 2] > 0.5:  # approaching from below the hand's horizon: not on a belt
            counts["ik"] += 1
            continue
        q_pre = ik(T_pre, q_wait)
        q_grasp = None if q_pre is None else ik(T_grasp, q_pre)
        lead = 0.0
        if duration is not None and q_grasp is not None and descends(T_pre, T_grasp):
            T_still = T_pre
            for _ in range(2):  # the lead changes the motion's duration a little
                d = duration(q_pre, q_grasp)
                T_f = follow_pregrasp(T_still, velocity, d)
                q_f = ik(T_f, q_pre)
                if q_f is None:
                    break
                T_pre, q_pre, lead = T_f, q_f, d
        if q_pre is None or q_grasp is None or np.max(np.abs(q_grasp - q_pre)) > 1.2:
            counts["ik"] += 1
            continue
        post = None
        lifts = np.asarray(g.postgrasp_lifts, dtype=float).reshape(-1, 3)
        for lift in lifts[np.argsort(-lifts[:, 2])]:
            T_post = T_grasp.copy()
            T_post[:3, 3] += lift
            q_post = ik(T_post, q_grasp)
            if q_post is not None:
                post = (T_post, q_post)
                break
        if post is None:
            counts["ik"] += 1
            continue
        t = GraspTuple(g, turn, T_pre, T_grasp, post[0], q_pre, q_grasp, post[1], lead)
        out.append(t)
        if prefer is not None and prefer(t):
            preferred.append(t)
    counts["feasible"] = len(out)
    if prefer is None:
        return out[:max_tuples], counts
    counts["preferred"] = len(preferred)
    return (preferred or out)[:max_tuples], counts
