"""Figures of the conveyor planning: waiting configuration → the feasible pregrasp set.

Queries: every object of the conveyor set arriving at the workspace centre of each of the
two Panda arms of ``ConveyorLayout`` (moving at 0.33 m/s along the belt, yaw 0.7 rad):
12 goal-set queries. Each figure is the median over the queries of the planner call plus
the deterministic shortcutting pass (``info["planning_ms"]`` of ``ArmPlanner.plan_pick``;
grasp selection and IK of the goal set are not included, as in the paper's 182 ms).
Target (issue 6): median ≤ 30 ms, shortcutting included.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np

from benchmarks import figure

_REPO = Path(__file__).resolve().parents[1]
_NAMES = ["candlestick", "tallbottle", "shoe", "spritzer", "smallbasket", "bigbasket"]


@cache
def _inputs():
    from manipcli.conveyor.layout import ConveyorLayout
    from manipcli.grasps.database import load_database
    from manipcli.objects.model import load_model

    layout = ConveyorLayout()
    objects = [
        (
            load_model(_REPO / "objects" / n),
            load_database(_REPO / "grasps" / f"{n}.toml").for_hand("parallel-jaw"),
        )
        for n in _NAMES
    ]
    return layout, objects


def _median_ms(planner) -> float:
    from threadpoolctl import threadpool_limits

    from manipcli.conveyor.grasping import predict_arrival
    from manipcli.conveyor.pipeline import ArmPlanner

    layout, objects = _inputs()
    rng = np.random.default_rng(0)
    times = []
    with threadpool_limits(1):
        for site in layout.arms:
            arm = ArmPlanner(site.T_world_base, layout.arm_obstacles(site), planner)
            for k, (model, grasps) in enumerate(objects):
                y = 0.04 * ((k % 3) - 1)
                arrival = predict_arrival(
                    0.9, y, 0.7, -0.33, 0.0, 0.0, site.workspace_centre, direction=layout.direction
                )
                plan, info = arm.plan_pick(
                    arrival, grasps, model.symmetry_order, layout.belt_height, rng
                )
                if "planning_ms" in info:
                    times.append(info["planning_ms"] if plan is not None else np.inf)
    return float(np.median(times))


@figure("plan_pregrasp", "ms", repeat=3)
def plan_pregrasp() -> float:
    """Median OMPL RRTConnect plan to the pregrasp set, shortcutting included (≤ 30 ms)."""
    from manip_plugins.planners.ompl import OmplPlanner

    return _median_ms(OmplPlanner())


@figure("plan_pregrasp_arastar", "ms", repeat=3)
def plan_pregrasp_arastar() -> float:
    """Median ARA* (7-D task-space lattice) plan to the pregrasp set, shortcut included."""
    from manip_plugins.planners.arastar import AraStarPlanner

    return _median_ms(AraStarPlanner())
