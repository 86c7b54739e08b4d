"""Rigid transforms, with the conventions of docs/conventions.md.

- A pose is a (4, 4) float64 array ``T_a_b``: the pose of frame b in frame a, mapping
  points from b to a, so ``T_world_obj @ T_obj_grasp`` is ``T_world_grasp``.
- Quaternions inside manip are (w, x, y, z), scalar first. pybullet's (x, y, z, w)
  appears only in ``manipcli.sim``; Foxglove messages name their fields, so the run
  writer converts by name.
- Euler angles are roll, pitch, yaw about the fixed x, y, z axes (extrinsic xyz, the
  same as ROS's RPY): ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
"""

from __future__ import annotations

import numpy as np


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def R_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(3, 3) rotation for fixed-axis roll, pitch, yaw."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def rpy_from_R(R: np.ndarray) -> np.ndarray:
    """(3,) roll, pitch, yaw of a rotation matrix (inverse of ``R_from_rpy``)."""
    pitch = np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))
    if abs(np.cos(pitch)) > 1e-9:
        roll = np.arctan2(R[2, 1], R[2, 2])
        yaw = np.arctan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put all of the rotation about z into yaw
        roll = 0.0
        yaw = np.arctan2(-R[0, 1], R[1, 1])
    return np.array([roll, pitch, yaw])


def T_from_xyz_rpy(xyz, rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(4, 4) pose from a translation and fixed-axis roll, pitch, yaw."""
    T = np.eye(4)
    T[:3, :3] = R_from_rpy(*rpy)
    T[:3, 3] = np.asarray(xyz, dtype=float)
    return T


def xyz_rpy_from_T(T: np.ndarray) -> np.ndarray:
    """(6,) x, y, z, roll, pitch, yaw of a pose."""
    return np.concatenate([T[:3, 3], rpy_from_R(T[:3, :3])])


def T_planar(x: float, y: float, theta: float, z: float = 0.0) -> np.ndarray:
    """Pose of a planar (x, y, θ) object pose on the table, at height z."""
    return T_from_xyz_rpy((x, y, z), (0.0, 0.0, theta))


def quat_wxyz_from_R(R: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix."""
    m = R
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def R_from_quat_wxyz(q) -> np.ndarray:
    """(3, 3) rotation of a quaternion (w, x, y, z); normalises it first."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def T_from_pq(p, q_wxyz) -> np.ndarray:
    """(4, 4) pose from a position and a (w, x, y, z) quaternion."""
    T = np.eye(4)
    T[:3, :3] = R_from_quat_wxyz(q_wxyz)
    T[:3, 3] = np.asarray(p, dtype=float)
    return T


def pq_from_T(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (3,) and (w, x, y, z) quaternion (4,) of a pose."""
    return T[:3, 3].copy(), quat_wxyz_from_R(T[:3, :3])


def inv(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform: ``inv(T_a_b) == T_b_a``."""
    Ti = np.eye(4)
    R = T[:3, :3]
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ T[:3, 3]
    return Ti


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply ``T_a_b`` to (n, 3) points in frame b, giving (n, 3) points in frame a."""
    return points @ T[:3, :3].T + T[:3, 3]


def wrap_angle(a):
    """Angles wrapped into [-π, π)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi
