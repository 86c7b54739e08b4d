"""The ``dask`` executor: trials on a Dask distributed cluster.

With a scheduler address (``--scheduler tcp://host:8786``) trials go to that cluster,
whose workers must have manip and the plugins the trial uses installed. Without one, a
local cluster of worker processes starts on the loopback interface only: no dashboard,
nothing listening beyond 127.0.0.1.

dask is imported inside the methods, so importing this module (``manip plugins``,
``manip --help``) stays cheap.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from manipcli.errors import BadInput
from manipcli.executors.run import TrialError, default_workers
from manipcli.extension_points import Executor

IN_FLIGHT_PER_WORKER = 2


class DaskConfig(BaseModel):
    """Settings of the dask executor (``plugins.executors.dask``)."""

    model_config = ConfigDict(extra="forbid")

    connect_timeout: float = Field(10.0, gt=0, description="Seconds to wait for the scheduler.")
    memory_limit: str = Field(
        "auto", description="Memory limit per worker of the local cluster ('auto', '4GB', ...)."
    )


class DaskExecutor(Executor):
    """Trials on the Dask cluster at ``scheduler``, or on a local loopback cluster."""

    name = "dask"
    Config: type[BaseModel] = DaskConfig

    def __init__(
        self,
        config: BaseModel | None = None,
        workers: int | None = None,
        scheduler: str | None = None,
    ) -> None:
        if workers is not None and workers < 1:
            raise BadInput(f"workers must be at least 1, not {workers}", "give --workers 1 or more")
        super().__init__(config, workers, scheduler)
        self._client: Any = None
        self._cluster: Any = None

    # ----------------------------------------------------------------------------------

    def _ensure_client(self) -> Any:
        if self._client is not None:
            return self._client
        from dask.distributed import Client, LocalCluster

        if self.scheduler:
            try:
                self._client = Client(
                    self.scheduler, timeout=self.config.connect_timeout, set_as_default=False
                )
            except (OSError, TimeoutError, ValueError) as exc:
                raise BadInput(
                    f"cannot reach the dask scheduler at {self.scheduler} ({exc})",
                    "start it (`dask scheduler`) or drop --scheduler to use a local cluster",
                ) from None
            return self._client

        self._cluster = LocalCluster(
            host="127.0.0.1",
            n_workers=self.workers or default_workers(),
            threads_per_worker=1,  # one trial per process: pybullet clients are not threadsafe
            processes=True,
            dashboard_address=None,
            # The scheduler serves health and metrics over HTTP even without a
            # dashboard, by default on port 8787: a random loopback port instead, so
            # two clusters never collide (nor warn about it).
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            memory_limit=self.config.memory_limit,
            silence_logs=logging.WARNING,
        )
        try:
            self._client = Client(self._cluster, set_as_default=False)
        except BaseException:
            self._cluster.close()
            self._cluster = None
            raise
        return self._client

    def _in_flight_limit(self, client: Any) -> int:
        try:
            threads = sum(client.nthreads().values())
        except Exception:  # noqa: BLE001 - a sizing hint; fall back to the configured count
            threads = 0
        return IN_FLIGHT_PER_WORKER * max(1, threads, self.workers or 0)

    def map_unordered(
        self, fn: Callable[[Any], Any], items: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        """Yield ``(position, fn(item))`` as each finishes; ``TrialError`` if one raises."""
        from dask.distributed import as_completed

        client = self._ensure_client()
        limit = self._in_flight_limit(client)
        source = enumerate(items)
        pending: dict[str, tuple[int, Any]] = {}  # future key -> (position, future)
        stream = as_completed(loop=client.loop)
        exhausted = False

        def refill() -> None:
            nonlocal exhausted
            while not exhausted and len(pending) < limit:
                try:
                    position, item = next(source)
                except StopIteration:
                    exhausted = True
                    return
                # pure=False: two equal items are still two trials (no key sharing, and
                # no hashing of every payload).
                future = client.submit(fn, item, pure=False)
                pending[future.key] = (position, future)
                stream.add(future)

        try:
            refill()
            while pending:
                future = next(stream)
                position, _ = pending.pop(future.key)
                if future.status == "error":
                    exc = future.exception()
                    raise TrialError(position, exc) from exc
                if future.status == "cancelled":
                    raise TrialError(
                        position, RuntimeError("the trial was cancelled by the cluster")
                    )
                result = future.result()
                future.release()
                yield position, result
                refill()
        finally:
            if pending:
                client.cancel([future for _, future in pending.values()])
                pending.clear()
            stream.clear()

    # ----------------------------------------------------------------------------------

    def close(self) -> None:
        """Close the client and the local cluster it started; safe to call twice."""
        client, self._client = self._client, None
        cluster, self._cluster = self._cluster, None
        try:
            if client is not None:
                client.close()
        finally:
            if cluster is not None:
                cluster.close()

    def __repr__(self) -> str:
        where = self.scheduler or f"local cluster, {self.workers or default_workers()} workers"
        return f"DaskExecutor({where})"
