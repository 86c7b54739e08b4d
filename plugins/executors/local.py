"""The ``local`` executor: a pool of worker processes on this machine.

Workers are started with the "spawn" method, not "fork": a forked child of a process
holding a pybullet connection (or any native library's threads) inherits state it
cannot use safely. Spawned workers start clean and import what the trial needs.

With one worker the trials run in this process, one after another: no start-up cost,
and a debugger or a traceback sees the trial directly.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from pydantic import BaseModel

from manipcli.errors import BadInput
from manipcli.executors.run import TrialError, default_workers
from manipcli.extension_points import Executor, NoConfig

# Items submitted per worker ahead of the results: enough to keep every worker busy
# while results travel back, few enough that a huge iterable is consumed lazily.
IN_FLIGHT_PER_WORKER = 2
# Seconds an idle worker gets to exit on its own before it is terminated.
JOIN_TIMEOUT = 5.0


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C reaches the whole process group, but only the parent
    should react (it stops the workers); otherwise each worker prints a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _sigint_ignored_in_children() -> Iterator[None]:
    """Ignore SIGINT while worker processes are created, so they inherit SIG_IGN from
    their first instruction (Python keeps an inherited SIG_IGN), before the initializer
    can run. A Ctrl-C during these few milliseconds is lost, not misrouted."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class LocalExecutor(Executor):
    """Trials in ``workers`` spawned processes (default: the usable cores)."""

    name = "local"
    Config: type[BaseModel] = NoConfig

    def __init__(
        self,
        config: BaseModel | None = None,
        workers: int | None = None,
        scheduler: str | None = None,
    ) -> None:
        if scheduler is not None:
            raise BadInput(
                f"a scheduler address ({scheduler}) was given but the 'local' executor has none",
                "use the dask executor (--set executor.name=dask) or drop the scheduler",
            )
        if workers is not None and workers < 1:
            raise BadInput(f"workers must be at least 1, not {workers}", "give --workers 1 or more")
        super().__init__(config, workers, scheduler)
        self.n_workers = workers if workers is not None else default_workers()
        self._pool: ProcessPoolExecutor | None = None
        self._spawned = False

    # ----------------------------------------------------------------------------------

    def map_unordered(
        self, fn: Callable[[Any], Any], items: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        """Yield ``(position, fn(item))`` as each finishes; ``TrialError`` if one raises."""
        if self.n_workers == 1:
            return self._map_in_process(fn, items)
        return self._map_in_pool(fn, items)

    def _map_in_process(
        self, fn: Callable[[Any], Any], items: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        for position, item in enumerate(items):
            try:
                result = fn(item)
            except Exception as exc:
                raise TrialError(position, exc) from exc
            yield position, result

    def _map_in_pool(
        self, fn: Callable[[Any], Any], items: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        pool = self._ensure_pool()
        source = enumerate(items)
        limit = IN_FLIGHT_PER_WORKER * self.n_workers
        pending: dict[Future, int] = {}
        exhausted = False

        def refill() -> None:
            nonlocal exhausted
            while not exhausted and len(pending) < limit:
                try:
                    position, item = next(source)
                except StopIteration:
                    exhausted = True
                    return
                pending[pool.submit(fn, item)] = position

        finished = False
        broken = False
        try:
            if not self._spawned:
                # The first submissions start the worker processes.
                with _sigint_ignored_in_children():
                    refill()
                self._spawned = True
            else:
                refill()
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                # Lowest position first among those done together: stable, readable logs.
                for future in sorted(done, key=pending.__getitem__):
                    position = pending.pop(future)
                    exc = future.exception()
                    if isinstance(exc, BrokenProcessPool):
                        # Every trial in flight fails with it, not only the one whose
                        # worker died: this is the first of them, not the culprit.
                        broken = True
                        raise TrialError(
                            position,
                            RuntimeError(
                                "a worker process died (killed, out of memory, or a crash in "
                                f"native code) with {len(pending) + 1} trial(s) in flight"
                            ),
                        ) from exc
                    if exc is not None:
                        raise TrialError(position, exc) from exc
                    yield position, future.result()
                refill()
            finished = True
        finally:
            if not finished and (pending or broken):
                # Interrupted, failed, or abandoned by the caller: the running trials'
                # results would be thrown away, so stop their workers now (and a broken
                # pool cannot take work any more).
                for future in pending:
                    future.cancel()
                self._terminate()

    # ----------------------------------------------------------------------------------

    def _ensure_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                max_workers=self.n_workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_ignore_sigint,
            )
            self._spawned = False
        return self._pool

    def _terminate(self) -> None:
        """Stop the pool at once: cancel queued work, terminate busy workers."""
        self._stop(graceful=False)

    def close(self) -> None:
        """Stop the workers; safe to call twice, and the executor can be used again."""
        # Nothing is running (map_unordered terminates the pool when it stops early),
        # so the workers exit as soon as they read the shutdown sentinel.
        self._stop(graceful=True)

    def _stop(self, graceful: bool) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        # The pool's own process table: the public API cannot stop a running task.
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        if not graceful:
            for process in processes:
                if process.is_alive():
                    process.terminate()
        for process in processes:
            process.join(JOIN_TIMEOUT)
            if process.is_alive():
                process.terminate() if graceful else process.kill()
                process.join(JOIN_TIMEOUT)

    def __repr__(self) -> str:
        return f"LocalExecutor(workers={self.n_workers})"
