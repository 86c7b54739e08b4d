"""Figures of the tactile decision procedures: time to choose one action with rrg-info.

For the drill's WRT set (goal, four information WRTs, sweep, reorientation) with the
Barrett hand, on the paper's 31×31×25 grid, from the high-uncertainty initial belief
(5 cm, 5 cm, 30°): one ``RRGInfo.choose`` at depth 1, 2 and 3, the median CPU time of
this process (``time.process_time``). The search is single-threaded, so on an idle
machine this is its wall time; on the shared machine the wall time mostly measures the
other jobs (at load 9 on 2 cores it was 3-5 times the CPU time). The reduced observation
space is built once, outside the timing, as an episode does.
Targets (issue 4): depth 1 ≤ 30 ms, depth 2 ≤ 300 ms, depth 3 ≤ 3 s (the paper: 3 s,
about 30 s, about 180 s).

The observation tables are the ones ``manip precompute-wrt drill --hand barrett`` makes;
they are computed (about two minutes, once) into the temporary folder
``manip-benchmark-wrt`` and reused while their inputs do not change.
"""

from __future__ import annotations

import tempfile
import time
from functools import cache
from pathlib import Path

import numpy as np

from benchmarks import figure

OBJECT, HAND = "drill", "barrett"


@cache
def _setup():
    from manipcli import library, plugins
    from manipcli.config import resolve
    from manipcli.grasps.database import load_database
    from manipcli.tactile.belief import BeliefParams, initial_belief
    from manipcli.tactile.decision import DecisionContext
    from manipcli.tactile.grid import DEFAULT_CELLS, HIGH_UNCERTAINTY, GridSpec
    from manipcli.tactile.observation_space import build
    from manipcli.tactile.precompute import precompute_all
    from manipcli.tactile.table import ObservationTable
    from manipcli.tactile.wrt import generate_wrts, goal_grasp

    resolved = resolve()
    cfg = resolved.config.tactile
    model = library.find_object(OBJECT, resolved)
    hand = plugins.load("hands", HAND, resolved)
    database = load_database(library.find_grasps(OBJECT, resolved))
    wrts = generate_wrts(model, hand, database, cfg.wrt)
    grid = GridSpec.from_uncertainty(HIGH_UNCERTAINTY, DEFAULT_CELLS, model.symmetry_order)
    out = Path(tempfile.gettempdir()) / "manip-benchmark-wrt" / OBJECT / HAND
    results = precompute_all(model, hand, wrts, grid, out)
    tables = {name: ObservationTable.load(path) for name, _, path in results}
    belief = initial_belief(grid, np.array([0.5, 0.0, 0.3]), HIGH_UNCERTAINTY)
    ctx = DecisionContext(
        wrts={w.name: w for w in wrts},
        tables=tables,
        sdf=None,  # the lookahead does not read the field
        params=BeliefParams(),
        goal_region=goal_grasp(database, HAND, OBJECT).goal_region,
        delta=0.1,
        space=build(tables, belief, sigma=HIGH_UNCERTAINTY),
    )
    return ctx, belief


def _choose_ms(depth: int, n: int) -> float:
    from manipcli import plugins

    ctx, belief = _setup()
    cls = plugins.plugin_class("strategies", "rrg-info")
    strategy = cls(cls.Config(depth=depth))
    strategy.choose(belief, [], ctx)  # warm: the engine's tables are built once per context
    times = []
    for _ in range(n):
        t = time.process_time()
        strategy.choose(belief, [], ctx)
        times.append(time.process_time() - t)
    return 1e3 * float(np.median(times))


@figure("selection_depth1", "ms", repeat=3)
def selection_depth1() -> float:
    """rrg-info choice at depth 1, drill, high uncertainty, 31×31×25 (≤ 30 ms)."""
    return _choose_ms(1, 9)


@figure("selection_depth2", "ms", repeat=3)
def selection_depth2() -> float:
    """rrg-info choice at depth 2, drill, high uncertainty, 31×31×25 (≤ 300 ms)."""
    return _choose_ms(2, 5)


@figure("selection_depth3", "ms", repeat=3)
def selection_depth3() -> float:
    """rrg-info choice at depth 3, drill, high uncertainty, 31×31×25 (≤ 3 s)."""
    return _choose_ms(3, 1)
