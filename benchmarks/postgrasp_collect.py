"""Figures of post-grasp data collection: trials per second per worker.

Trials run in this process, one after another (what one worker of the local executor
does), with the default config: the simple hand, a bin of six markers. Target (issue 5):
the paper's data set, 8,000 grasps and 1,000 trials of each of three tasks, in at most 30
minutes on 2 cores. A task trial grasps blindly from refilled bins until one marker is
held (~4.1 grasps a trial), and its held grasp is sensing data (``fit-sensing`` takes task
runs; docs/post-grasp.md, *One data set*), so 3 × 1,000 task trials are the data set
(~12,300 grasps): 3000 / (2 r_t) <= 1800 s, r_t >= 0.83 trials/s per worker with place,
the slowest task. Kept separate, 8,000 more grasps would add 8000 / (2 r_g) s. The
``*_cpu`` figures are the same trials' CPU seconds per trial: on the shared machine the
wall rates follow the other engineers' load, CPU time much less.
``collect_task_dask_speedup``: the same task trials on a local dask cluster of two
workers against one (the trials are independent: more workers, more trials per second,
up to the cores there are).
"""

from __future__ import annotations

import time
from functools import cache

from benchmarks import figure

_TRIALS = 12


@cache
def _payloads() -> tuple[dict, dict]:
    from manipcli import config, library, plugins
    from manipcli.sim.postgrasp import collect_payload

    resolved = config.resolve(env={})
    cfg = resolved.config.postgrasp.collect
    model = library.find_object(cfg.object, resolved)
    hand_cls = plugins.plugin_class("hands", cfg.hand)
    task_cls = plugins.plugin_class("tasks", "place")
    common = {
        "model": model,
        "hand_cls": hand_cls,
        "hand_config": hand_cls.Config().model_dump(mode="json"),
        "collect": cfg,
        "sim": resolved.config.sim,
    }
    grasp = collect_payload(**common)
    task = collect_payload(
        **common,
        task_cls=task_cls,
        task_config=task_cls.Config().model_dump(mode="json"),
        perturb=tuple(task_cls.Config().perturb),
    )
    return grasp, task


def _run(fn, payload: dict, seed: int, clock) -> float:
    """Seconds of ``clock`` per trial over ``_TRIALS`` trials run in this process."""
    from manipcli.executors.trials import Trial

    start = clock()
    for i in range(_TRIALS):
        fn(Trial(index=i, seed=seed, payload=payload))
    return (clock() - start) / _TRIALS


def _rate(fn, payload: dict, seed: int) -> float:
    return 1.0 / _run(fn, payload, seed, time.perf_counter)


@figure("collect_grasps_rate", "trials/s", repeat=2)
def collect_grasps_rate() -> float:
    """Blind bin grasps per second per worker (a fresh bin of markers per trial)."""
    from manipcli.sim.postgrasp import grasp_trial

    return _rate(grasp_trial, _payloads()[0], seed=1)


@figure("collect_task_rate", "trials/s", repeat=2)
def collect_task_rate() -> float:
    """Place-task trials per second per worker (grasps until one marker is held, then a_p)."""
    from manipcli.sim.postgrasp import task_trial

    return _rate(task_trial, _payloads()[1], seed=2)


@figure("collect_grasp_cpu", "CPU s/trial", repeat=2)
def collect_grasp_cpu() -> float:
    """CPU seconds per blind bin grasp (the trials of collect_grasps_rate)."""
    from manipcli.sim.postgrasp import grasp_trial

    return _run(grasp_trial, _payloads()[0], 1, time.process_time)


@figure("collect_task_cpu", "CPU s/trial", repeat=2)
def collect_task_cpu() -> float:
    """CPU seconds per place-task trial (the trials of collect_task_rate)."""
    from manipcli.sim.postgrasp import task_trial

    return _run(task_trial, _payloads()[1], 2, time.process_time)


def _dask_rate(workers: int, trials: int = 16) -> float:
    """Place-task trials per second on a local dask cluster of ``workers`` processes, after
    each worker has run one trial (its imports and pybullet world)."""
    from manipcli.config import ExecutorConfig
    from manipcli.executors.run import make_executor
    from manipcli.executors.trials import Trial
    from manipcli.sim.postgrasp import task_trial

    payload = _payloads()[1]
    with make_executor(ExecutorConfig(name="dask", workers=workers)) as executor:
        warm = [Trial(index=1000 + i, seed=3, payload=payload) for i in range(workers)]
        list(executor.map_unordered(task_trial, warm))
        items = [Trial(index=i, seed=3, payload=payload) for i in range(trials)]
        start = time.perf_counter()
        list(executor.map_unordered(task_trial, items))
        return trials / (time.perf_counter() - start)


@figure("collect_task_dask_speedup", "x", repeat=1)
def collect_task_dask_speedup() -> float:
    """Task trials per second on 2 dask workers over 1 (the same 16 place trials)."""
    return _dask_rate(2) / _dask_rate(1)
