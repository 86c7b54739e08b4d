"""Time-parameterization with ruckig (section IV-B, last step) and the pick timing test (IV-C).

``time_parameterize`` turns a (shortcut) joint path into a trajectory within the Panda's
published velocity, acceleration and jerk limits (``manipcli.conveyor.panda``), scaled by
``speed_scale``. Each segment is a rest-to-rest ruckig trajectory with *phase*
synchronisation: all joints share one normalised profile, so the motion stays on the
straight joint-space segment the planner checked for collisions (waypoints are not moved,
as in the paper). A shortcut path has few waypoints, so stopping at each costs little;
ruckig's intermediate-waypoint feature (ruckig pro) is not used.

The paper's feasibility test and timing: a pick is feasible when
``t_pred > t_now + d_pregrasp + d_grasp``; the pregrasp trajectory runs at once, and the
grasp trajectory starts at ``t_pred - d_grasp`` so the hand reaches the grasp pose as the
object reaches the workspace centre.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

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


def time_parameterize(path: np.ndarray, speed_scale: float = 0.8) -> TimedTrajectory:
    """A ruckig trajectory through every waypoint of ``path`` (m, 7), stopping at each."""
    import ruckig

    path = np.asarray(path, dtype=float)
    n = path.shape[1]
    vmax, amax, jmax = limits(speed_scale)
    otg = ruckig.Ruckig(n)
    inp = ruckig.InputParameter(n)
    inp.max_velocity = vmax[:n].tolist()
    inp.max_acceleration = amax[:n].tolist()
    inp.max_jerk = jmax[:n].tolist()
    inp.synchronization = ruckig.Synchronization.Phase
    zeros = [0.0] * n
    segments, starts = [], []
    t = 0.0
    for a, b in zip(path[:-1], path[1:], strict=True):
        if np.max(np.abs(b - a)) < 1e-9:
            continue
        inp.current_position = a.tolist()
        inp.current_velocity = zeros
        inp.current_acceleration = zeros
        inp.target_position = b.tolist()
        inp.target_velocity = zeros
        inp.target_acceleration = zeros
        traj = ruckig.Trajectory(n)
        result = otg.calculate(inp, traj)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise RuntimeError(f"ruckig could not time a segment: {result}")
        segments.append(traj)
        starts.append(t)
        t += traj.duration
    return TimedTrajectory(
        waypoints=path, segments=segments, starts=np.array(starts), duration=float(t)
    )


def pick_feasible(t_pred: float, t_now: float, d_pregrasp: float, d_grasp: float) -> bool:
    """The paper's test: the object arrives after the hand can reach the grasp pose."""
    return t_pred > t_now + d_pregrasp + d_grasp


def grasp_start_time(t_pred: float, d_grasp: float) -> float:
    """When the grasp trajectory must start: t_pred − d_grasp."""
    return t_pred - d_grasp
