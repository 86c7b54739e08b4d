"""One simulated world: a private pybullet client, and poses in manip's conventions.

This package is the only place that imports pybullet. Every ``World`` owns its own
client (``BulletClient`` in DIRECT mode): no global connection, so trials can run in
parallel processes and two worlds in one process never see each other.

Frames. pybullet reports and sets a base's pose as the pose of its *inertial* frame
(the centre of mass, with the principal axes given in the URDF ``<inertial>``), while
``loadURDF`` places the *link* frame. manip always speaks of link frames (an object's
frame is the one of ``model.urdf``'s base link), so ``World`` converts with each body's
local inertial frame: ``T_world_link = T_world_com @ inv(T_link_com)``.

Quaternions. pybullet orders them (x, y, z, w); manip (w, x, y, z). The conversion
lives in ``_pb_from_T`` / ``_T_from_pb`` below and nowhere else.

Silence. Importing pybullet and connecting print to stdout (and stderr) from C, which
would corrupt a command's ``--json`` output; the import, the connection and URDF
loading run with file descriptors 1 and 2 sent to /dev/null (``quiet_fds``).
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from manipcli.config import SimConfig
from manipcli.transforms import R_from_quat_wxyz, inv, quat_wxyz_from_R

if TYPE_CHECKING:
    from typing import Self

    from manipcli.objects.model import ObjectModel

_PB: Any = None  # the pybullet module, imported on first use (quietly)


@contextlib.contextmanager
def quiet_fds(fds: Sequence[int] = (1, 2)) -> Iterator[None]:
    """Send the given OS file descriptors to /dev/null for the duration (C-level prints).

    Python's own buffered streams are flushed first so nothing written before is lost
    or reordered.
    """
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved: list[tuple[int, int]] = []
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            try:
                saved.append((fd, os.dup(fd)))
            except OSError:  # fd not open (e.g. a daemon): nothing to silence
                continue
            os.dup2(devnull, fd)
        yield
    finally:
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


def pybullet_module() -> Any:
    """The pybullet module, imported once with its build-time banner silenced."""
    global _PB
    if _PB is None:
        with quiet_fds():
            import pybullet
            from pybullet_utils import bullet_client  # noqa: F401 - imports pybullet too

        _PB = pybullet
    return _PB


# --------------------------------------------------------------------------------------
# The one place where manip's (4, 4) poses meet pybullet's (position, (x, y, z, w)).


def _pb_from_T(T: np.ndarray) -> tuple[list[float], list[float]]:
    """pybullet position and (x, y, z, w) quaternion of a (4, 4) pose."""
    w, x, y, z = quat_wxyz_from_R(np.asarray(T)[:3, :3])
    return [float(v) for v in np.asarray(T)[:3, 3]], [float(x), float(y), float(z), float(w)]


def _T_from_pb(position: Sequence[float], quat_xyzw: Sequence[float]) -> np.ndarray:
    """(4, 4) pose of a pybullet position and (x, y, z, w) quaternion."""
    x, y, z, w = quat_xyzw
    T = np.eye(4)
    T[:3, :3] = R_from_quat_wxyz((w, x, y, z))
    T[:3, 3] = position
    return T


# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Contact:
    """One contact point between body A and body B (pybullet's getContactPoints).

    ``position_on_a``/``position_on_b``: (3,) world points; ``normal_on_b``: (3,) unit
    normal pointing from B towards A; ``distance``: signed separation (negative when
    penetrating), m; ``normal_force``: N; ``link_a``/``link_b``: link indices (-1 base).
    """

    body_a: int
    body_b: int
    link_a: int
    link_b: int
    position_on_a: np.ndarray
    position_on_b: np.ndarray
    normal_on_b: np.ndarray
    distance: float
    normal_force: float


@dataclass(frozen=True)
class JointInfo:
    """A joint of a body: its index, name, child link name, type and limits."""

    index: int
    name: str
    link_name: str
    type: int
    lower: float
    upper: float
    max_force: float
    max_velocity: float


class World:
    """A pybullet world with manip's conventions (link frames, (4, 4) poses, SI units).

    Use as a context manager, or call ``close()``; a closed world's methods fail.
    ``time`` is the simulated time in seconds (``steps * config.timestep``).
    """

    def __init__(self, config: SimConfig | None = None) -> None:
        self.config = config if config is not None else SimConfig()
        pb = pybullet_module()
        from pybullet_utils import bullet_client

        self.pb = pb
        with quiet_fds():
            self.client = bullet_client.BulletClient(connection_mode=pb.DIRECT)
        self.client.setTimeStep(self.config.timestep)
        self.client.setGravity(0.0, 0.0, self.config.gravity)
        self.client.setPhysicsEngineParameter(numSolverIterations=self.config.solver_iterations)
        self.steps = 0  # timesteps passed (``time``), stepped or ``elapse``d
        self.stepped = 0  # timesteps the physics integrated
        self._inertial: dict[int, np.ndarray] = {}  # body -> T_link_com of its base
        self._closed = False

    # ---------------------------------------------------------------- life cycle

    def reset(self, config: SimConfig | None = None) -> None:
        """Empty the world and start again (with ``config``, else the current one), as a
        new ``World`` would but without a new physics server: connecting one costs more
        than a short trial's physics. Every body and constraint is gone, ``steps`` is 0."""
        if self._closed:
            raise RuntimeError("reset of a closed World")
        if config is not None:
            self.config = config
        self.client.resetSimulation()
        self.client.setTimeStep(self.config.timestep)
        self.client.setGravity(0.0, 0.0, self.config.gravity)
        self.client.setPhysicsEngineParameter(numSolverIterations=self.config.solver_iterations)
        self.steps = 0
        self._inertial.clear()

    def close(self) -> None:
        """Disconnect the client (idempotent)."""
        if not self._closed:
            self._closed = True
            with contextlib.suppress(Exception):
                self.client.disconnect()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # a forgotten world must not keep its physics server
        with contextlib.suppress(Exception):
            self.close()

    @property
    def time(self) -> float:
        return self.steps * self.config.timestep

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` timesteps."""
        for _ in range(int(n)):
            self.client.stepSimulation()
        self.steps += int(n)
        self.stepped += int(n)

    def steps_for(self, seconds: float) -> int:
        """Number of timesteps covering ``seconds`` (at least 1)."""
        return max(1, round(seconds / self.config.timestep))

    def elapse(self, n: int) -> None:
        """Count ``n`` timesteps as passed without integrating the physics.

        Only for a caller that has itself put every moving body where those steps would
        have taken it, while nothing else moves and nothing touches (``clearance``,
        ``at_rest``): the free-space skips of ``manipcli.sim.tactile``.
        """
        self.steps += int(n)

    def clearance(
        self, body: int, max_distance: float, links: Sequence[int] | None = None
    ) -> float:
        """Smallest distance (m) between ``body`` (only its ``links``, if given) and every
        other body, from the current poses; ``max_distance`` if nothing is that close.

        Negative when penetrating. Contacts of a body with itself are not counted.
        """
        c = self.client
        best = float(max_distance)
        for i in range(c.getNumBodies()):
            other = c.getBodyUniqueId(i)
            if other == body:
                continue
            for link in links if links is not None else (None,):
                kwargs = {} if link is None else {"linkIndexA": int(link)}
                for p in c.getClosestPoints(body, other, float(max_distance), **kwargs):
                    best = min(best, float(p[8]))
        return best

    def at_rest(
        self, exclude: int | None = None, linear: float = 1e-3, angular: float = 1e-2
    ) -> bool:
        """Whether every dynamic body (but ``exclude``) is still: base speed below
        ``linear`` m/s and ``angular`` rad/s, and every joint slower than ``angular``.

        A still body with nothing approaching it stays where it is, so time may pass for
        it without stepping (``elapse``).
        """
        c = self.client
        for i in range(c.getNumBodies()):
            other = c.getBodyUniqueId(i)
            if other == exclude or c.getDynamicsInfo(other, -1)[0] <= 0.0:
                continue
            lin, ang = c.getBaseVelocity(other)
            if np.linalg.norm(lin) > linear or np.linalg.norm(ang) > angular:
                return False
            n = c.getNumJoints(other)
            if n and any(abs(s[1]) > angular for s in c.getJointStates(other, range(n))):
                return False
        return True

    # ---------------------------------------------------------------- bodies

    def _register(self, body: int) -> int:
        info = self.client.getDynamicsInfo(body, -1)
        self._inertial[body] = _T_from_pb(info[3], info[4])
        return body

    def add_plane(self, z: float = 0.0, friction: float | None = None) -> int:
        """A static infinite plane (the table) with its surface at height ``z``; body id."""
        pb = self.pb
        shape = self.client.createCollisionShape(pb.GEOM_PLANE)
        body = self.client.createMultiBody(0.0, shape, -1, [0.0, 0.0, z])
        self.set_friction(body, self.config.lateral_friction if friction is None else friction)
        return self._register(body)

    def add_box(
        self,
        size: Sequence[float],
        T_world_box: np.ndarray,
        mass: float = 0.1,
        color: Sequence[float] = (0.8, 0.3, 0.2, 1.0),
        friction: float | None = None,
    ) -> int:
        """A box of full side lengths ``size`` (3,) centred at ``T_world_box``; body id.

        ``mass`` 0 makes it static.
        """
        pb = self.pb
        half = [0.5 * float(s) for s in size]
        col = self.client.createCollisionShape(pb.GEOM_BOX, halfExtents=half)
        vis = self.client.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=list(color))
        pos, orn = _pb_from_T(T_world_box)
        body = self.client.createMultiBody(float(mass), col, vis, pos, orn)
        self.set_friction(body, self.config.lateral_friction if friction is None else friction)
        return self._register(body)

    def load_urdf(
        self, path: Path | str, T_world_base: np.ndarray, fixed: bool = False, flags: int = 0
    ) -> int:
        """Load a URDF with its base link frame at ``T_world_base`` (4, 4); body id."""
        pos, orn = _pb_from_T(T_world_base)
        with quiet_fds((1,)):  # pybullet prints URDF parser remarks to stdout
            body = self.client.loadURDF(
                str(path),
                pos,
                orn,
                useFixedBase=bool(fixed),
                flags=int(flags) | self.pb.URDF_USE_INERTIA_FROM_FILE,
            )
        if body < 0:
            raise RuntimeError(f"pybullet could not load {path}")
        return self._register(body)

    def load_object(self, model: ObjectModel, T_world_obj: np.ndarray, fixed: bool = False) -> int:
        """Load an object model (its ``model.urdf``) at ``T_world_obj``; body id.

        Every link gets ``config.lateral_friction``.
        """
        body = self.load_urdf(model.urdf_path, T_world_obj, fixed=fixed)
        self.set_friction(body, self.config.lateral_friction, links=self.link_indices(body))
        return body

    def remove_body(self, body: int) -> None:
        self.client.removeBody(body)
        self._inertial.pop(body, None)

    def set_friction(self, body: int, lateral: float, links: Sequence[int] | None = None) -> None:
        """Set the lateral friction coefficient of ``links`` of ``body`` (default: base)."""
        for link in links if links is not None else [-1]:
            self.client.changeDynamics(body, link, lateralFriction=float(lateral))

    def link_indices(self, body: int) -> list[int]:
        """Every link index of ``body``: -1 (the base) then 0 .. n-1."""
        return [-1, *range(self.client.getNumJoints(body))]

    def mass(self, body: int, link: int = -1) -> float:
        return float(self.client.getDynamicsInfo(body, link)[0])

    # ---------------------------------------------------------------- poses

    def body_pose(self, body: int) -> np.ndarray:
        """(4, 4) ``T_world_body``: the pose of the body's base link frame."""
        pos, orn = self.client.getBasePositionAndOrientation(body)
        return _T_from_pb(pos, orn) @ inv(self._inertial[body])

    def set_body_pose(
        self, body: int, T_world_body: np.ndarray, zero_velocity: bool = True
    ) -> None:
        """Teleport the base link frame to ``T_world_body`` (and stop it by default)."""
        pos, orn = _pb_from_T(np.asarray(T_world_body) @ self._inertial[body])
        self.client.resetBasePositionAndOrientation(body, pos, orn)
        if zero_velocity:
            self.client.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def body_velocity(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """Linear (3,) m/s and angular (3,) rad/s velocity of the base's centre of mass."""
        lin, ang = self.client.getBaseVelocity(body)
        return np.asarray(lin, dtype=float), np.asarray(ang, dtype=float)

    def body_com(self, body: int) -> np.ndarray:
        """(3,) world position of the base's centre of mass (where its velocity is given)."""
        return np.asarray(self.client.getBasePositionAndOrientation(body)[0], dtype=float)

    def set_body_velocity(
        self, body: int, linear: Sequence[float], angular: Sequence[float]
    ) -> None:
        """Set the base's linear (3,) m/s and angular (3,) rad/s velocity (its centre of mass)."""
        self.client.resetBaseVelocity(body, [float(v) for v in linear], [float(v) for v in angular])

    def link_pose(self, body: int, link: int) -> np.ndarray:
        """(4, 4) pose of a link frame (``link`` -1 is the base)."""
        if link == -1:
            return self.body_pose(body)
        state = self.client.getLinkState(body, link, computeForwardKinematics=True)
        return _T_from_pb(state[4], state[5])

    def aabb(self, body: int, link: int | None = None) -> np.ndarray:
        """(2, 3) world axis-aligned bounds of a link, or of the whole body if None."""
        if link is not None:
            lo, hi = self.client.getAABB(body, link)
            return np.array([lo, hi], dtype=float)
        boxes = [self.aabb(body, i) for i in self.link_indices(body)]
        return np.array([np.min([b[0] for b in boxes], 0), np.max([b[1] for b in boxes], 0)])

    # ---------------------------------------------------------------- kinematic drive

    def add_fixed_constraint(self, body: int, T_world_body: np.ndarray, max_force: float) -> int:
        """Hold ``body``'s base link frame at ``T_world_body`` with at most ``max_force`` N.

        The body stays dynamic (it collides, pushes and can be pushed back by more than
        ``max_force``), so this is how hands are driven kinematically. Constraint id.
        """
        com_pos, com_orn = _pb_from_T(inv(self._inertial[body]))  # T_com_link
        pos, orn = _pb_from_T(T_world_body)
        cid = self.client.createConstraint(
            body,
            -1,
            -1,
            -1,
            self.pb.JOINT_FIXED,
            [0.0, 0.0, 0.0],
            parentFramePosition=com_pos,
            childFramePosition=pos,
            parentFrameOrientation=com_orn,
            childFrameOrientation=orn,
        )
        self.client.changeConstraint(cid, maxForce=float(max_force))
        return cid

    def move_constraint(self, cid: int, T_world_body: np.ndarray, max_force: float) -> None:
        """Change the target pose of a fixed constraint made by ``add_fixed_constraint``."""
        pos, orn = _pb_from_T(T_world_body)
        self.client.changeConstraint(
            cid, jointChildPivot=pos, jointChildFrameOrientation=orn, maxForce=float(max_force)
        )

    def remove_constraint(self, cid: int) -> None:
        self.client.removeConstraint(cid)

    # ---------------------------------------------------------------- joints

    def joints(self, body: int) -> list[JointInfo]:
        """Every joint of ``body``, in index order."""
        out = []
        for i in range(self.client.getNumJoints(body)):
            info = self.client.getJointInfo(body, i)
            out.append(
                JointInfo(
                    index=i,
                    name=info[1].decode(),
                    link_name=info[12].decode(),
                    type=info[2],
                    lower=float(info[8]),
                    upper=float(info[9]),
                    max_force=float(info[10]),
                    max_velocity=float(info[11]),
                )
            )
        return out

    def joint_indices(self, body: int, names: Sequence[str]) -> list[int]:
        """Indices of the joints called ``names``; KeyError naming a missing one."""
        by_name = {j.name: j.index for j in self.joints(body)}
        missing = [n for n in names if n not in by_name]
        if missing:
            raise KeyError(f"body {body} has no joint {missing[0]!r} (joints: {sorted(by_name)})")
        return [by_name[n] for n in names]

    def joint_positions(self, body: int, joints: Sequence[int]) -> np.ndarray:
        """(len(joints),) float joint positions."""
        return np.array([s[0] for s in self.client.getJointStates(body, list(joints))], dtype=float)

    def joint_velocities(self, body: int, joints: Sequence[int]) -> np.ndarray:
        """(len(joints),) float joint velocities."""
        return np.array([s[1] for s in self.client.getJointStates(body, list(joints))], dtype=float)

    def reset_joints(
        self,
        body: int,
        joints: Sequence[int],
        positions: Sequence[float],
        velocities: Sequence[float] | None = None,
    ) -> None:
        """Teleport joints to ``positions`` with ``velocities`` (default zero; no physics)."""
        vel = [0.0] * len(joints) if velocities is None else velocities
        for j, q, v in zip(joints, positions, vel, strict=True):
            self.client.resetJointState(body, j, float(q), float(v))

    def drive_joints(
        self,
        body: int,
        joints: Sequence[int],
        targets: Sequence[float],
        max_force: float,
        max_velocity: float | None = None,
    ) -> None:
        """Position-control ``joints`` towards ``targets`` with at most ``max_force`` each.

        A joint blocked by contact pushes with ``max_force`` (N for prismatic joints), so
        this is also force control of a closing gripper.
        """
        for j, q in zip(joints, targets, strict=True):
            kwargs: dict[str, float] = {"targetPosition": float(q), "force": float(max_force)}
            if max_velocity is not None:
                kwargs["maxVelocity"] = float(max_velocity)
            self.client.setJointMotorControl2(body, j, self.pb.POSITION_CONTROL, **kwargs)

    # ---------------------------------------------------------------- contacts

    def _contacts(self, points: Sequence[tuple]) -> list[Contact]:
        return [
            Contact(
                body_a=p[1],
                body_b=p[2],
                link_a=p[3],
                link_b=p[4],
                position_on_a=np.asarray(p[5], dtype=float),
                position_on_b=np.asarray(p[6], dtype=float),
                normal_on_b=np.asarray(p[7], dtype=float),
                distance=float(p[8]),
                normal_force=float(p[9]),
            )
            for p in points
        ]

    def contacts(self, body_a: int, body_b: int | None = None) -> list[Contact]:
        """Contact points of ``body_a`` (with ``body_b`` only, if given) from the last step."""
        if body_b is None:
            return self._contacts(self.client.getContactPoints(bodyA=body_a))
        return self._contacts(self.client.getContactPoints(bodyA=body_a, bodyB=body_b))

    def touching_links(
        self, body_a: int, body_b: int | None = None, max_distance: float = 0.0
    ) -> set[int]:
        """Link indices of ``body_a`` with a contact point (from the last step) at most
        ``max_distance`` apart from another body (``body_b`` only, if given).

        What ``contacts`` gives, reduced to the links, without building the points: the
        cheap test a guarded move makes after every step.
        """
        if body_b is None:
            points = self.client.getContactPoints(bodyA=body_a)
        else:
            points = self.client.getContactPoints(bodyA=body_a, bodyB=body_b)
        return {p[3] for p in points if p[2] != body_a and p[8] <= max_distance}

    def closest_points(self, body_a: int, body_b: int, max_distance: float = 0.0) -> list[Contact]:
        """Pairs of points of A and B closer than ``max_distance`` (negative: penetration).

        Computed from the current poses, without stepping (``normal_force`` is 0).
        """
        return self._contacts(
            self.client.getClosestPoints(bodyA=body_a, bodyB=body_b, distance=float(max_distance))
        )

    def penetration(self, body_a: int, body_b: int, margin: float = 0.0) -> float:
        """Deepest overlap of A and B in metres (0 when they are more than ``margin`` apart)."""
        points = self.closest_points(body_a, body_b, margin)
        return max([0.0, *(-p.distance for p in points)])
