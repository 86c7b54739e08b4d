"""Figures of the conveyor perception: one 640×480 frame, and one cluster's localization.

The scene: a 2.13 × 0.5 m belt 0.75 m high, a Kinect-like camera (640×480, f = 525 px)
1 m behind its near end and 0.95 m above it, looking down the belt, and three conveyor
objects (a shoe, a spritzer and a big basket, one C1, one C1 and one C2 type) moving at
0.33 m/s, rendered with Kinect-like depth noise at 15 Hz. Frames are rendered once, outside
the timing. ``perception_frame`` is the mean time of ``Perception.process`` over the
frames (the work surface, estimated at the first frame and then every 10 s, is amortised
the same way here as in a run); ``localize`` the mean time of one distance-field
localization (the batch of starting poses and the dogleg refinement). Targets (issue 6):
a frame ≤ 20 ms on this 2-core CPU, rendering excluded (the paper: 53 ms with a GPU).
"""

from __future__ import annotations

import time
from functools import cache
from pathlib import Path

import numpy as np

from benchmarks import figure

_REPO = Path(__file__).resolve().parents[1]
_OBJECTS = [
    ("shoe", -0.3, 0.06, 0.6),
    ("spritzer", 0.05, -0.08, -1.0),
    ("bigbasket", 0.4, 0.0, 2.5),
]
_FRAMES = 8
_RATE = 15.0
_SPEED = 0.33


@cache
def _setup():
    from manipcli.config import PerceptionConfig
    from manipcli.conveyor.camera import CameraModel, look_at
    from manipcli.conveyor.perception import Perception
    from manipcli.objects.model import load_model
    from manipcli.sim.camera import render
    from manipcli.sim.world import World
    from manipcli.transforms import T_from_xyz_rpy, T_planar

    top = 0.75
    names = ["candlestick", "tallbottle", "shoe", "spritzer", "smallbasket", "bigbasket"]
    models = {n: load_model(_REPO / "objects" / n) for n in names}
    camera = CameraModel.kinect(look_at((-1.0, 0.0, 1.7), (0.3, 0.0, top)))
    rng = np.random.default_rng(0)
    frames = []
    with World() as world:
        world.add_plane(0.0)
        world.add_box((2.13, 0.5, 0.05), T_from_xyz_rpy((0, 0, top - 0.025)), mass=0.0)
        bodies = [
            (world.load_object(models[n], np.eye(4), fixed=True), x, y, yaw)
            for n, x, y, yaw in _OBJECTS
        ]
        for k in range(_FRAMES):
            t = k / _RATE
            for body, x, y, yaw in bodies:
                world.set_body_pose(body, T_planar(x + _SPEED * t, y, yaw, z=top))
            frames.append(render(world, camera, t=t, rng=rng))
    perception = Perception(models, PerceptionConfig(), camera, np.array([1.0, 0.0]))
    perception.process(frames[0])  # the first surface estimate and warm caches
    return perception, frames


def _run(clock=time.perf_counter) -> list:
    perception, frames = _setup()
    results = []
    for frame in frames:
        t = clock()
        result = perception.process(frame)
        results.append((1e3 * (clock() - t), result))
    return results


@figure("perception_frame", "ms", repeat=3)
def perception_frame() -> float:
    """Perception of one 640×480 RGB-D frame, 3 objects, rendering excluded (≤ 20 ms)."""
    return float(np.mean([ms for ms, _ in _run()]))


@figure("perception_frame_cpu", "ms", repeat=3)
def perception_frame_cpu() -> float:
    """The same in CPU time of the process (what a busy shared machine does not inflate)."""
    return float(np.mean([ms for ms, _ in _run(time.process_time)]))


@figure("localize", "ms", repeat=3)
def localize() -> float:
    """Distance-field localization of one cluster (starting-pose batch + dogleg)."""
    per_cluster = [r.timings_ms["localize"] / len(r.detections) for _, r in _run() if r.detections]
    return float(np.mean(per_cluster))


@figure("localization_error", "mm", repeat=1)
def localization_error() -> float:
    """Mean position error of the detections against the placed poses (≤ 5 mm)."""
    errors = []
    for k, (_, result) in enumerate(_run()):
        t = k / _RATE
        for det in result.detections:
            truth = [(x + _SPEED * t, y) for n, x, y, _ in _OBJECTS if n == det.object]
            errors.append(1e3 * float(np.hypot(det.x - truth[0][0], det.y - truth[0][1])))
    return float(np.mean(errors))
