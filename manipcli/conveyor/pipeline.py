"""The manipulation pipeline of one arm (section IV): pick plan, place plan, return plan.

``ArmPlanner`` holds one arm's kinematics, collision model and planner plugin. Given a
track's arrival prediction it computes X_pg (``manipcli.conveyor.grasping``), sends the
whole feasible pregrasp set to the planner as one goal set, shortcuts the path
(``manipcli.conveyor.planning``), and times the pregrasp trajectory traj_p and the grasp
trajectory traj_g (pregrasp → grasp → postgrasp) with ruckig
(``manipcli.conveyor.timing``). The caller (the simulation loop) applies the paper's
feasibility test with the wall-clock-honest t_now.

The place motion keeps the hand upright: its roll and pitch (the direction of the grasped
object's vertical) stay within ``upright_tolerance`` of their values at the postgrasp
along the whole path, the paper's path constraint. It is first tried as a straight
task-space move (position interpolated, yaw turned about the vertical) solved by IK at
every step; if that is not feasible, the planner is asked with the constraint in
``is_valid``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manipcli.conveyor import panda
from manipcli.conveyor.collision import ArmCollision
from manipcli.conveyor.follow import STRETCH, follow_grasp
from manipcli.conveyor.grasping import (
    Arrival,
    GraspTuple,
    candidate_poses,
    descends,
    feasible_grasps,
    head_on,
    symmetry_turns,
)
from manipcli.conveyor.planning import DEFAULT_RESOLUTION, path_valid, shortcut
from manipcli.conveyor.timing import TimedTrajectory, time_parameterize, trajectory_valid
from manipcli.extension_points import Planner, PlanningProblem, PlanResult
from manipcli.grasps.database import Grasp
from manipcli.transforms import rot_z

#: |cos| of the closing axis against the belt direction below which a grasp of a moving
#: object counts as "across its motion" (preferred when there is one)
ACROSS_MOTION = 0.5


class ArmKinematics:
    """FK and limit-respecting IK of one Panda at ``T_world_base``, for planners.

    ``ik(T, q_seed, theta=None)``: joints or None; with ``theta`` the redundant joint
    (``redundant_joint``) is frozen at that value (the task-space lattice's θ).
    ``accept(q)``: optional validity filter of IK answers (collision).
    """

    redundant_joint = panda.REDUNDANT_JOINT

    def __init__(self, T_world_base: np.ndarray, accept=None) -> None:
        self.T_world_base = np.asarray(T_world_base, dtype=float)
        self.accept = accept

    def fk(self, q: np.ndarray) -> np.ndarray:
        return panda.fk(q, self.T_world_base)

    def ik(self, T: np.ndarray, q_seed: np.ndarray, theta: float | None = None):
        seed = np.asarray(q_seed, dtype=float).copy()
        frozen = None
        if theta is not None:
            if not panda.LOWER[self.redundant_joint] <= theta <= panda.UPPER[self.redundant_joint]:
                return None
            seed[self.redundant_joint] = theta
            frozen = self.redundant_joint
        q = panda.ik(T, seed, self.T_world_base, frozen=frozen, max_iterations=30)
        if q is not None and self.accept is not None and not self.accept(q):
            return None
        return q

    def ik_batch(
        self, T: np.ndarray, q_seed: np.ndarray, thetas: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``ik`` of N nearby targets (N, 4, 4) from one seed, θ frozen at ``thetas`` (N,):
        joints (N, 7) and a mask of the solved ones within the joint limits."""
        j = self.redundant_joint
        Q0 = np.tile(np.asarray(q_seed, dtype=float), (len(T), 1))
        Q0[:, j] = thetas
        inside = (thetas >= panda.LOWER[j]) & (thetas <= panda.UPPER[j])
        Q, ok = panda.ik_batch(T, Q0, self.T_world_base, frozen=j)
        return Q, ok & inside


@dataclass
class ArmProblem(PlanningProblem):
    """A ``PlanningProblem`` that also carries the arm's kinematics (for task-space planners)."""

    kinematics: ArmKinematics | None = None


@dataclass
class PickPlan:
    """The two trajectories of a pick, their predicted durations, and how they were found."""

    tuple: GraspTuple
    traj_p: TimedTrajectory
    traj_g: TimedTrajectory  # pregrasp → grasp → postgrasp
    d_pregrasp: float
    d_grasp: float  # from the pregrasp until the grasp pose
    path: np.ndarray  # (k, 7) shortcut pregrasp path
    info: dict[str, Any] = field(default_factory=dict)
    #: traj_g moves with the object (``manipcli.conveyor.follow``): descent, hold while
    #: the fingers close (``traj_g.time_at_waypoint(1)`` to ``(2)``), lift; otherwise
    #: rest to rest (pregrasp, grasp, postgrasp), the hand held still at the grasp
    follows: bool = False


#: clearance (m) a motion to a pregrasp keeps from an object resting in its way
RESTING_CLEARANCE = 0.005
#: where a motion clear of a resting object joins the approach: this far (m) behind the
#: pregrasp along the approach (4 cm: the detour adds ~0.2 s to traj_p; 6 cm and 8 cm
#: above it added 0.5 s)
APPROACH_BACK = 0.04


#: how far (m) the hand may stray from a straight hand line (``ArmPlanner.cartesian_line``)
LINE_TOLERANCE = 0.003


class _NearHandPath:
    """Validity for a motion along a hand path: collision-free by ``col`` and the hand
    within ``tolerance`` (m) of the polyline through the hand positions of ``path``'s
    waypoints."""

    def __init__(self, col, T_world_base: np.ndarray, path: np.ndarray, tolerance: float):
        self.col = col
        self.T_world_base = T_world_base
        self.points = panda.link_frames_batch(path, T_world_base)[:, 7, :3, 3]
        self.tolerance = float(tolerance)

    def batch(self, Q: np.ndarray) -> np.ndarray:
        hand = panda.link_frames_batch(Q, self.T_world_base)[:, 7, :3, 3]
        a, b = self.points[:-1], self.points[1:]
        ab = b - a
        L2 = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
        u = np.clip(np.einsum("nsk,sk->ns", hand[:, None] - a[None], ab) / L2, 0.0, 1.0)
        near = a[None] + u[..., None] * ab[None]
        d = np.min(np.linalg.norm(hand[:, None] - near, axis=2), axis=1)
        return (d <= self.tolerance) & np.asarray(self.col.batch(Q), dtype=bool)

    def __call__(self, q: np.ndarray) -> bool:
        return bool(self.batch(np.asarray(q, dtype=float)[None])[0])


def tilt(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle (rad) between the world vertical as seen in two hand orientations.

    Zero when ``R_b`` is ``R_a`` turned about the world vertical only: the grasped
    object stays upright.
    """
    za = R_a.T @ np.array([0.0, 0.0, 1.0])
    zb = R_b.T @ np.array([0.0, 0.0, 1.0])
    return float(np.arccos(np.clip(np.dot(za, zb), -1.0, 1.0)))


class UprightValidity:
    """Collision-free and upright: the world vertical in the hand frame stays within
    ``tolerance`` (rad) of where it is in ``R_ref``. Callable, with a vectorised ``batch``."""

    def __init__(self, collision: ArmCollision, R_ref: np.ndarray, tolerance: float) -> None:
        self.collision = collision
        self.z_ref = np.asarray(R_ref, dtype=float).T @ np.array([0.0, 0.0, 1.0])
        self.cos_tol = float(np.cos(tolerance))

    def __call__(self, q: np.ndarray) -> bool:
        return bool(self.batch(np.asarray(q, dtype=float)[None])[0])

    def batch(self, Q: np.ndarray) -> np.ndarray:
        ok = self.collision.valid_batch(Q)
        R = panda.link_frames_batch(Q, self.collision.T_world_base)[:, 7, :3, :3]
        z = R[:, 2, :]  # the world vertical in each hand frame: row 2 of R
        return ok & (z @ self.z_ref >= self.cos_tol)


class RestingObject:
    """Clearance of the arm from an object resting in its path, from the object's model.

    The planner's collision model holds only the cell (as in the paper: a moving object
    is upstream while the arm moves to its pregrasp). An object at rest in front of the
    arm is there all along, and a joint-space motion to a pregrasp beside it can sweep
    the hand through it. ``T_world_obj``: the object's pose as perceived (never the
    truth); ``sdf``: its model's signed distance field. ``clearance(Q)`` (N,): the
    smallest signed distance (m) of the arm's spheres from the object.
    """

    def __init__(self, sdf, T_world_obj: np.ndarray, collision: ArmCollision) -> None:
        self.sdf = sdf
        T = np.asarray(T_world_obj, dtype=float)
        self.R, self.t = T[:3, :3], T[:3, 3]
        self.collision = collision

    def clearance(self, Q: np.ndarray) -> np.ndarray:
        Q = np.asarray(Q, dtype=float).reshape(-1, panda.N_JOINTS)
        s = self.collision.spheres_batch(Q)  # (N, n, 4), world
        local = (s[..., :3] - self.t) @ self.R  # into the object frame
        d = self.sdf(local.reshape(-1, 3)).reshape(s.shape[:2]) - s[..., 3]
        return d.min(axis=1)


class _ClearOf:
    """Validity: ``col`` (if given) and at least ``threshold`` (m) from a ``RestingObject``."""

    def __init__(self, col, resting: RestingObject, threshold: float) -> None:
        self.col, self.resting, self.threshold = col, resting, float(threshold)

    def batch(self, Q: np.ndarray) -> np.ndarray:
        Q = np.asarray(Q, dtype=float).reshape(-1, panda.N_JOINTS)
        ok = np.ones(len(Q), dtype=bool)
        if self.col is not None:
            ok = np.asarray(self.col.batch(Q), dtype=bool)
        if ok.any():
            ok[ok] &= self.resting.clearance(Q[ok]) >= self.threshold
        return ok

    def __call__(self, q: np.ndarray) -> bool:
        return bool(self.batch(np.asarray(q, dtype=float)[None])[0])


class ArmPlanner:
    """One arm: waiting configuration, collision model, grasps → plans (module docstring)."""

    def __init__(
        self,
        T_world_base: np.ndarray,
        obstacles: list,
        planner: Planner,
        *,
        q_wait: np.ndarray = panda.WAIT,
        drop_point: np.ndarray | None = None,
        margin: float = 0.01,
        time_limit: float = 0.2,
        place_time_limit: float = 2.0,
        speed_scale: float = 1.0,
        chase_angle: float = np.deg2rad(60.0),
        upright_tolerance: float = np.deg2rad(15.0),
        max_tuples: int = 6,
        resolution: float = DEFAULT_RESOLUTION,
        place_obstacles: list | None = None,
        drop_radius: float = 0.12,
        place_planner: Planner | None = None,
    ) -> None:
        self.T_world_base = np.asarray(T_world_base, dtype=float)
        self.obstacles = list(obstacles)
        self.place_obstacles = list(place_obstacles) if place_obstacles else self.obstacles
        self.drop_radius = float(drop_radius)  # how far from the bin's centre a drop may be
        self.collision = ArmCollision(self.T_world_base, obstacles, margin=margin)
        self.grasp_collision = ArmCollision(self.T_world_base, obstacles, margin=-0.005)
        self.planner = planner
        # the place and return motions' planner (when their straight moves fail)
        self.place_planner = planner if place_planner is None else place_planner
        self.q_wait = np.asarray(q_wait, dtype=float)
        self.drop_point = drop_point
        self.time_limit = float(time_limit)
        self.place_time_limit = float(place_time_limit)
        self.speed_scale = float(speed_scale)
        self.chase_angle = float(chase_angle)
        self.upright_tolerance = float(upright_tolerance)
        self.max_tuples = int(max_tuples)
        self.resolution = float(resolution)
        self.kinematics = ArmKinematics(self.T_world_base, accept=self.collision.is_valid)

    # ------------------------------------------------------------------ pick

    def _ik_for_grasp(self, T: np.ndarray, q_seed: np.ndarray) -> np.ndarray | None:
        q = panda.ik(T, q_seed, self.T_world_base)
        if q is None:
            return None
        return q if self.grasp_collision.is_valid(q) else None

    def grasp_set(
        self,
        arrival: Arrival,
        grasps: list[Grasp],
        symmetry_order: int,
        z: float,
        deadline: float | None = None,
    ) -> tuple[list[GraspTuple], dict[str, int]]:
        """X_pg for a predicted arrival (object frame on the surface at height ``z``);
        ``deadline`` (``time.perf_counter()``): stop solving tuples then, if one is found."""
        cands = candidate_poses(grasps, arrival.T_world_obj(z), symmetry_turns(symmetry_order))
        # most promising first: a moving object is best met head on (it runs into the
        # open hand); a static one approached reaching away from the base, from above
        out = np.array([arrival.x, arrival.y]) - self.T_world_base[:2, 3]
        out /= max(float(np.linalg.norm(out)), 1e-9)

        def natural(c) -> float:
            a = c[3][:3, 3] - c[2][:3, 3]
            a /= max(float(np.linalg.norm(a)), 1e-9)
            if arrival.t_pred is not None:
                return -head_on(c[2], c[3], arrival.velocity) + 0.3 * float(a[2])
            return -(float(a[:2] @ out) - 0.5 * float(a[2]))

        # a moving object is best grasped across its motion: fingers straddling a part
        # along the belt direction keep their clearance when the object arrives a little
        # early or late (timing errors are along the motion; a finger closing along it
        # lands on the part, or has to drop into a hole exactly in time). Those first; and
        # when there are any, only those (below)
        moving = arrival.t_pred is not None
        v = np.asarray(arrival.velocity, dtype=float)[:2]
        v = v / max(float(np.linalg.norm(v)), 1e-9)

        def across(T_grasp: np.ndarray) -> bool:
            return not moving or abs(float(T_grasp[:2, 1] @ v)) <= ACROSS_MOTION

        cands.sort(key=lambda c: (not across(c[3]), natural(c)))
        # the place motion turns the base joint from the postgrasp to the bin (upright by
        # construction); a tuple whose arm configuration leaves the base joint too little
        # range for that turn has only long detours to the bin, if any: prefer the others
        first_across = moving and bool(cands) and across(cands[0][3])

        def prefer(t: GraspTuple) -> bool:
            if first_across and not across(t.T_grasp):
                return False
            # a descent onto a moving object whose pregrasp could not be moved upstream
            # (no IK there: the hand's yaw at a joint limit) comes down on the object's
            # upstream part: a last resort
            if moving and t.lead <= 0.0 and descends(t.T_pregrasp, t.T_grasp):
                return False
            return self.base_turn_reaches_bin(t.q_postgrasp)

        tuples, counts = feasible_grasps(
            cands,
            arrival.velocity,
            self._ik_for_grasp,
            self.q_wait,
            self.chase_angle,
            self.max_tuples,
            duration=self._grasp_duration if moving else None,
            prefer=prefer,
            deadline=deadline,
        )
        if moving:
            counts["across"] = sum(across(t.T_grasp) for t in tuples)
            if counts["across"]:
                tuples = [t for t in tuples if across(t.T_grasp)]
        return tuples, counts

    def _grasp_duration(self, q_pregrasp: np.ndarray, q_grasp: np.ndarray) -> float:
        """Duration of the timed pregrasp → grasp motion (s), as ``plan_pick`` times it."""
        return time_parameterize(np.array([q_pregrasp, q_grasp]), self.speed_scale).duration

    def base_turn_reaches_bin(self, q_post: np.ndarray) -> bool:
        """Whether turning the base joint the short way from ``q_post`` puts the hand over
        this arm's bin (within ``drop_radius`` of the drop point) inside the joint's range."""
        if self.drop_point is None:
            return True
        T0 = panda.fk(q_post, self.T_world_base)
        base = self.T_world_base[:3, 3]
        drop = np.asarray(self.drop_point, dtype=float)
        a0 = np.arctan2(T0[1, 3] - base[1], T0[0, 3] - base[0])
        a1 = np.arctan2(drop[1] - base[1], drop[0] - base[0])
        turn = (a1 - a0 + np.pi) % (2 * np.pi) - np.pi
        q = np.asarray(q_post, dtype=float).copy()
        q[0] += turn
        if not panda.LOWER[0] + 0.01 <= q[0] <= panda.UPPER[0] - 0.01:
            return False
        hand = panda.fk(q, self.T_world_base)[:2, 3]
        return bool(np.linalg.norm(hand - drop[:2]) <= self.drop_radius)

    def plan_pick(
        self,
        arrival: Arrival,
        grasps: list[Grasp],
        symmetry_order: int,
        z: float,
        rng: np.random.Generator,
        q_start: np.ndarray | None = None,
        grasp_budget: float | None = None,
        resting: RestingObject | None = None,
    ) -> tuple[PickPlan | None, dict[str, Any]]:
        """traj_p and traj_g for the object, or None; info holds timings (ms) and counts.

        ``grasp_budget`` (s of wall time): how long grasp selection may take before it
        settles for the tuples found (a moving object's time is short). ``resting``: the
        object, if it is at rest where the arm moves (a static pick): a traj_p that
        sweeps the arm through it is replaced by one that comes to the pregrasp along
        the approach from behind it (``_approach_clear_of``)."""
        t0 = time.perf_counter()
        start = self.q_wait if q_start is None else np.asarray(q_start, dtype=float)
        deadline = None if grasp_budget is None else t0 + max(float(grasp_budget), 0.0)
        tuples, counts = self.grasp_set(arrival, grasps, symmetry_order, z, deadline)
        t1 = time.perf_counter()
        info: dict[str, Any] = {"grasp_counts": counts, "grasp_ms": 1e3 * (t1 - t0)}
        # the pregrasp must also be clear of the belt with the planner's margin
        tuples = [g for g in tuples if self.collision.is_valid(g.q_pregrasp)]
        if not tuples:
            info["reason"] = "no feasible grasp"
            return None, info
        problem = ArmProblem(
            start=start,
            goals=[g.q_pregrasp for g in tuples],
            lower=panda.LOWER,
            upper=panda.UPPER,
            is_valid=self.collision,
            time_limit=self.time_limit,
            resolution=self.resolution,
            kinematics=self.kinematics,
        )
        result: PlanResult = self.planner.plan(problem, rng)
        t2 = time.perf_counter()
        info["planner_ms"] = 1e3 * (t2 - t1)
        if result.path is None:
            info["reason"] = "planner found no path"
            info["planning_ms"] = 1e3 * (time.perf_counter() - t1)
            return None, info
        path = shortcut(result.path, self.collision, self.resolution)
        t3 = time.perf_counter()
        info["shortcut_ms"] = 1e3 * (t3 - t2)
        info["planning_ms"] = 1e3 * (t3 - t1)  # planner + shortcutting, as the paper reports
        chosen = tuples[int(result.goal_index)]
        traj_p = time_parameterize(path, self.speed_scale, self.collision, self.resolution)
        if resting is not None and not self._clear_of(traj_p, resting, chosen.q_pregrasp):
            order = [chosen] + [g for g in tuples if g is not chosen]
            detour = self._approach_clear_of(start, order, resting, rng)
            info["detour"] = detour is not None
            if detour is not None:
                chosen, path, traj_p = detour
            t3b = time.perf_counter()
            info["detour_ms"] = 1e3 * (t3b - t3)
            info["planning_ms"] += info["detour_ms"]  # part of planning to the pregrasp
            t3 = t3b
        traj_g = time_parameterize(
            np.array([chosen.q_pregrasp, chosen.q_grasp, chosen.q_postgrasp]), self.speed_scale
        )
        follows = False
        if arrival.t_pred is not None and chosen.lead > 0.0:
            # a descent onto the moving object: come down with it, close moving with it
            followed, info["follow"] = self.follow_grasp(chosen, arrival.velocity, traj_g)
            if followed is not None:
                traj_g, follows = followed, True
        info["timing_ms"] = 1e3 * (time.perf_counter() - t3)
        info["waypoints"] = len(path)
        info["goals"] = len(tuples)
        plan = PickPlan(
            tuple=chosen,
            traj_p=traj_p,
            traj_g=traj_g,
            d_pregrasp=traj_p.duration,
            d_grasp=traj_g.time_at_waypoint(1),
            path=path,
            info=dict(result.info),
            follows=follows,
        )
        return plan, info

    def follow_grasp(
        self, g: GraspTuple, velocity: np.ndarray, rest: TimedTrajectory
    ) -> tuple[TimedTrajectory | None, dict[str, Any]]:
        """traj_g of tuple ``g`` moving with an object at ``velocity`` (2,), or None, and
        how it was chosen or why not (``manipcli.conveyor.follow.follow_grasp``).
        ``rest``: its rest-to-rest timing, whose durations (× ``STRETCH``) are the first
        guesses.
        Collision-free by the grasp's own model (the one its IK answers were checked
        with). Only for tuples whose pregrasp grasp selection moved upstream
        (``GraspTuple.lead``: descending approaches)."""
        traj, info = follow_grasp(
            self.T_world_base,
            g.q_pregrasp,
            g.T_pregrasp,
            g.T_grasp,
            g.T_postgrasp[:3, 3] - g.T_grasp[:3, 3],
            velocity,
            g.lead,
            STRETCH[1] * (rest.duration - rest.time_at_waypoint(1)),
            self.grasp_collision,
            self.speed_scale,
            descent_guess=STRETCH[0] * rest.time_at_waypoint(1),
        )
        # the lift ends at the tuple's postgrasp pose, but its joints came by another
        # way: the place still needs the base turn to the bin the tuple was chosen for
        if (
            traj is not None
            and self.base_turn_reaches_bin(g.q_postgrasp)
            and not self.base_turn_reaches_bin(traj.waypoints[-1])
        ):
            return None, {**info, "reason": "no base turn to the bin"}
        return traj, info

    def _clear_threshold(self, resting: RestingObject, q_pregrasp: np.ndarray) -> float:
        """Least clearance from a resting object a motion to ``q_pregrasp`` must keep (m):
        ``RESTING_CLEARANCE``, or a little less than the pregrasp's own (the coarse hand
        spheres may already reach into the object there, where the real fingers do not)."""
        end = float(resting.clearance(q_pregrasp)[0])
        return min(RESTING_CLEARANCE, end - 0.003)

    def _clear_of(self, traj: TimedTrajectory, resting: RestingObject, q_pregrasp) -> bool:
        """Whether the timed motion ``traj`` keeps clear of ``resting`` (sampled densely)."""
        valid = _ClearOf(None, resting, self._clear_threshold(resting, q_pregrasp))
        return trajectory_valid(traj, valid, self.resolution)

    def _approach_clear_of(
        self,
        start: np.ndarray,
        tuples: list[GraspTuple],
        resting: RestingObject,
        rng: np.random.Generator,
    ) -> tuple[GraspTuple, np.ndarray, TimedTrajectory] | None:
        """A traj_p clear of ``resting``: planned (cell and object as obstacles) to a
        configuration ``APPROACH_BACK`` behind the pregrasp along the approach, then the
        hand's straight line to it. The first of ``tuples`` that has one."""
        for g in tuples:
            valid = _ClearOf(self.collision, resting, self._clear_threshold(resting, g.q_pregrasp))
            a = g.T_grasp[:3, 3] - g.T_pregrasp[:3, 3]
            a /= max(float(np.linalg.norm(a)), 1e-9)
            T_back = g.T_pregrasp.copy()
            T_back[:3, 3] -= APPROACH_BACK * a
            line = self.cartesian_line(g.q_pregrasp, T_back)
            if line is None:
                continue
            line = line[::-1]  # from behind, ending at the pregrasp itself
            if not path_valid(line, valid, self.resolution):
                continue
            problem = ArmProblem(
                start=start,
                goals=[line[0]],
                lower=panda.LOWER,
                upper=panda.UPPER,
                is_valid=valid,
                time_limit=self.time_limit,
                resolution=self.resolution,
                kinematics=self.kinematics,
            )
            result = self.planner.plan(problem, rng)
            if result.path is None:
                continue
            path = np.vstack([shortcut(result.path, valid, self.resolution), line[1:]])
            traj = time_parameterize(path, self.speed_scale, valid, self.resolution)
            if trajectory_valid(traj, valid, self.resolution):
                return g, path, traj
        return None

    # ------------------------------------------------------------------ place and return

    def upright_valid(self, R_ref: np.ndarray, attached: np.ndarray | None) -> UprightValidity:
        """``is_valid`` with the upright constraint relative to hand orientation ``R_ref``."""
        col = ArmCollision(self.T_world_base, self.place_obstacles, self.collision.margin, attached)
        return UprightValidity(col, R_ref, self.upright_tolerance)

    def plan_place(
        self,
        q_post: np.ndarray,
        rng: np.random.Generator,
        attached: np.ndarray | None = None,
        hang: float = 0.0,
    ) -> tuple[TimedTrajectory | None, dict[str, Any]]:
        """An upright trajectory from the postgrasp to above this arm's bin, or None.

        ``hang``: how far the object's bottom is below the hand (m); the hand stops that
        much above ``drop_point`` so the object clears the rim.

        The drop pose is the postgrasp orientation turned about the vertical by the
        base's angle from grasp to bin. Tried in order: the straight joint-space move
        (mostly the base joint turning, which keeps the hand upright), the same through a
        configuration above the postgrasp, then the planner; every candidate is checked
        against the upright constraint.
        """
        t0 = time.perf_counter()
        q_post = np.asarray(q_post, dtype=float)
        T0 = panda.fk(q_post, self.T_world_base)
        drop = np.asarray(self.drop_point, dtype=float) + [0.0, 0.0, max(hang, 0.0)]
        is_valid = self.upright_valid(T0[:3, :3], attached)
        base = self.T_world_base[:3, 3]
        a0 = np.arctan2(T0[1, 3] - base[1], T0[0, 3] - base[0])
        a1 = np.arctan2(drop[1] - base[1], drop[0] - base[0])
        turn = (a1 - a0 + np.pi) % (2 * np.pi) - np.pi
        info: dict[str, Any] = {"start_valid": bool(is_valid(q_post))}
        # simplest first: turn the base joint only (the hand turns about the vertical,
        # upright exactly), the long way round if the short one leaves the joint range
        # from the postgrasp, or from higher up (clear of the pedestal and the bin's rim)
        starts = [np.array([q_post])]
        up = self._descend(q_post, T0[2, 3] + 0.2, is_valid)
        if len(up) > 1:
            starts.append(up)
        for lead in starts:
            q_from = lead[-1]
            for t in sorted((turn, turn - 2 * np.pi, turn + 2 * np.pi), key=abs):
                q_turn = q_from.copy()
                # as far as the base joint goes: the bin is wide, the hand need only be
                # over its middle part
                q_turn[0] = np.clip(q_turn[0] + t, panda.LOWER[0] + 0.01, panda.UPPER[0] - 0.01)
                hand = panda.fk(q_turn, self.T_world_base)[:2, 3]
                if np.linalg.norm(hand - np.asarray(self.drop_point)[:2]) > self.drop_radius:
                    continue
                if not path_valid(np.array([q_from, q_turn]), is_valid, self.resolution):
                    continue
                info["method"] = "base turn" if len(lead) == 1 else "up, base turn"
                p = np.vstack([lead, q_turn[None]])
                # then down into the bin, as low as reachable (set down, not thrown in)
                down = self._descend(q_turn, drop[2], is_valid)
                # as low as the open hand can still back out from (a forearm reaching
                # over the rim meets it when the hand backs out low in the bin), but at
                # most ``max_drop`` higher than it can go: a candlestick dropped further
                # catches its drip pan on the open fingers
                k = self._release_index(down)
                down = down[: k + 1]
                if len(down) > 1:
                    p = np.vstack([lead, shortcut(down, is_valid, self.resolution)])
                    info["method"] += ", down"
                info["planning_ms"] = 1e3 * (time.perf_counter() - t0)
                return time_parameterize(p, self.speed_scale, is_valid, self.resolution), info
        q_drop = self._drop_config(T0, turn, q_post, is_valid, drop)
        if q_drop is None:
            info["reason"] = "no upright drop configuration"
            return None, info
        T_up = T0.copy()
        T_up[2, 3] = max(T0[2, 3], drop[2]) + 0.05
        q_up = panda.ik(T_up, q_post, self.T_world_base)
        candidates = [("joint line", np.array([q_post, q_drop]))]
        if q_up is not None:
            candidates.append(("via above", np.array([q_post, q_up, q_drop])))
        path = None
        for method, p in candidates:
            if path_valid(p, is_valid, self.resolution):
                path, info["method"] = p, method
                break
        if path is None:
            for extra in (0.0, 0.5, -0.5, 1.0, -1.0):
                T_b = np.eye(4)
                T_b[:3, :3] = rot_z(turn + extra) @ T0[:3, :3]
                T_b[:3, 3] = drop
                p = self._task_space_line(q_post, T_b, is_valid)
                if p is not None:
                    path = shortcut(p, is_valid, self.resolution)
                    info["method"] = "task-space line"
                    break
        if path is None:
            info["method"] = "planner"
            problem = PlanningProblem(
                start=q_post,
                goals=[q_drop],
                lower=panda.LOWER,
                upper=panda.UPPER,
                is_valid=is_valid,
                time_limit=self.place_time_limit,
                resolution=self.resolution,
            )
            result = self.place_planner.plan(problem, rng)
            if result.path is None:
                info["reason"] = "planner found no upright path"
                return None, info
            path = shortcut(result.path, is_valid, self.resolution)
        info["planning_ms"] = 1e3 * (time.perf_counter() - t0)
        return time_parameterize(path, self.speed_scale, is_valid, self.resolution), info

    def _release_index(self, down: np.ndarray, max_drop: float = 0.08) -> int:
        """Index of the lowest configuration of a descent ``down`` (k, 7) from which the
        open hand can back out (``retreat`` 10 cm, rising as much), no more than
        ``max_drop`` (m) above the lowest; the lowest if there is none."""
        last = len(down) - 1
        z = [panda.fk(q, self.T_world_base)[2, 3] for q in down]
        for k in range(last, 0, -1):
            if z[k] - z[last] > max_drop:
                break
            if self.retreat(down[k], 0.10, rise=0.10) is not None:
                return k
        return last

    def _descend(self, q: np.ndarray, z_target: float, is_valid, step: float = 0.04) -> np.ndarray:
        """(k, 7) joints moving the hand straight down (or up) from ``q`` in ``step`` steps
        to ``z_target``, or as far as IK and ``is_valid`` allow (k >= 1, q first)."""
        T = panda.fk(q, self.T_world_base)
        out = [np.asarray(q, dtype=float)]
        z = T[2, 3]
        sign = 1.0 if z_target > z else -1.0
        while sign * (z_target - z) > 1e-9:
            z = min(z_target, z + step) if sign > 0 else max(z_target, z - step)
            T[2, 3] = z
            qn = panda.ik(T, out[-1], self.T_world_base, max_iterations=60)
            if qn is None or not is_valid(qn) or np.max(np.abs(qn - out[-1])) > 0.5:
                break
            if not path_valid(np.array([out[-1], qn]), is_valid, self.resolution):
                break
            out.append(qn)
        return np.array(out)

    def _task_space_line(
        self, q_from: np.ndarray, Tb: np.ndarray, is_valid, steps: int = 16
    ) -> np.ndarray | None:
        """Joints along the hand's straight line from ``q_from`` to pose ``Tb``, turning
        about the vertical only (upright by construction), each step by IK from the last."""
        Ta = panda.fk(q_from, self.T_world_base)
        Rd = Tb[:3, :3] @ Ta[:3, :3].T
        yaw = float(np.arctan2(Rd[1, 0], Rd[0, 0]))
        path = [np.asarray(q_from, dtype=float)]
        for k in range(1, steps + 1):
            u = k / steps
            T = np.eye(4)
            T[:3, :3] = rot_z(yaw * u) @ Ta[:3, :3]
            T[:3, 3] = Ta[:3, 3] + (Tb[:3, 3] - Ta[:3, 3]) * u
            # lift a little in the middle: clear the rim of the bin
            T[2, 3] += 0.08 * np.sin(np.pi * u)
            q = panda.ik(T, path[-1], self.T_world_base, max_iterations=80)
            if q is None or np.max(np.abs(q - path[-1])) > 0.5:
                return None
            path.append(q)
        p = np.array(path)
        return p if path_valid(p, is_valid, self.resolution) else None

    def _drop_config(self, T0, turn, q_post, is_valid, drop) -> np.ndarray | None:
        """Joints with the hand above the bin, upright; the hand's yaw is free (the
        constraint keeps the object's vertical), tried nearest the base's turn first."""
        for extra in (0.0, 0.5, -0.5, 1.0, -1.0, 1.6, -1.6, np.pi):
            T = np.eye(4)
            T[:3, :3] = rot_z(turn + extra) @ T0[:3, :3]
            T[:3, 3] = drop
            turned = np.asarray(q_post, dtype=float).copy()
            turned[0] = np.clip(turned[0] + turn, panda.LOWER[0], panda.UPPER[0])
            for seed in (turned, q_post, self.q_wait):
                q = panda.ik(T, seed, self.T_world_base, max_iterations=100)
                if q is not None and is_valid(q):
                    return q
        return None

    def cartesian_line(
        self,
        q_from: np.ndarray,
        T_to: np.ndarray,
        tolerance: float = LINE_TOLERANCE,
        depth: int = 5,
    ) -> np.ndarray | None:
        """(k, 7) joints whose joint-space segments keep the hand within ``tolerance`` (m) of
        the straight line from its pose at ``q_from`` to ``T_to`` (same orientation), by
        bisection: as few waypoints as the arm's curvature needs; None without IK."""
        q_from = np.asarray(q_from, dtype=float)
        Ta = panda.fk(q_from, self.T_world_base)
        q_to = panda.ik(T_to, q_from, self.T_world_base, max_iterations=100)
        if q_to is None or np.max(np.abs(q_to - q_from)) > 1.0:
            return None

        def between(qa, qb, pa, pb, d):
            bad = False
            for u in (0.25, 0.5, 0.75):
                x = panda.fk(qa + (qb - qa) * u, self.T_world_base)[:3, 3]
                if np.linalg.norm(x - (pa + (pb - pa) * u)) > tolerance:
                    bad = True
                    break
            if not bad:
                return [qb]
            if d == 0:
                return None
            T = T_to.copy()
            T[:3, :3] = Ta[:3, :3]
            pm = 0.5 * (pa + pb)
            T[:3, 3] = pm
            qm = panda.ik(T, 0.5 * (qa + qb), self.T_world_base, max_iterations=100)
            if qm is None:
                return None
            left = between(qa, qm, pa, pm, d - 1)
            right = None if left is None else between(qm, qb, pm, pb, d - 1)
            return None if right is None else left + right

        rest = between(q_from, q_to, Ta[:3, 3], np.asarray(T_to)[:3, 3], depth)
        return None if rest is None else np.array([q_from, *rest])

    def retreat(
        self, q: np.ndarray, distance: float, up: float = 0.0, rise: float = 0.0
    ) -> TimedTrajectory | None:
        """The hand back along its (horizontal) approach by ``distance`` (rising ``rise`` on
        the way: the forearm clears the bin's rim), then ``up`` (or less, as far as the
        hand's straight line goes); or None. A steep approach (from above, a rim grasp)
        backs out along the hand's own axis instead: straight up would drag the rim
        the fingers straddle sideways."""
        q = np.asarray(q, dtype=float)
        T = panda.fk(q, self.T_world_base)
        # back out horizontally: a tilted approach would lift a drip pan or a handle
        # resting on the open fingers, and the object with it
        back = T[:3, 2].copy()
        back[2] = 0.0
        n = float(np.linalg.norm(back))
        if distance > 0 and n < 0.7:
            T[:3, 3] -= distance * T[:3, 2]
        elif distance > 0:
            T[:3, 3] -= distance * back / n
            T[2, 3] += rise
        # straight hand lines, not joint-space lines: a joint line's hand path bows by
        # centimetres over 10 cm and sweeps a finger into the object it just set down
        path = [q]
        if distance > 0:
            back_path = self.cartesian_line(q, T)
            if back_path is None:
                return None
            path.extend(back_path[1:])
        for u in (up, 0.6 * up, 0.4 * up) if up > 0 else ():
            T_up = T.copy()
            T_up[2, 3] += u
            up_path = self.cartesian_line(path[-1], T_up)
            if up_path is not None:
                path.extend(up_path[1:])
                break
        p = np.array(path)
        col = ArmCollision(self.T_world_base, self.place_obstacles, 0.0)  # leaving: no margin
        if len(p) < 2 or not path_valid(p, col, self.resolution):
            return None
        # moving through the waypoints must keep the hand as near its lines
        near = _NearHandPath(col, self.T_world_base, p, LINE_TOLERANCE + 0.002)
        return time_parameterize(p, self.speed_scale, near, self.resolution)

    def plan_return(
        self, q_from: np.ndarray, rng: np.random.Generator
    ) -> tuple[TimedTrajectory | None, dict[str, Any]]:
        """A trajectory back to the waiting configuration."""
        t0 = time.perf_counter()
        q_from = np.asarray(q_from, dtype=float)
        # from above the bin: its walls, not the solid stand-in, are the obstacle
        col = ArmCollision(self.T_world_base, self.place_obstacles, 0.0)  # leaving: no margin
        T_up = panda.fk(q_from, self.T_world_base)
        T_up[2, 3] = max(T_up[2, 3], self.T_world_base[2, 3] + 0.35)
        q_up = panda.ik(T_up, q_from, self.T_world_base)
        if path_valid(np.array([q_from, self.q_wait]), col, self.resolution):
            path = np.array([q_from, self.q_wait])
        elif q_up is not None and path_valid(
            np.array([q_from, q_up, self.q_wait]), col, self.resolution
        ):
            path = np.array([q_from, q_up, self.q_wait])
        else:
            problem = PlanningProblem(
                start=q_from,
                goals=[self.q_wait],
                lower=panda.LOWER,
                upper=panda.UPPER,
                is_valid=col,
                time_limit=max(self.time_limit, 0.5),
                resolution=self.resolution,
            )
            result = self.place_planner.plan(problem, rng)
            if result.path is None:
                return None, {"reason": "no return path"}
            path = shortcut(result.path, col, self.resolution)
        return time_parameterize(path, self.speed_scale, col, self.resolution), {
            "planning_ms": 1e3 * (time.perf_counter() - t0)
        }
