"""The ``arastar`` planner: ARA* (anytime repairing A*) over a lattice, as in the conveyor paper.

Search space (section IV-B). When the problem carries arm kinematics (a
``manipcli.conveyor.pipeline.ArmProblem``: ``fk(q)`` and ``ik(T, q_seed, theta)``), the
lattice is the paper's 7-D task space {x, y, z, orientation, θ}: the end-effector pose
plus the redundant joint θ. A lattice state is integer offsets from the start: position
in steps of ``position_step``, orientation as a rotation vector (relative to the start
orientation, no gimbal lock) in steps of ``angle_step``, θ in steps of ``angle_step``.
Each of the 14 motion primitives moves one coordinate by one step; the child's joints
come from IK warm-started at the parent with θ frozen, and the joint-space segment is
collision-checked. Cost: the end-effector's 6-DOF path length (metres, plus
``rotation_weight`` metres per radian). Without kinematics (e.g. the conformance check's
2-D problem), the lattice is the configuration space itself in steps of ``joint_step``.

Goal set. The heuristic is the cost-metric distance to the nearest goal; as in SBPL's
arm planner, an adaptive "snap" primitive tries the straight joint-space segment to a
goal once the heuristic is below ``snap_distance`` (the goal set's configurations are
exact IK solutions, not lattice points).

Anytime. ARA* starts with inflation ``epsilon`` and, while time is left (the time
limit, and at most ``deliberation`` after the first solution), lowers it by
``epsilon_step`` towards 1, reusing the search (INCONS list) as in Likhachev et al.
Deterministic: no random draws.
"""

from __future__ import annotations

import heapq
import time
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from manipcli.extension_points import Planner, PlanningProblem, PlanResult


class AraStarConfig(BaseModel):
    """Settings of ARA* (config section ``plugins.planners.arastar``)."""

    model_config = ConfigDict(extra="forbid")

    epsilon: float = Field(3.0, ge=1.0, description="Initial heuristic inflation.")
    epsilon_step: float = Field(1.0, gt=0, description="Inflation decrease per repair.")
    position_step: float = Field(0.04, gt=0, description="Task-space lattice step (m).")
    angle_step: float = Field(0.2, gt=0, description="Orientation and θ lattice step (rad).")
    rotation_weight: float = Field(0.15, ge=0, description="Cost of one radian, in metres.")
    joint_step: float = Field(
        0.04, gt=0, description="Configuration-space lattice step without kinematics (rad)."
    )
    snap_distance: float = Field(
        0.3, ge=0, description="Heuristic below which a straight move to a goal is tried."
    )
    max_expansions: int = Field(20000, ge=1, description="Expansion budget per call.")
    deliberation: float = Field(
        0.05, ge=0, description="Time spent improving after the first solution (s), at most."
    )


def _exp_so3(w: np.ndarray) -> np.ndarray:
    theta = float(np.linalg.norm(w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if theta < 1e-9:
        return np.eye(3) + K
    K /= theta
    return np.eye(3) + np.sin(theta) * K + (1.0 - np.cos(theta)) * (K @ K)


def _log_so3(R: np.ndarray) -> np.ndarray:
    cos = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    theta = np.arccos(cos)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-6:
        return 0.5 * v
    if np.pi - theta < 1e-4:
        d = np.sqrt(np.maximum((np.diag(R) + 1.0) / 2.0, 0.0))
        return theta * d
    return v * (theta / (2.0 * np.sin(theta)))


class _Lattice:
    """Successors, costs and heuristic of one search (task space or configuration space)."""

    def __init__(self, problem: PlanningProblem, cfg: AraStarConfig) -> None:
        from manipcli.conveyor.planning import segment_valid

        self.problem = problem
        self.cfg = cfg
        self.segment_valid = segment_valid
        self.start = np.asarray(problem.start, dtype=float)
        self.goals = [np.asarray(g, dtype=float) for g in problem.goals]
        self.kin = getattr(problem, "kinematics", None)
        n = len(self.start)
        if self.kin is not None:
            self.dim = 7
            T0 = self.kin.fk(self.start)
            self.p0, self.R0 = T0[:3, 3].copy(), T0[:3, :3].copy()
            self.theta_index = int(self.kin.redundant_joint)
            self.theta0 = float(self.start[self.theta_index])
            self.goal_coords = [self._coords_of(g) for g in self.goals]
        else:
            self.dim = n
            self.goal_coords = list(self.goals)
        self.prims = []
        for i in range(self.dim):
            for s in (1, -1):
                e = np.zeros(self.dim, dtype=np.int64)
                e[i] = s
                self.prims.append(e)

    # task-space coordinates (continuous): position (3), rotation vector (3), θ (1)
    def _coords_of(self, q: np.ndarray) -> np.ndarray:
        T = self.kin.fk(q)
        w = _log_so3(T[:3, :3] @ self.R0.T)
        return np.concatenate([T[:3, 3] - self.p0, w, [q[self.theta_index] - self.theta0]])

    def coords(self, key: tuple[int, ...]) -> np.ndarray:
        k = np.asarray(key, dtype=float)
        if self.kin is None:
            return self.start + k * self.cfg.joint_step
        c = np.empty(7)
        c[:3] = k[:3] * self.cfg.position_step
        c[3:] = k[3:] * self.cfg.angle_step
        return c

    def metric(self, a: np.ndarray, b: np.ndarray) -> float:
        if self.kin is None:
            return float(np.linalg.norm(a - b))
        w = self.cfg.rotation_weight
        return float(
            np.linalg.norm(a[:3] - b[:3])
            + w * np.linalg.norm(a[3:6] - b[3:6])
            + 0.5 * w * abs(a[6] - b[6])
        )

    def heuristic(self, c: np.ndarray) -> tuple[float, int]:
        d = [self.metric(c, g) for g in self.goal_coords]
        k = int(np.argmin(d))
        return d[k], k

    def config_of(self, key: tuple[int, ...], q_parent: np.ndarray) -> np.ndarray | None:
        """Joints realising lattice state ``key`` (IK from the parent), or None."""
        c = self.coords(key)
        if self.kin is None:
            q = c
            if np.any(q < self.problem.lower) or np.any(q > self.problem.upper):
                return None
            return q
        T = np.eye(4)
        T[:3, :3] = _exp_so3(c[3:6]) @ self.R0
        T[:3, 3] = self.p0 + c[:3]
        return self.kin.ik(T, q_parent, self.theta0 + c[6])

    def children(self, key: tuple[int, ...], q_parent: np.ndarray) -> list:
        """[(child key, joints or None)] for the primitives from ``key``: IK of all
        children in one vectorised call, their motions checked in one more."""
        keys = [tuple(int(a + b) for a, b in zip(key, prim, strict=True)) for prim in self.prims]
        if self.kin is None or not hasattr(self.kin, "ik_batch"):
            out = []
            for k in keys:
                q = self.config_of(k, q_parent)
                out.append((k, q if q is not None and self.motion_valid(q_parent, q) else None))
            return out
        targets = np.empty((len(keys), 4, 4))
        thetas = np.empty(len(keys))
        for i, k in enumerate(keys):
            c = self.coords(k)
            targets[i] = np.eye(4)
            targets[i, :3, :3] = _exp_so3(c[3:6]) @ self.R0
            targets[i, :3, 3] = self.p0 + c[:3]
            thetas[i] = self.theta0 + c[6]
        Q, ok = self.kin.ik_batch(targets, q_parent, thetas)
        # every child's short motion, checked in one batch
        res = self.problem.resolution
        pts, owner = [], []
        for i in np.flatnonzero(ok):
            n = max(1, int(np.ceil(np.max(np.abs(Q[i] - q_parent)) / res)))
            t = np.arange(1, n + 1, dtype=float)[:, None] / n
            pts.append(q_parent + (Q[i] - q_parent) * t)
            owner += [i] * n
        valid = ok.copy()
        if pts:
            batch = getattr(self.problem.is_valid, "batch", None)
            P = np.vstack(pts)
            good = (
                batch(P) if batch is not None else np.array([self.problem.is_valid(x) for x in P])
            )
            owner_arr = np.array(owner)
            for i in np.unique(owner_arr[~good]):
                valid[i] = False
        return [(k, Q[i] if valid[i] else None) for i, k in enumerate(keys)]

    def motion_valid(self, a: np.ndarray, b: np.ndarray) -> bool:
        return self.segment_valid(a, b, self.problem.is_valid, self.problem.resolution)


class AraStarPlanner(Planner):
    """ARA* over the 7-D task-space lattice (or the configuration space without kinematics)."""

    name: ClassVar[str] = "arastar"
    Config: ClassVar[type[BaseModel]] = AraStarConfig

    def plan(self, problem: PlanningProblem, rng: np.random.Generator) -> PlanResult:
        from manipcli.conveyor.planning import densify

        t0 = time.perf_counter()
        deadline = t0 + problem.time_limit
        info: dict[str, Any] = {"expansions": 0, "epsilon": None}
        start = np.asarray(problem.start, dtype=float)
        valid_goals = [k for k, g in enumerate(problem.goals) if problem.is_valid(np.asarray(g))]
        if not valid_goals or not problem.is_valid(start):
            return PlanResult(None, None, time.perf_counter() - t0, info)
        sub = PlanningProblem(
            start=start,
            goals=[np.asarray(problem.goals[k], dtype=float) for k in valid_goals],
            lower=problem.lower,
            upper=problem.upper,
            is_valid=problem.is_valid,
            time_limit=problem.time_limit,
            resolution=problem.resolution,
        )
        if hasattr(problem, "kinematics"):
            sub.kinematics = problem.kinematics  # type: ignore[attr-defined]
        lat = _Lattice(sub, self.config)
        best = self._search(lat, deadline, info)
        if best is None:
            return PlanResult(None, None, time.perf_counter() - t0, info)
        path, goal = best
        path = densify(np.asarray(path), problem.resolution)
        path[0] = start
        return PlanResult(path, valid_goals[goal], time.perf_counter() - t0, info)

    def _search(self, lat: _Lattice, deadline: float, info: dict) -> tuple[list, int] | None:
        cfg = self.config
        t_start = time.perf_counter()
        start_key = (0,) * lat.dim
        q_of: dict[tuple, np.ndarray] = {start_key: lat.start}
        c_of: dict[tuple, np.ndarray] = {start_key: lat.coords(start_key)}
        g: dict[tuple, float] = {start_key: 0.0}
        parent: dict[tuple, tuple | None] = {start_key: None}
        h_of: dict[tuple, tuple[float, int]] = {}
        # the goal is a virtual state reached by a snap from a lattice state
        goal_g = np.inf
        goal_parent: tuple | None = None
        goal_index = -1
        tried_snap: set[tuple] = set()

        def h(key: tuple) -> tuple[float, int]:
            if key not in h_of:
                h_of[key] = lat.heuristic(c_of[key])
            return h_of[key]

        eps = cfg.epsilon
        solution = None
        open_heap: list = []
        counter = 0

        def push(key: tuple) -> None:
            nonlocal counter
            counter += 1
            heapq.heappush(open_heap, (g[key] + eps * h(key)[0], counter, key))

        push(start_key)
        closed: set[tuple] = set()
        incons: set[tuple] = set()
        while True:
            # ImprovePath
            while open_heap and time.perf_counter() < deadline:
                f, _, key = heapq.heappop(open_heap)
                if key in closed:
                    continue
                if goal_g <= f:
                    heapq.heappush(open_heap, (f, -1, key))
                    break
                closed.add(key)
                info["expansions"] += 1
                if info["expansions"] > cfg.max_expansions:
                    break
                hk, gk = h(key)
                if hk <= cfg.snap_distance and key not in tried_snap:
                    tried_snap.add(key)
                    goal_q = lat.goals[gk]
                    if lat.motion_valid(q_of[key], goal_q):
                        cost = g[key] + hk
                        if cost < goal_g:
                            goal_g, goal_parent, goal_index = cost, key, gk
                for child, q in lat.children(key, q_of[key]):
                    if child not in q_of:
                        q_of[child] = q  # type: ignore[assignment]
                        if q is None:
                            continue
                        c_of[child] = lat.coords(child)
                    if q_of[child] is None:
                        continue
                    new_g = g[key] + lat.metric(c_of[key], c_of[child])
                    if new_g < g.get(child, np.inf):
                        g[child] = new_g
                        parent[child] = key
                        if child in closed:
                            incons.add(child)
                        else:
                            push(child)
            if goal_parent is not None:
                if solution is None:
                    info["first_solution_s"] = time.perf_counter() - t_start
                    deadline = min(deadline, time.perf_counter() + cfg.deliberation)
                path = [lat.goals[goal_index]]
                k: tuple | None = goal_parent
                while k is not None:
                    path.append(q_of[k])
                    k = parent[k]
                solution = (path[::-1], goal_index)
                info["epsilon"] = eps
                info["cost"] = goal_g
            if solution is None or eps <= 1.0 or time.perf_counter() >= deadline:
                return solution
            if info["expansions"] > cfg.max_expansions or not (open_heap or incons):
                return solution
            # next iteration: lower epsilon, move INCONS into OPEN, rebuild priorities
            eps = max(1.0, eps - cfg.epsilon_step)
            keys = {k for _, _, k in open_heap if k not in closed} | incons
            open_heap = []
            closed = set()
            incons = set()
            for k in keys:
                push(k)
