"""Time-parameterization with ruckig (section IV-B, last step) and the pick timing test (IV-C).

``time_parameterize`` turns a (shortcut) joint path into a trajectory within the Panda's
published velocity, acceleration and jerk limits (``manipcli.conveyor.panda``), scaled by
``speed_scale``. Each segment is a rest-to-rest ruckig trajectory with *phase*
synchronisation: all joints share one normalised profile, so the motion stays on the
straight joint-space segment the planner checked for collisions (waypoints are not moved,
as in the paper). ruckig's intermediate-waypoint feature (ruckig pro, a cloud service) is
not used.

Passing through waypoints. Stopping at every waypoint is slow on a path of many short
segments (a hand line in the bin, a descent, a detour), so given a validity checker
``time_parameterize`` also times the path *through* its waypoints: where the path turns by
less than ``MAX_BLEND_TURN``, the arm follows a cubic spline through the waypoints with one
jerk-limited profile along it, bounded so that every joint stays within its limits (see
``_through``), stopping only at the sharper turns. The spline is not the chords the
planner checked, so the whole motion is sampled (every ``resolution`` rad, max-norm) and
checked with the checker; it is kept when it passes and is faster, the rest-to-rest
timing otherwise.

The paper's feasibility test and timing: a pick is feasible when
``t_pred > t_now + d_pregrasp + d_grasp``; the pregrasp trajectory runs at once, and the
grasp trajectory starts at ``t_pred - d_grasp`` so the hand reaches the grasp pose as the
object reaches the workspace centre.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from manipcli.conveyor import panda


@dataclass
class TimedTrajectory:
    """Consecutive rest-to-rest segments; ``duration`` in seconds.

    ``waypoints``: (m, 7) float; ``segments``: ruckig Trajectory objects, one per segment;
    ``starts``: (m-1,) start time of each segment.
    """

    waypoints: np.ndarray
    segments: list = field(default_factory=list)
    starts: np.ndarray = field(default_factory=lambda: np.zeros(0))
    duration: float = 0.0

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities (7,) at time ``t`` (clamped into [0, duration])."""
        if not self.segments:
            return self.waypoints[-1].copy(), np.zeros(self.waypoints.shape[1])
        t = min(max(t, 0.0), self.duration)
        k = int(np.searchsorted(self.starts, t, side="right")) - 1
        k = min(max(k, 0), len(self.segments) - 1)
        p, v, _ = self.segments[k].at_time(t - self.starts[k])
        return np.asarray(p, dtype=float), np.asarray(v, dtype=float)

    def sample_uniform(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Times (k,), positions (k, 7) and velocities (k, 7) every ``dt`` seconds, end included."""
        times = np.append(np.arange(0.0, self.duration, dt), self.duration)
        pv = [self.sample(float(t)) for t in times]
        return times, np.array([p for p, _ in pv]), np.array([v for _, v in pv])

    def time_at_waypoint(self, i: int) -> float:
        """Time at which waypoint ``i`` is reached."""
        if i <= 0:
            return 0.0
        return float(self.starts[i - 1] + self.segments[i - 1].duration)


def limits(speed_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Panda's (velocity, acceleration, jerk) limits scaled by ``speed_scale`` in (0, 1]."""
    s = float(speed_scale)
    return panda.MAX_VELOCITY * s, panda.MAX_ACCELERATION * s, panda.MAX_JERK * s


#: largest turn (rad, between consecutive joint-space segments) the arm moves through
#: without stopping
MAX_BLEND_TURN = np.deg2rad(30.0)


def time_parameterize(
    path: np.ndarray,
    speed_scale: float = 0.8,
    valid: Callable[[np.ndarray], Any] | None = None,
    resolution: float = 0.02,
) -> TimedTrajectory:
    """A ruckig trajectory through every waypoint of ``path`` (m, 7), stopping at each; or,
    given ``valid`` (a checker with ``batch(Q) -> (N,) bool``, or a callable on one
    configuration), moving through the waypoints where the checked motion allows it and
    is faster (see the module docstring)."""
    path = _dedup(np.asarray(path, dtype=float))
    rest = _rest_to_rest(path, speed_scale)
    if valid is None or len(path) < 3:
        return rest
    through = _through(path, speed_scale)
    if through is None or through.duration >= rest.duration - 1e-6:
        return rest
    if not trajectory_valid(through, valid, resolution):
        return rest
    return through


def trajectory_valid(
    traj: TimedTrajectory, valid: Callable[[np.ndarray], Any], resolution: float
) -> bool:
    """Whether ``traj``, sampled so that consecutive samples are at most ``resolution``
    apart (max-norm, rad), is valid everywhere."""
    dt = resolution / float(np.max(panda.MAX_VELOCITY))
    _, Q, _ = traj.sample_uniform(dt)
    batch = getattr(valid, "batch", None)
    if batch is not None:
        return bool(np.all(batch(Q)))
    return all(bool(valid(q)) for q in Q)


def _dedup(path: np.ndarray) -> np.ndarray:
    """``path`` without waypoints repeating the previous one."""
    keep = [0] + [i for i in range(1, len(path)) if np.max(np.abs(path[i] - path[i - 1])) > 1e-9]
    return path[keep]


def _ruckig(n: int, vmax, amax, jmax):
    """ruckig, a calculator and its input for rest-to-rest motions of n DOF."""
    import ruckig

    otg = ruckig.Ruckig(n)
    inp = ruckig.InputParameter(n)
    inp.max_velocity = list(vmax)
    inp.max_acceleration = list(amax)
    inp.max_jerk = list(jmax)
    inp.synchronization = ruckig.Synchronization.Phase
    zeros = [0.0] * n
    inp.current_velocity = zeros
    inp.current_acceleration = zeros
    inp.target_velocity = zeros
    inp.target_acceleration = zeros
    return ruckig, otg, inp


def _rest(ruckig, otg, inp, a, b):
    """One rest-to-rest ruckig trajectory a → b."""
    inp.current_position = list(a)
    inp.target_position = list(b)
    traj = ruckig.Trajectory(len(a))
    result = otg.calculate(inp, traj)
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise RuntimeError(f"ruckig could not time a segment: {result}")
    return traj


def _rest_to_rest(path: np.ndarray, speed_scale: float) -> TimedTrajectory:
    n = path.shape[1]
    vmax, amax, jmax = limits(speed_scale)
    ruckig, otg, inp = _ruckig(n, vmax[:n], amax[:n], jmax[:n])
    segments, starts, t = [], [], 0.0
    for a, b in zip(path[:-1], path[1:], strict=True):
        traj = _rest(ruckig, otg, inp, a, b)
        segments.append(traj)
        starts.append(t)
        t += traj.duration
    return TimedTrajectory(
        waypoints=path, segments=segments, starts=np.array(starts), duration=float(t)
    )


class _SplineSegment:
    """Motion along a cubic spline q(s) through a run of waypoints, s(t) one rest-to-rest
    jerk-limited profile: the part of a ruckig Trajectory that ``TimedTrajectory`` uses
    (``duration``, ``at_time``)."""

    def __init__(self, spline, profile) -> None:
        self.spline = spline
        self.profile = profile
        self.duration = float(profile.duration)

    def at_time(self, t: float):
        p, v, a = self.profile.at_time(t)
        s, sd, sdd = p[0], v[0], a[0]
        d1 = self.spline(s, 1)
        return self.spline(s), d1 * sd, self.spline(s, 2) * sd * sd + d1 * sdd


def _through(path: np.ndarray, speed_scale: float) -> TimedTrajectory | None:
    """Stop only at the ends and where the path turns by more than ``MAX_BLEND_TURN``; in
    between follow a cubic spline through the waypoints (chord-length parameter s) at a
    1-D jerk-limited profile s(t) whose limits keep every joint within its own. With
    q1, q2, q3 the largest |dq/ds|, |d²q/ds²|, |d³q/ds³| over the run, the profile's
    v, a, j satisfy q1·v ≤ v_max, q1·a + q2·v² ≤ a_max and q1·j + 3·q2·v·a + q3·v³ ≤ j_max
    per joint. None if no run has three waypoints or the limits leave no room."""
    n = path.shape[1]
    vmax, amax, jmax = limits(speed_scale)
    vmax, amax, jmax = vmax[:n], amax[:n], jmax[:n]
    d = np.diff(path, axis=0)
    length = np.linalg.norm(d, axis=1)
    cos = np.einsum("ij,ij->i", d[:-1], d[1:]) / (length[:-1] * length[1:])
    corners = [0] + [i + 1 for i in range(len(cos)) if cos[i] < np.cos(MAX_BLEND_TURN)]
    corners.append(len(path) - 1)
    if all(b - a < 2 for a, b in zip(corners[:-1], corners[1:], strict=True)):
        return None
    ruckig, otg, inp = _ruckig(n, vmax, amax, jmax)
    _, otg1, inp1 = _ruckig(1, [1.0], [1.0], [1.0])
    segments, starts, t = [], [], 0.0
    for a, b in zip(corners[:-1], corners[1:], strict=True):
        if b - a < 2:
            traj = _rest(ruckig, otg, inp, path[a], path[b])
        else:
            s = np.concatenate([[0.0], np.cumsum(length[a:b])])
            spline = CubicSpline(s, path[a : b + 1], bc_type="natural")
            grid = np.linspace(0.0, s[-1], 64 * (b - a))
            q1 = np.max(np.abs(spline(grid, 1)), axis=0) + 1e-9
            q2 = np.max(np.abs(spline(grid, 2)), axis=0)
            q3 = np.max(np.abs(spline(grid, 3)), axis=0)
            v = float(np.min(vmax / q1))
            v = min(v, float(np.min(np.sqrt(0.5 * amax / np.maximum(q2, 1e-9)))))
            v = min(v, float(np.min(np.cbrt(0.25 * jmax / np.maximum(q3, 1e-9)))))
            acc = float(np.min((amax - q2 * v * v) / q1))
            # half the jerk left by the cubic term for the rest, whatever acc that allows
            acc = min(acc, float(np.min(0.25 * jmax / np.maximum(3.0 * q2 * v, 1e-9))))
            jerk = float(np.min((jmax - q3 * v**3 - 3.0 * q2 * v * acc) / q1))
            if jerk <= 0.0 or acc <= 0.0:
                return None
            inp1.max_velocity, inp1.max_acceleration, inp1.max_jerk = [v], [acc], [jerk]
            profile = _rest(ruckig, otg1, inp1, [0.0], [float(s[-1])])
            traj = _SplineSegment(spline, profile)
        segments.append(traj)
        starts.append(t)
        t += traj.duration
    return TimedTrajectory(
        waypoints=path[corners], segments=segments, starts=np.array(starts), duration=float(t)
    )


def pick_feasible(t_pred: float, t_now: float, d_pregrasp: float, d_grasp: float) -> bool:
    """The paper's test: the object arrives after the hand can reach the grasp pose."""
    return t_pred > t_now + d_pregrasp + d_grasp


def grasp_start_time(t_pred: float, d_grasp: float) -> float:
    """When the grasp trajectory must start: t_pred − d_grasp."""
    return t_pred - d_grasp
