"""Figures of the tactile belief state: one belief update and the risk of the MAP goal grasp.

Both run on the paper's 31×31×25 grid at its low initial uncertainty (1 cm, 1 cm, 3°), with
a box of 10×6×4 cm, an uninformative ``ObservationTable`` (the table's cost does not depend
on its values) and four contact readings (three fingertips, one pad), the way a finger-closing
observation looks. Targets (issue 3): update ≤ 2 ms, risk ≤ 1 ms.
"""

from __future__ import annotations

import math
import time
from functools import cache
from types import SimpleNamespace

import numpy as np

from benchmarks import figure

_BOX = (0.10, 0.06, 0.04)


@cache
def _setup():
    import trimesh

    from manipcli.objects.sdf import compute_sdf
    from manipcli.tactile.belief import LOW_UNCERTAINTY, initial_belief
    from manipcli.tactile.grid import GridSpec
    from manipcli.tactile.likelihood import sdf_sampler
    from manipcli.tactile.table import ObservationTable
    from manipcli.transforms import T_planar

    mesh = trimesh.creation.box(_BOX)
    mesh.apply_translation((0.0, 0.0, _BOX[2] / 2))
    sdf = compute_sdf(mesh, resolution=0.004, padding=0.03)
    sdf_sampler(sdf).plane(0.0)  # build the sampler's cache outside the timing
    grid = GridSpec.from_uncertainty(LOW_UNCERTAINTY, symmetry_order=2)
    origin = np.array([0.5, 0.1, 0.3])
    belief = initial_belief(grid, origin, LOW_UNCERTAINTY)
    K = 40
    n = grid.shape
    table = ObservationTable(  # as loaded from disk by the decision loop
        wrt="info-0",
        grid=grid,
        input_hash="benchmark",
        path_u=np.linspace(0.0, 3.0, K),
        first_contact_u=np.full(n, np.inf, np.float32),
        depth_profile=np.zeros((*n, K), np.float32),
        sensor_touch=np.zeros((*n, 0), bool),
        sensor_points=np.zeros((*n, 0, 3), np.float32),
        sensor_normals=np.zeros((*n, 0, 3), np.float32),
        finger_depth=np.zeros((*n, 3), np.float32),
    )
    T_est = T_planar(*origin)
    T_true = T_est @ T_planar(0.008, -0.004, math.radians(2))
    R, t = T_true[:3, :3], T_true[:3, 3]
    hx, hy, hz = (e / 2 for e in _BOX)
    spots = [
        ("f1_tip", "fingertip", (hx, 0.015, hz), (1, 0, 0)),
        ("f2_tip", "fingertip", (hx, -0.015, hz), (1, 0, 0)),
        ("f3_tip", "fingertip", (-hx, 0.0, hz), (-1, 0, 0)),
        ("palm", "pad", (0.0, 0.0, 2 * hz), (0, 0, -1)),  # a pad's normal: into the object
    ]
    # the pad's rectangle as the Barrett's palm pad reports it (``ContactReading.half_axes``)
    palm = 0.5 * np.diag([0.08, 0.08, 0.0])[:2]
    contacts = tuple(
        SimpleNamespace(
            sensor=s,
            kind=k,
            position=R @ np.array(p, float) + t,
            normal=R @ np.array(n, float),
            half_axes=palm @ R.T if k == "pad" else None,
        )
        for s, k, p, n in spots
    )
    obs = SimpleNamespace(
        wrt="info-0",
        T_world_obj_est=T_est,
        stop_u=2.5,
        arm_contact=True,
        T_world_hand=np.eye(4),
        joints=np.zeros(7),
        contacts=contacts,
    )
    action = SimpleNamespace(name="info-0", kind="info", rotate=0.0)
    return belief, action, obs, table, sdf


def _median_ms(fn, n: int = 15) -> float:
    fn()  # warm
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times))


@figure("belief_update", "ms", repeat=3)
def belief_update() -> float:
    """One full belief update (transition + observation, 4 readings) on 31×31×25 (≤ 2 ms).

    The pad reading carries its rectangle, as the simulated hand's do, and is scored by it
    (``likelihood.pad_points``: 3 × 3 points for the palm pad, their mean)."""
    from manipcli.tactile.belief import update

    belief, action, obs, table, sdf = _setup()
    return _median_ms(lambda: update(belief, action, obs, table, sdf))


@figure("risk", "ms", repeat=3)
def risk_map_goal() -> float:
    """Risk of the goal WRT at the MAP pose on 31×31×25 (≤ 1 ms)."""
    from manipcli.grasps.database import GoalRegion
    from manipcli.tactile.belief import risk

    belief = _setup()[0]
    region = GoalRegion(0.01, 0.01, math.radians(10), math.pi)
    return _median_ms(lambda: risk(belief, region), n=50)


@figure("belief_update_memory", "MB", repeat=1)
def belief_update_memory() -> float:
    """Peak memory allocated during one belief update on 31×31×25 (tracemalloc, warm caches)."""
    import tracemalloc

    from manipcli.tactile.belief import update

    belief, action, obs, table, sdf = _setup()
    update(belief, action, obs, table, sdf)  # the sampler's planes and the geometry cache
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        start = tracemalloc.get_traced_memory()[0]
        update(belief, action, obs, table, sdf)
        return (tracemalloc.get_traced_memory()[1] - start) / 1e6
    finally:
        tracemalloc.stop()
