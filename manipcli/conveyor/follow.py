"""A grasp motion that moves with the belt (an addition to section IV-C).

The paper's grasp trajectory is timed rest to rest: the hand stops at the grasp pose as
the object arrives there. For a *descending* (top-down) grasp of a moving object that
is the wrong motion. Relative to the object, a rest-to-rest descent whose progress is an
S-curve strays along the belt mid-way, and at the end the object slides into the
stationary hand at the belt's speed while the last centimetres of the descent creep:
the final approach, in the object's frame, is nearly horizontal, and a finger that has
to come down beside a part (a shoe's collar, a basket's handle, a spritzer's head) lands
on it instead. The fingers then close on an object still sliding through them.

``follow_grasp`` builds the grasp motion in the object's frame instead, and adds the
belt's motion to it in world space:

- descent (``0 ≤ τ ≤ D``): in the object's frame, the straight line from the pregrasp to
  the grasp with a minimum-jerk (quintic) progress; in world space, plus the object's
  motion ``v·(τ − D)`` (v the predicted velocity, the grasp pose being where the object
  is at t_pred), plus a blend ``e(τ)`` that lets the hand, at rest at the pregrasp, take
  up the belt's velocity over the first ``T_e = β·D``: the hand's world velocity is
  ``v·b(τ/T_e) + (straight-line part)`` with ``b`` a smoothstep from 0 to 1. After
  ``T_e`` the hand is exactly on the object-fixed line; at the grasp it moves with the
  object (relative velocity and acceleration zero).
- hold (``D ≤ τ ≤ D + H``): the hand stays at the object-fixed grasp pose, moving with
  the belt, while the fingers close (the paper's "closing while approaching" ends in a
  hand that keeps up with the object).
- lift (``D + H ≤ τ ≤ D + H + L``): to the planned postgrasp pose (the grasp pose at
  t_pred plus the lift, the pose grasp selection solved and judged, e.g. for the base
  turn to the bin), the belt's velocity decaying to zero (smoothstep) over it and a
  quintic progress taking the hand from where that leaves it to the postgrasp.

Where the hand waits: the blend starts the hand ``v·T_e/2`` downstream of the object's
pregrasp, so the world pregrasp is the object's pregrasp at t_pred moved upstream by
``v·(D − T_e/2)``. Grasp selection puts it there before the timing is known
(``manipcli.conveyor.grasping.follow_pregrasp`` with a ``lead`` c, the rest-to-rest
descent's duration); here D and β are chosen so that ``D − β·D/2 = c``: ``D = c/(1 − β/2)``,
β chosen so that every joint stays within the Panda's velocity, acceleration and jerk
limits (``follow_grasp``).

Joints: the hand pose is solved by damped least squares at knots every ``KNOT_DT`` along
τ, each from the previous knot (so the redundant joint moves as little as the motion
needs), and the joints follow a cubic spline in time through the knots, at rest at both
ends. The spline, not the knots, is what the arm follows, so the checks sample it:
joint limits and the Panda's velocity/acceleration/jerk limits (jerk exactly, a cubic's
third derivative is constant between knots), the hand within ``MAX_DEVIATION`` of its
Cartesian path, and collision-free in the given model.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from manipcli.conveyor import panda
from manipcli.conveyor.timing import TimedTrajectory, limits

#: how long the hand moves with the object at the grasp pose while the fingers close (s)
GRASP_HOLD = 0.2
#: spacing of the IK knots along the motion (s)
KNOT_DT = 0.04
#: the blend fraction β of the first motion tried (a shorter descent than most need)
BETA_START = 0.35
#: at most this many motions are solved (each rescaled from the last one's limits)
MARCHES = 4
#: the followed descent and lift take about this much longer than rest-to-rest ones
#: (measured: descent 1.1–1.35 ×, lift back to the postgrasp 1.1–1.45 ×)
STRETCH = (1.2, 1.3)
#: how far the followed hand may stray from its Cartesian path between knots (m)
MAX_DEVIATION = 0.001


def smoothstep(u: np.ndarray) -> np.ndarray:
    """3u² − 2u³ on [0, 1] (clamped): 0 → 1 with zero slope at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def quintic(u: np.ndarray) -> np.ndarray:
    """The minimum-jerk progress 10u³ − 15u⁴ + 6u⁵ on [0, 1] (clamped)."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))


def _still_to_go(u: np.ndarray) -> np.ndarray:
    """∫_u^1 (1 − smoothstep(w)) dw = 1/2 − u + u³ − u⁴/2 on [0, 1] (clamped)."""
    u = np.clip(u, 0.0, 1.0)
    return 0.5 - u + u**3 - 0.5 * u**4


def hand_positions(
    tau: np.ndarray,
    P: np.ndarray,
    G: np.ndarray,
    lift: np.ndarray,
    velocity: np.ndarray,
    D: float,
    T_e: float,
    H: float,
    L: float,
) -> np.ndarray:
    """(k, 3) world hand positions at times ``tau`` (k,) from the start of the motion.

    ``P``, ``G`` (3,): the object-fixed pregrasp and grasp positions where the object is
    at the grasp time τ = D; ``lift`` (3,) the postgrasp lift; ``velocity`` (2,) or (3,)
    the object's velocity (m/s); D, T_e, H, L as in the module docstring (s).
    """
    tau = np.asarray(tau, dtype=float)[:, None]
    v = np.zeros(3)
    v[: len(velocity[:3])] = np.asarray(velocity, dtype=float)[:3]
    v[2] = 0.0
    P, G, lift = (np.asarray(a, dtype=float) for a in (P, G, lift))
    s = quintic(tau / D)
    descent = G + (1.0 - s) * (P - G) + v * (tau - D) + v * T_e * _still_to_go(tau / T_e)
    w = (tau - D - H) / L
    drift = v * H + v * L * (0.5 - _still_to_go(w))  # the belt's velocity decaying
    after = G + drift + quintic(w) * (lift - v * (H + 0.5 * L))
    return np.where(tau <= D + H, descent, after)


class _Window:
    """The part [t0, t0 + duration] of a joint spline q(τ), as a trajectory segment
    (``duration``, ``at_time`` → position, velocity, acceleration)."""

    def __init__(self, spline: CubicSpline, t0: float, duration: float) -> None:
        self.spline = spline
        self.t0 = float(t0)
        self.duration = float(duration)

    def at_time(self, t: float):
        t = self.t0 + min(max(float(t), 0.0), self.duration)
        return self.spline(t), self.spline(t, 1), self.spline(t, 2)


def _march(
    targets: np.ndarray, R: np.ndarray, q0: np.ndarray, T_world_base: np.ndarray
) -> np.ndarray | None:
    """(k, 7) joints putting the hand at each of ``targets`` (k, 3) with rotation R,
    each solved from the previous one, or None if one has no solution. Seeded with the
    previous solution itself (not extrapolated), the damped least-squares steps are the
    smallest joint motion that moves the hand: the redundant joint does not drift."""
    out = np.empty((len(targets), panda.N_JOINTS))
    q = np.asarray(q0, dtype=float)
    T = np.eye(4)
    T[:3, :3] = R
    for i, p in enumerate(targets):
        T[:3, 3] = p
        q = panda.ik(T, q, T_world_base, tol_position=1e-5, tol_rotation=1e-4, max_iterations=30)
        if q is None:
            return None
        out[i] = q
    return out


def limit_ratio(spline: CubicSpline, t0: float, t1: float, speed_scale: float) -> float:
    """Largest ratio, over the joints and the part [t0, t1] of ``spline``, of |q̇|, |q̈|,
    |q⃛| to the Panda's limits × ``speed_scale`` (≤ 1: within them)."""
    vmax, amax, jmax = limits(speed_scale)
    t = np.append(np.arange(t0, t1, 0.002), t1)
    r_v = np.max(np.abs(spline(t, 1)) / vmax)
    r_a = np.max(np.abs(spline(t, 2)) / amax)
    x = spline.x
    mid = 0.5 * (x[:-1] + x[1:])
    mid = mid[(mid >= t0) & (mid <= t1)]
    r_j = np.max(np.abs(spline(mid, 3)) / jmax) if len(mid) else 0.0
    return float(max(r_v, r_a, r_j))


def follow_grasp(
    T_world_base: np.ndarray,
    q_pregrasp: np.ndarray,
    T_pregrasp: np.ndarray,
    T_grasp: np.ndarray,
    lift: np.ndarray,
    velocity: np.ndarray,
    lead: float,
    lift_duration: float,
    valid: Callable[[np.ndarray], Any],
    speed_scale: float = 1.0,
    hold: float = GRASP_HOLD,
    descent_guess: float | None = None,
) -> tuple[TimedTrajectory | None, dict[str, Any]]:
    """The belt-following grasp motion (module docstring) as a ``TimedTrajectory`` of
    three segments (descent, hold, lift; ``time_at_waypoint(1)`` is the grasp, ``(2)``
    the start of the lift), and what was chosen (``D``, ``beta``, ``L`` in s, ``marches``);
    or None and the ``reason`` if no blend β ≤ 1 keeps the arm within its limits, on its
    path and collision-free, or the arm cannot reach a pose along it.

    ``T_pregrasp`` (4, 4): the world pregrasp where the arm waits (q_pregrasp there),
    moved upstream by ``lead`` seconds of ``velocity`` from the object's pregrasp at the
    grasp time; ``T_grasp`` (4, 4) the grasp pose there; ``lift`` (3,) world offset of
    the postgrasp; ``lift_duration`` and ``descent_guess`` (s) first guesses of the lift's
    and the descent's durations (``STRETCH`` × the rest-to-rest ones is close);
    ``valid``: a checker with ``batch(Q) -> (N,) bool`` (or a callable on one q).

    The durations: a first motion from the guesses (β = ``BETA_START`` without a descent
    guess, and at least that); the joints' largest ratio r
    to their limits (acceleration-bound: the motion's accelerations go as 1/duration²)
    rescales the descent and the lift by √r (a little more), and the motion is solved
    again, at most ``MARCHES`` times, until it is within the limits.
    """
    v = np.zeros(3)
    v[:2] = np.asarray(velocity, dtype=float)[:2]
    c = float(lead)
    G = np.asarray(T_grasp, dtype=float)[:3, 3]
    P = np.asarray(T_pregrasp, dtype=float)[:3, 3] + v * c  # the object-fixed pregrasp
    R = np.asarray(T_grasp, dtype=float)[:3, :3]
    if c <= 0.0 or np.linalg.norm(np.asarray(T_pregrasp, dtype=float)[:3, :3] - R) > 1e-3:
        return None, {"reason": "nothing to follow"}  # or an approach that turns the hand
    lift = np.asarray(lift, dtype=float)
    beta, L = BETA_START, float(lift_duration)
    if descent_guess is not None:
        beta = min(max(2.0 * (1.0 - c / float(descent_guess)), BETA_START), 1.0)
    for k in range(MARCHES):
        D = c / (1.0 - 0.5 * beta)
        T_e = beta * D
        end = D + hold + L
        tau = np.linspace(0.0, end, max(int(np.ceil(end / KNOT_DT)), 8) + 1)
        Q = _march(hand_positions(tau, P, G, lift, v, D, T_e, hold, L), R, q_pregrasp, T_world_base)
        if Q is None:
            return None, {"reason": "no IK along the motion", "marches": k + 1}
        spline = CubicSpline(tau, Q, bc_type=((1, np.zeros(7)), (1, np.zeros(7))), axis=0)
        r_d = limit_ratio(spline, 0.0, D + hold, speed_scale)
        r_l = limit_ratio(spline, D + hold, end, speed_scale)
        if r_d <= 1.0 and r_l <= 1.0:
            if not _on_path_and_valid(
                spline, tau, P, G, lift, v, D, T_e, hold, L, valid, T_world_base
            ):
                return None, {"reason": "off its path or in collision", "marches": k + 1}
            traj = TimedTrajectory(
                waypoints=np.array([spline(t) for t in (0.0, D, D + hold, end)]),
                segments=[
                    _Window(spline, 0.0, D),
                    _Window(spline, D, hold),
                    _Window(spline, D + hold, L),
                ],
                starts=np.array([0.0, D, D + hold]),
                duration=float(end),
            )
            return traj, {"D": float(D), "beta": float(beta), "L": float(L), "marches": k + 1}
        # rescale what exceeds its limits (3% more than the estimate; never shorter)
        if r_d > 1.0:
            D_new = D * 1.03 * np.sqrt(r_d)
            beta = 2.0 * (1.0 - c / D_new)
            if beta > 1.0 + 1e-9:
                if D >= 2.0 * c - 1e-9:  # noqa: SIM300 (D is the variable)
                    # even the slowest blend exceeds the limits
                    return None, {"reason": "beyond the limits", "marches": k + 1}
                beta = 1.0
        if r_l > 1.0:
            L *= 1.03 * np.sqrt(r_l)
    return None, {"reason": "beyond the limits", "marches": MARCHES}


def _on_path_and_valid(spline, tau, P, G, lift, v, D, T_e, H, L, valid, T_world_base) -> bool:
    """The spline between the knots: the hand within ``MAX_DEVIATION`` of its path, and
    every sampled configuration valid."""
    t = np.linspace(0.0, tau[-1], 4 * (len(tau) - 1) + 1)
    Q = spline(t)
    F = panda.link_frames_batch(Q, T_world_base)
    want = hand_positions(t, P, G, lift, v, D, T_e, H, L)
    if np.max(np.linalg.norm(F[:, 7, :3, 3] - want, axis=1)) > MAX_DEVIATION:
        return False
    batch = getattr(valid, "batch", None)
    ok = batch(Q) if batch is not None else np.array([bool(valid(q)) for q in Q])
    return bool(np.all(ok))
