"""Beliefs as Foxglove scenes, so a trial's belief can be watched over time.

One ``foxglove.SceneUpdate`` per snapshot: the x-y marginal of the belief as flat cubes
on the table (height and opacity grow with probability; the cells holding the top
``mass`` of the marginal, at most ``max_cells``), a small cube at the MAP pose, and,
when given, a sphere at the true pose (ground truth shown to the person watching, never
to the estimator).
"""

from __future__ import annotations

import math

import numpy as np

from manipcli.runs import foxglove
from manipcli.tactile.belief import Belief
from manipcli.tactile.grid import compose
from manipcli.transforms import T_planar


def belief_scene(
    belief: Belief,
    entity_id: str,
    *,
    ns: int | None = None,
    true_pose: np.ndarray | None = None,
    mass: float = 0.99,
    max_cells: int = 150,
    metadata: dict[str, str] | None = None,
) -> dict:
    """A ``foxglove.SceneUpdate`` with one entity ``entity_id`` in frame ``world``."""
    g = belief.grid
    m = belief.marginal_xy()
    order = np.argsort(m, axis=None)[::-1]
    cum = np.cumsum(m.reshape(-1)[order])
    keep = order[: min(max_cells, int(np.searchsorted(cum, mass)) + 1)]
    top = float(m.reshape(-1)[keep[0]])
    ix, iy = np.unravel_index(keep, m.shape)
    offsets = np.stack([g.axis(0)[ix], g.axis(1)[iy], np.zeros(len(keep))], axis=1)
    world = compose(belief.origin, offsets)
    sx, sy = (0.9 * s for s in g.step[:2])
    cubes = []
    for (x, y, _), w in zip(world, m.reshape(-1)[keep], strict=True):
        level = float(w) / top
        h = 0.002 + 0.03 * level
        T = np.eye(4)
        T[:3, 3] = (x, y, h / 2)
        rgba = (1.0, 0.4 * (1 - level), 0.1, 0.25 + 0.6 * level)
        cubes.append(foxglove.cube(T, (sx, sy, h), rgba))
    map_pose = belief.map_pose()
    T_map = T_planar(*map_pose)
    T_map[2, 3] = 0.04
    cubes.append(foxglove.cube(T_map, (0.03, 0.006, 0.006), (0.1, 0.3, 1.0, 1.0)))
    spheres = []
    if true_pose is not None:
        T_true = T_planar(*np.asarray(true_pose, dtype=float))
        T_true[2, 3] = 0.04
        spheres.append(foxglove.sphere(T_true, 0.01, (0.1, 0.8, 0.2, 1.0)))
    meta = {
        "map": ",".join(f"{v:.4f}" for v in map_pose),
        "entropy": f"{belief.entropy():.4f}",
        "theta_step_deg": f"{math.degrees(g.step[2]):.3f}",
    }
    meta.update(metadata or {})
    entity = foxglove.scene_entity(
        entity_id, "world", cubes=cubes, spheres=spheres, ns=ns, metadata=meta
    )
    return foxglove.scene_update([entity])
