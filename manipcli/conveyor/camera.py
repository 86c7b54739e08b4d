"""The RGB-D camera: a pinhole model with Kinect-like intrinsics, and the frames it delivers.

Camera frame (OpenCV style): x right, y down, z forward along the optical axis; a pixel
(u, v) at depth z (metres along z) is the point ``z * ((u - cx) / fx, (v - cy) / fy, 1)``.
``T_world_camera`` is the pose of that frame in the world.

The default intrinsics are the Kinect v1's (640×480, fx = fy = 525, principal point at the
image centre, as in the usual ROS calibration), its depth range 0.3–4 m (``near``/``far``),
and ``kinect_depth_noise`` its axial noise model (σ grows with the square of the depth).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Kinect v1 focal length at 640×480, pixels
KINECT_FOCAL = 525.0
#: axial noise σ(z) = KINECT_NOISE_COEFF * z², metres (Nguyen, Izadi and Lovell 2012: 1.4 mm at 1 m)
KINECT_NOISE_COEFF = 1.4e-3


@dataclass(frozen=True, eq=False)  # an array inside: identity equality
class CameraModel:
    """A pinhole camera in the world (see the module docstring for the frame)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    T_world_camera: np.ndarray  # (4, 4) float
    near: float = 0.3
    far: float = 4.0

    @classmethod
    def kinect(cls, T_world_camera: np.ndarray, width: int = 640, height: int = 480) -> CameraModel:
        """Kinect-like intrinsics scaled to ``width``×``height`` (525 px focal at 640 wide)."""
        f = KINECT_FOCAL * width / 640.0
        return cls(
            width=int(width),
            height=int(height),
            fx=f,
            fy=f * (height / 480.0) / (width / 640.0),
            cx=(width - 1) / 2.0,
            cy=(height - 1) / 2.0,
            T_world_camera=np.asarray(T_world_camera, dtype=float),
        )

    def rays(self, stride: int = 1) -> np.ndarray:
        """(h', w', 3) float: world-frame direction of every ``stride``-th pixel, scaled so
        that ``origin + depth * ray`` is the pixel's world point (depth along the optical axis).
        """
        u = np.arange(0, self.width, stride, dtype=float)
        v = np.arange(0, self.height, stride, dtype=float)
        uu, vv = np.meshgrid(u, v)
        rays_cam = np.stack(
            [(uu - self.cx) / self.fx, (vv - self.cy) / self.fy, np.ones_like(uu)], axis=-1
        )
        return rays_cam @ self.T_world_camera[:3, :3].T

    @property
    def origin(self) -> np.ndarray:
        """(3,) float: the optical centre in the world."""
        return self.T_world_camera[:3, 3].copy()

    def backproject(self, depth: np.ndarray) -> np.ndarray:
        """(h, w) depth along z, metres -> (h, w, 3) world points (NaN where depth is NaN)."""
        depth = np.asarray(depth, dtype=float)
        if depth.shape != (self.height, self.width):
            raise ValueError(f"depth has shape {depth.shape}, expected {(self.height, self.width)}")
        return self.origin + depth[..., None] * self.rays()

    def project(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) world points -> (n, 3) float: pixel u, v and depth z (z <= 0: behind)."""
        T = self.T_world_camera
        p = (np.asarray(points, dtype=float) - T[:3, 3]) @ T[:3, :3]
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * p[:, 0] / z + self.cx
            v = self.fy * p[:, 1] / z + self.cy
        return np.column_stack([u, v, z])


@dataclass(frozen=True, eq=False)  # arrays inside: identity equality
class Frame:
    """One registered RGB-D image."""

    t: float  # simulated time of capture, s
    rgb: np.ndarray  # (h, w, 3) uint8
    depth: np.ndarray  # (h, w) float32, metres along the optical axis, NaN = no return


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) ``T_world_camera`` of a camera at ``eye`` (3,) whose optical axis points at
    ``target`` (3,), image "up" towards ``up`` (3,) (its y axis, pointing down, away from it).
    """
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: the optical axis is parallel to 'up'")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def kinect_depth_noise(depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``depth`` (h, w) with Kinect-like axial noise, σ = KINECT_NOISE_COEFF · z² (float32)."""
    depth = np.asarray(depth, dtype=np.float32)
    sigma = KINECT_NOISE_COEFF * depth.astype(float) ** 2
    noisy = depth + (rng.standard_normal(depth.shape) * np.nan_to_num(sigma)).astype(np.float32)
    return noisy.astype(np.float32)
