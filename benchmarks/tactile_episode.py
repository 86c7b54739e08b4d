"""Figures of the tactile simulation: seconds of one simulated grasping episode.

One ``tactile_trial`` (the function ``manip simulate-tactile`` runs per trial) of the box
with the Barrett hand, rrg-info at depth 1, from the high-uncertainty initial belief
(5 cm, 5 cm, 30°) on the default 31×31×25 grid, with the run's defaults otherwise (guard,
speed, belief snapshots). The figure is the median wall time over the episodes of a fixed
seed set (run seed 0, trials 0-3), in one process with its set-up (tables, decision
context) already loaded, as a worker has it from its second trial on. Times are the CPU
time of this process (``time.process_time``: pybullet runs in it, DIRECT mode), which on
an idle machine is the wall time; on the shared machine the wall time mostly measures
the other jobs. The results script
(``examples/tactile/results.sh``) runs about 9,100 such episodes, so this is the figure
that decides how long the report takes. The per-action figure ``tactile_action`` divides
each episode's time by its number of executed WRTs (the final grasp included): it does not
depend on how many actions the strategy happened to take.

The observation tables are the ones ``manip simulate-tactile`` would compute (several
minutes, once) into the temporary folder ``manip-benchmark-tactile`` and reused while
their inputs do not change.
"""

from __future__ import annotations

import tempfile
import time
from functools import cache
from pathlib import Path

import numpy as np

from benchmarks import figure

OBJECT, HAND, STRATEGY, DEPTH = "box", "barrett", "rrg-info", 1
SEED, TRIALS = 0, range(4)


@cache
def _payload() -> dict:
    from manipcli import library, plugins
    from manipcli.cli.precompute_wrt import parse_grid
    from manipcli.config import resolve
    from manipcli.grasps.database import load_database
    from manipcli.sim.tactile_trial import trial_payload
    from manipcli.tactile.grid import HIGH_UNCERTAINTY, GridSpec
    from manipcli.tactile.store import current_wrts, ensure_tables
    from manipcli.tactile.wrt import goal_grasp

    resolved = resolve()
    cfg = resolved.config.tactile
    model = library.find_object(OBJECT, resolved)
    hand = plugins.load("hands", HAND, resolved)
    database = load_database(library.find_grasps(OBJECT, resolved))
    strategy_cls = plugins.plugin_class("strategies", STRATEGY)
    strategy_config = strategy_cls.Config(depth=DEPTH).model_dump(mode="json")
    spec = GridSpec.from_uncertainty(HIGH_UNCERTAINTY, parse_grid(cfg.grid), model.symmetry_order)
    root = Path(tempfile.gettempdir()) / "manip-benchmark-tactile"
    wrts, wrt_file = current_wrts(root, model, hand, database, cfg.wrt)
    tables = ensure_tables(root, model, hand, wrts, spec)
    return trial_payload(
        object_name=model.name,
        object_root=model.root,
        hand_cls=type(hand),
        hand_config=hand.config.model_dump(mode="json"),
        strategy_cls=strategy_cls,
        strategy_config=strategy_config,
        wrt_file=wrt_file,
        tables={name: path for name, _, path in tables},
        grid=spec,
        sigma=HIGH_UNCERTAINTY,
        goal_region=goal_grasp(database, hand.name, model.name).goal_region,
        delta=1.0 - cfg.simulate.target_success,
        max_actions=cfg.simulate.max_actions,
        sim_config=resolved.config.sim,
        guard=cfg.simulate.guard,
        speed=cfg.simulate.speed,
        snapshots=cfg.simulate.snapshots,
    )


@cache
def _episodes() -> tuple[tuple[float, int], ...]:
    """(CPU seconds, executed WRTs) of each episode of the seed set (run once)."""
    from manipcli.executors.trials import Trial
    from manipcli.sim.tactile_trial import _setup, tactile_trial

    payload = _payload()
    _setup(payload)  # tables and decision context, outside the timing (a worker keeps them)
    out = []
    for i in TRIALS:
        t = time.process_time()
        record = tactile_trial(Trial(index=i, seed=SEED, payload=payload))
        out.append((time.process_time() - t, int(record["actions"])))
    return tuple(out)


@figure("tactile_episode", "s", repeat=1)
def tactile_episode() -> float:
    """One simulated episode: box, rrg-info depth 1, high uncertainty (median of 4 seeds)."""
    return float(np.median([s for s, _ in _episodes()]))


@figure("tactile_action", "s", repeat=1)
def tactile_action() -> float:
    """CPU seconds per executed WRT in those episodes (median over the episodes)."""
    return float(np.median([s / max(a, 1) for s, a in _episodes()]))
