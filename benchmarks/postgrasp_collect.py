"""Figures of post-grasp data collection: trials per second per worker.

Trials run in this process, one after another (what one worker of the local executor
does), with the default config: the simple hand, a bin of six markers. Target (issue 5):
8,000 grasps and 1,000 trials of each of three tasks in at most 30 minutes on 2 cores,
i.e. roughly 8000 / r_g + 3000 / r_t <= 3600 worker-seconds. The ``*_cpu`` figures are
the same trials' CPU seconds per trial: on the shared machine the wall rates follow the
other engineers' load, CPU time much less (8000 c_g + 3000 c_t <= 3600 CPU s).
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
