"""Figures of the post-grasp statistics: fitting the sensing model, P(a|z) over all actions.

Both run on synthetic data of the contract's shapes (``manipcli.postgrasp.synthetic``: three
finger encoders, three clusters of in-hand states) with the default config: an 81×90
posterior grid, 200 points per GP for its hyperparameters, the whole half of the data per
GP solve. Targets (issue 5): fit-sensing on 2,000 grasps ≤ 60 s; P(a|z) ≤ 10 ms per grasp.
"""

from __future__ import annotations

import time
from functools import cache

import numpy as np

from benchmarks import figure


def _sensing_kwargs() -> dict:
    from manipcli.config import FitConfig

    cfg = FitConfig()
    nr, nt = (int(v) for v in cfg.grid.split("x"))
    return {
        "grid": (nr, nt),
        "n_optimise": cfg.gp_optimise,
        "max_train": cfg.gp_max_train,
        "variance_floor": cfg.variance_floor,
        "kde_grid": cfg.kde_grid,
    }


@cache
def _grasps(n: int):
    from manipcli.postgrasp import synthetic as syn

    rng = np.random.default_rng(0)
    X = syn.sample_states(n, rng)
    return X, syn.sample_readings(X, rng)


@cache
def _predictor():
    from manipcli.postgrasp import synthetic as syn
    from manipcli.postgrasp.action import ActionPredictor
    from manipcli.postgrasp.sensing import SensingModel
    from manipcli.postgrasp.task_model import TaskModel

    X, Z = _grasps(1000)
    sensing = SensingModel(**_sensing_kwargs()).fit(X, Z)
    recs = syn.task_records(500, np.random.default_rng(1), hidden=True)
    # φ(ε; z), the default of `manip fit-task`: a φ grid per grasp on top of Eq. 6
    task = TaskModel(n_optimise=300, condition="readings").fit(
        np.array([r["eps"] for r in recs]),
        np.array([r["success"] for r in recs]),
        np.array([r["z"] for r in recs]),
    )
    return ActionPredictor(sensing, task), Z


@figure("fit_sensing", "s", repeat=1)
def fit_sensing() -> float:
    """Seconds to fit the sensing model (Botev KDE prior, 2x3 GPs, 81x90 grid) on 2,000 grasps (target 60 s)."""  # noqa: E501
    from manipcli.postgrasp.sensing import SensingModel

    X, Z = _grasps(2000)
    t = time.perf_counter()
    SensingModel(**_sensing_kwargs()).fit(X, Z)
    return time.perf_counter() - t


@figure("action_posterior", "ms")
def action_posterior() -> float:
    """Milliseconds per grasp for the posterior and P(a_p=1|z) over all 81x90 actions with φ(ε; z), best action included (target 10 ms)."""  # noqa: E501
    predictor, Z = _predictor()
    predictor.predict(Z[0])  # warm
    n = 50
    t = time.perf_counter()
    for z in Z[:n]:
        predictor.predict(z)
    return (time.perf_counter() - t) / n * 1e3
