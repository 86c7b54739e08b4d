"""Running a command's trials through an executor plugin.

``run_trials`` is the one loop every trial-running command uses: it numbers the
payloads, hands them to the executor, streams each result to ``on_result`` as it
finishes (the run file records it at once, so an interrupted run keeps what it
finished), shows a progress bar with ETA on stderr, and returns the results in trial
order. Because a trial draws only from ``trial.rng()``, the returned list is the same
whatever the executor and its number of workers.

This module imports neither rich nor any executor at import time: ``manip --help``
must stay fast.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from manipcli.executors.trials import Trial

if TYPE_CHECKING:
    from rich.progress import Progress

    from manipcli.config import ExecutorConfig, ResolvedConfig
    from manipcli.extension_points import Executor


class TrialError(RuntimeError):
    """A trial function raised: ``position`` is the item's position in the iterable.

    Executors raise it from ``map_unordered`` with the worker's exception chained as
    ``__cause__`` (for the process pool, that carries the remote traceback). In
    ``run_trials`` the position is the trial index.
    """

    def __init__(self, position: int, cause: BaseException) -> None:
        self.position = position
        self.cause = cause
        super().__init__(f"trial {position} failed: {type(cause).__name__}: {cause}")

    def __reduce__(self) -> tuple[Any, ...]:
        # An executor may move the error between processes; keep both arguments.
        return (type(self), (self.position, self.cause))


def default_workers() -> int:
    """The number of worker processes when none is configured: the usable cores.

    The CPU affinity mask, not ``os.cpu_count()``, so a container or ``taskset``
    limit is respected.
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not every platform has sched_getaffinity
        return max(1, os.cpu_count() or 1)


def run_trials(
    fn: Callable[[Trial], dict],
    payloads: Sequence[Any],
    *,
    seed: int,
    executor: Executor,
    on_result: Callable[[int, dict], None] | None = None,
    progress: bool | Progress = True,
    description: str = "trials",
) -> list[dict]:
    """Run ``fn(Trial(index=i, seed=seed, payload=payloads[i]))`` for every payload.

    ``fn`` is a picklable top-level function returning a JSON-serialisable dict.
    ``on_result(index, result)`` is called in this process as each trial finishes, in
    completion order. ``progress``: True shows a transient bar on stderr when stderr
    is a terminal; False shows none; a ``rich.progress.Progress`` (already started by
    the caller) receives a task, left in place when done. Returns the results ordered by index.

    A failing trial raises ``TrialError`` naming its index. On ``KeyboardInterrupt``
    the executor is closed (its workers stopped) and the interrupt re-raised; every
    result finished before it has already gone to ``on_result``.
    """
    trials = [Trial(index=i, seed=int(seed), payload=p) for i, p in enumerate(payloads)]
    results: list[Any] = [None] * len(trials)
    done = [False] * len(trials)

    bar, own_bar = _progress(progress)
    task = bar.add_task(description, total=len(trials)) if bar is not None else None
    stream = executor.map_unordered(fn, trials)
    try:
        if own_bar:
            bar.start()
        for position, result in stream:
            if not 0 <= position < len(trials) or done[position]:
                raise RuntimeError(
                    f"executor '{executor.name}' returned position {position} twice or out of range"
                )
            done[position] = True
            results[position] = result
            if on_result is not None:
                on_result(trials[position].index, result)
            if bar is not None:
                bar.advance(task)
    except KeyboardInterrupt:
        _close_stream(stream)
        executor.close()
        raise
    finally:
        # Whatever stopped the loop (on_result failing, say), the executor must drop
        # the work still in flight now, not when the traceback is collected.
        _close_stream(stream)
        if own_bar:
            bar.stop()
    missing = [i for i, ok in enumerate(done) if not ok]
    if missing:
        raise RuntimeError(
            f"executor '{executor.name}' returned no result for {len(missing)} trial(s), "
            f"first {missing[0]}"
        )
    return results


def _close_stream(stream: Any) -> None:
    close = getattr(stream, "close", None)
    if close is not None:
        close()


def _progress(progress: bool | Progress) -> tuple[Progress | None, bool]:
    """The bar to advance and whether this call owns (starts and stops) it."""
    if progress is False:
        return None, False
    if progress is not True:
        return progress, False
    from rich.console import Console

    console = Console(stderr=True)
    if not console.is_terminal:  # CI logs and pipes get no bar, not a garbled one
        return None, False
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    bar = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
        transient=True,
    )
    return bar, True


def make_executor(config: ResolvedConfig | ExecutorConfig) -> Executor:
    """The executor plugin named by ``executor.name``, with its workers and scheduler.

    Given the resolved config, the plugin's own section ``plugins.executors.<name>``
    is validated by its ``Config``; given a bare ``ExecutorConfig``, its defaults are
    used. Unknown names raise ``BadInput`` suggesting the closest one.
    """
    from manipcli import plugins
    from manipcli.config import ExecutorConfig

    if isinstance(config, ExecutorConfig):
        section, resolved = config, None
    else:
        section, resolved = config.config.executor, config
    return plugins.load(
        "executors", section.name, resolved, workers=section.workers, scheduler=section.scheduler
    )
