"""Rendering a ``CameraModel``'s registered colour and depth images with pybullet.

pybullet's TinyRenderer (``ER_TINY_RENDERER``, CPU, no display needed) draws the world
through OpenGL-style view and projection matrices; this module builds them from the
pinhole model, and turns the returned depth buffer into metres along the optical axis.
No segmentation mask is given out: perception must find the objects itself.

OpenGL's camera looks along -z with y up; the pinhole frame looks along +z with y down,
so ``T_world_gl = T_world_camera @ diag(1, -1, -1, 1)``. The projection makes pixel
(u, v) (integers, row 0 at the top) the one OpenCV's ``u = fx x/z + cx, v = fy y/z + cy``
names. TinyRenderer samples pixel (u, v) at the NDC point (2u/w - 1, 1 - 2(v+1)/h)
(measured: with the textbook half-pixel centres, back-projected planes came out half a
pixel's depth step off, 2 mm at 320×240; with these offsets the error is below 0.01 mm;
tests/test_conveyor_perception.py checks it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from manipcli.conveyor.camera import CameraModel, Frame, kinect_depth_noise
from manipcli.transforms import inv

if TYPE_CHECKING:
    from manipcli.sim.world import World

_GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])


def view_matrix(camera: CameraModel) -> list[float]:
    """pybullet's view matrix (16 floats, column-major) of the camera's pose."""
    V = inv(camera.T_world_camera @ _GL_FROM_CV)
    return [float(v) for v in V.flatten(order="F")]


def projection_matrix(camera: CameraModel) -> list[float]:
    """pybullet's projection matrix (16 floats, column-major) of the pinhole intrinsics."""
    w, h, n, f = camera.width, camera.height, camera.near, camera.far
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * camera.fx / w
    P[0, 2] = 1.0 - 2.0 * camera.cx / w
    P[1, 1] = 2.0 * camera.fy / h
    P[1, 2] = (2.0 * camera.cy + 2.0) / h - 1.0
    P[2, 2] = -(f + n) / (f - n)
    P[2, 3] = -2.0 * f * n / (f - n)
    P[3, 2] = -1.0
    return [float(v) for v in P.flatten(order="F")]


def render(
    world: World,
    camera: CameraModel,
    t: float | None = None,
    rng: np.random.Generator | None = None,
) -> Frame:
    """Render the camera's colour and depth images of ``world`` (TinyRenderer).

    ``t``: the frame's time stamp (default the world's simulated time). ``rng``: when given,
    Kinect-like axial depth noise is added (``kinect_depth_noise``). Depth beyond ``far``
    (nothing hit) is NaN.
    """
    pb = world.pb
    _, _, rgba, depth_buffer, _ = world.client.getCameraImage(
        camera.width,
        camera.height,
        viewMatrix=view_matrix(camera),
        projectionMatrix=projection_matrix(camera),
        renderer=pb.ER_TINY_RENDERER,
        flags=pb.ER_NO_SEGMENTATION_MASK,
        shadow=0,
    )
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(camera.height, camera.width, 4)[..., :3]
    d = np.asarray(depth_buffer, dtype=np.float64).reshape(camera.height, camera.width)
    n, f = camera.near, camera.far
    z = f * n / (f - (f - n) * d)  # the depth buffer is non-linear in z
    z[d >= 1.0 - 1e-7] = np.nan  # the far plane: no return
    depth = z.astype(np.float32)
    if rng is not None:
        depth = kinect_depth_noise(depth, rng)
    return Frame(
        t=world.time if t is None else float(t), rgb=np.ascontiguousarray(rgb), depth=depth
    )
