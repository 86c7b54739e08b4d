"""Franka Emika Panda kinematics in numpy: forward kinematics, Jacobian, damped least-squares IK.

The chain repeats ``pybullet_data/franka_panda/panda.urdf`` (joint origins xyz/rpy, every
joint turning about its local +z); a test checks the link poses against pybullet's. The
*hand frame* is the one of manip's ``parallel-jaw`` hand: the Panda hand's palm face,
0.0584 m along the ``panda_hand`` link's +z (fingers close along ±y, +z approaches), so
the grasps in ``grasps/*.toml`` (recorded for that hand) apply to the arm unchanged.

pybullet's ``calculateInverseKinematics`` ignores joint limits, so the IK here is our own:
damped least squares with the limits enforced at every iteration (clamping), a few
restarts from seeded random configurations, and an optional frozen joint (the redundant
degree of freedom θ of the paper's task-space lattice).

Published limits (Franka Control Interface datasheet): velocity, acceleration and jerk
per joint, used by the time-parameterization (``manipcli.conveyor.timing``).
"""

from __future__ import annotations

import numpy as np

from manipcli.transforms import R_from_rpy

N_JOINTS = 7
#: joint limits (rad), from panda.urdf
LOWER = np.array([-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671])
UPPER = np.array([2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671])
#: Franka datasheet limits: velocity (rad/s), acceleration (rad/s²), jerk (rad/s³)
MAX_VELOCITY = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
MAX_ACCELERATION = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
MAX_JERK = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
#: the paper's redundant degree of freedom θ: the upper-arm roll (joint 3), as on the PR2
REDUNDANT_JOINT = 2

# (xyz, rpy) of each revolute joint's origin in its parent link, panda_joint1..7
_JOINT_ORIGINS = [
    ((0.0, 0.0, 0.333), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.0), (-np.pi / 2, 0.0, 0.0)),
    ((0.0, -0.316, 0.0), (np.pi / 2, 0.0, 0.0)),
    ((0.0825, 0.0, 0.0), (np.pi / 2, 0.0, 0.0)),
    ((-0.0825, 0.384, 0.0), (-np.pi / 2, 0.0, 0.0)),
    ((0.0, 0.0, 0.0), (np.pi / 2, 0.0, 0.0)),
    ((0.088, 0.0, 0.0), (np.pi / 2, 0.0, 0.0)),
]


def _origin(xyz, rpy) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R_from_rpy(*rpy)
    T[:3, 3] = xyz
    return T


_ORIGINS = np.array([_origin(x, r) for x, r in _JOINT_ORIGINS])
#: panda_link7 → panda_hand link (flange 0.107 m, then −45° about z)
T_LINK7_PANDAHAND = _origin((0.0, 0.0, 0.107), (0.0, 0.0, -np.pi / 4))
#: panda_hand link → manip's hand frame (the palm face where the fingers are mounted)
T_PANDAHAND_HAND = _origin((0.0, 0.0, 0.0584), (0.0, 0.0, 0.0))
T_LINK7_HAND = T_LINK7_PANDAHAND @ T_PANDAHAND_HAND

#: a comfortable waiting configuration (elbow up, hand pointing down)
READY = np.array([0.0, -0.5, 0.0, -2.2, 0.0, 1.7, np.pi / 4])
#: the conveyor's waiting configuration: hand pulled back, pointing down, close to the belt
#: but outside the belt's footprint (so out of the perception's way), as in the paper
WAIT = np.array([0.0, -1.5, 0.0, -2.9, 0.0, 1.6, np.pi / 4])


def link_frames(q: np.ndarray, T_world_base: np.ndarray | None = None) -> np.ndarray:
    """(8, 4, 4) world poses of panda_link1..7 and of the hand frame, for joints ``q`` (7,)."""
    out = np.empty((8, 4, 4))
    T = np.eye(4) if T_world_base is None else np.asarray(T_world_base, dtype=float)
    cs = np.cos(q)
    sn = np.sin(q)
    for i in range(N_JOINTS):
        M = T @ _ORIGINS[i]
        # M @ Rz(q): only the first two columns change
        c, s = cs[i], sn[i]
        col0 = M[:, 0] * c + M[:, 1] * s
        M[:, 1] = M[:, 1] * c - M[:, 0] * s
        M[:, 0] = col0
        out[i] = M
        T = M
    out[7] = T @ T_LINK7_HAND
    return out


def link_frames_batch(Q: np.ndarray, T_world_base: np.ndarray | None = None) -> np.ndarray:
    """(N, 8, 4, 4) ``link_frames`` of N configurations ``Q`` (N, 7) at once (vectorised)."""
    Q = np.asarray(Q, dtype=float).reshape(-1, N_JOINTS)
    n = len(Q)
    out = np.empty((n, 8, 4, 4))
    base = np.eye(4) if T_world_base is None else np.asarray(T_world_base, dtype=float)
    T = np.broadcast_to(base, (n, 4, 4))
    cs = np.cos(Q)
    sn = np.sin(Q)
    for i in range(N_JOINTS):
        M = T @ _ORIGINS[i]
        c, s = cs[:, i, None], sn[:, i, None]
        col0 = M[:, :, 0] * c + M[:, :, 1] * s
        M[:, :, 1] = M[:, :, 1] * c - M[:, :, 0] * s
        M[:, :, 0] = col0
        out[:, i] = M
        T = M
    out[:, 7] = T @ T_LINK7_HAND
    return out


def fk(q: np.ndarray, T_world_base: np.ndarray | None = None) -> np.ndarray:
    """(4, 4) world pose of the hand frame."""
    return link_frames(q, T_world_base)[7]


def jacobian(frames: np.ndarray) -> np.ndarray:
    """(6, 7) geometric Jacobian of the hand frame (rows: linear, angular) from ``link_frames``."""
    p = frames[7][:3, 3]
    z = frames[:7, :3, 2]
    o = frames[:7, :3, 3]
    J = np.empty((6, N_JOINTS))
    J[:3] = np.cross(z, p - o).T
    J[3:] = z.T
    return J


def pose_error(T: np.ndarray, T_target: np.ndarray) -> np.ndarray:
    """(6,) error (position, rotation vector) taking ``T`` to ``T_target``, world frame."""
    e = np.empty(6)
    e[:3] = T_target[:3, 3] - T[:3, 3]
    R = T_target[:3, :3] @ T[:3, :3].T
    cos = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    angle = np.arccos(cos)
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = np.sin(angle)
    if s > 1e-6:
        e[3:] = axis * (angle / (2.0 * s))
    elif cos > 0:
        e[3:] = 0.5 * axis
    else:  # half a turn: axis from the diagonal
        d = np.sqrt(np.maximum((np.diag(R) + 1.0) / 2.0, 0.0))
        e[3:] = np.pi * d
    return e


def ik(
    T_world_target: np.ndarray,
    q0: np.ndarray,
    T_world_base: np.ndarray | None = None,
    *,
    frozen: int | None = None,
    max_iterations: int = 60,
    tol_position: float = 1e-4,
    tol_rotation: float = 1e-3,
    damping: float = 0.05,
    lower: np.ndarray = LOWER,
    upper: np.ndarray = UPPER,
) -> np.ndarray | None:
    """Joints (7,) putting the hand frame at ``T_world_target``, within limits, or None.

    Damped least squares from ``q0``, each step clamped into [lower, upper] (so the
    answer always respects the limits). ``frozen``: a joint index kept at ``q0``'s value.
    """
    q = np.clip(np.asarray(q0, dtype=float).copy(), lower, upper)
    free = np.ones(N_JOINTS, dtype=bool)
    if frozen is not None:
        free[frozen] = False
    lam2 = damping**2
    for _ in range(max_iterations):
        frames = link_frames(q, T_world_base)
        e = pose_error(frames[7], T_world_target)
        if np.linalg.norm(e[:3]) < tol_position and np.linalg.norm(e[3:]) < tol_rotation:
            return q
        J = jacobian(frames)[:, free]
        dq = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), e)
        step = np.max(np.abs(dq))
        if step > 0.5:  # keep the linearisation honest
            dq *= 0.5 / step
        q[free] = np.clip(q[free] + dq, lower[free], upper[free])
    return None


def ik_batch(
    T_targets: np.ndarray,
    Q0: np.ndarray,
    T_world_base: np.ndarray | None = None,
    *,
    frozen: int | None = None,
    iterations: int = 6,
    tol_position: float = 1e-3,
    tol_rotation: float = 1e-2,
    damping: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """``ik`` for N targets (N, 4, 4) from N seeds (N, 7) at once, for small moves.

    A few vectorised damped least-squares steps (the lattice search's successors lie a
    step away from their parent, so a few suffice), limits clamped at every step.
    Returns the joints (N, 7) and a bool mask (N,) of those within tolerance.
    """
    Q = np.clip(np.asarray(Q0, dtype=float).copy(), LOWER, UPPER)
    T_targets = np.asarray(T_targets, dtype=float)
    n = len(Q)
    free = np.ones(N_JOINTS, dtype=bool)
    if frozen is not None:
        free[frozen] = False
    lam2 = damping**2
    ok = np.zeros(n, dtype=bool)
    for _ in range(iterations + 1):
        F = link_frames_batch(Q, T_world_base)
        H = F[:, 7]
        e = np.empty((n, 6))
        e[:, :3] = T_targets[:, :3, 3] - H[:, :3, 3]
        R = T_targets[:, :3, :3] @ np.transpose(H[:, :3, :3], (0, 2, 1))
        # small-angle rotation error (the moves are small): vee of the skew part
        e[:, 3] = 0.5 * (R[:, 2, 1] - R[:, 1, 2])
        e[:, 4] = 0.5 * (R[:, 0, 2] - R[:, 2, 0])
        e[:, 5] = 0.5 * (R[:, 1, 0] - R[:, 0, 1])
        ok = (
            (np.linalg.norm(e[:, :3], axis=1) < tol_position)
            & (np.linalg.norm(e[:, 3:], axis=1) < tol_rotation)
            & (np.einsum("nii->n", R) > 1.0)
        )  # and not a half turn away
        if ok.all():
            break
        p = H[:, :3, 3]
        z = F[:, :7, :3, 2]
        o = F[:, :7, :3, 3]
        J = np.empty((n, 6, N_JOINTS))
        J[:, :3] = np.transpose(np.cross(z, p[:, None] - o), (0, 2, 1))
        J[:, 3:] = np.transpose(z, (0, 2, 1))
        Jf = J[:, :, free]
        A = Jf @ np.transpose(Jf, (0, 2, 1)) + lam2 * np.eye(6)
        dq = np.einsum("nji,nj->ni", Jf, np.linalg.solve(A, e[..., None])[..., 0])
        Q[:, free] = np.clip(Q[:, free] + dq, LOWER[free], UPPER[free])
    return Q, ok


def ik_restarts(
    T_world_target: np.ndarray,
    q0: np.ndarray,
    rng: np.random.Generator,
    T_world_base: np.ndarray | None = None,
    *,
    restarts: int = 4,
    accept=None,
) -> np.ndarray | None:
    """``ik`` from ``q0``, then from up to ``restarts`` seeded random starts near it.

    ``accept(q) -> bool`` (optional) rejects solutions, e.g. in collision.
    """
    for k in range(restarts + 1):
        start = q0 if k == 0 else np.clip(q0 + rng.normal(0.0, 0.6, N_JOINTS), LOWER, UPPER)
        q = ik(T_world_target, start, T_world_base)
        if q is not None and (accept is None or accept(q)):
            return q
    return None
