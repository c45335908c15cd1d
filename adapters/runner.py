"""Where the stages' fan-out work runs (params `runner`): this machine's process pools, or a
Dask cluster (a LocalCluster of worker processes, or a running scheduler at `address`).

`open_executor` gives a stage a `concurrent.futures.Executor` for `adapters.fanout`: the local
pool the stage sized itself (`plan.workers`, ...), or a Dask client's executor. A stage talks to
Dask directly, not through Prefect's Dask task runner: a stage is a subprocess of `dvc repro`
with no Prefect API, and a flow inside it would need a temporary server of its own. Flows use
`flows.fanout.task_runner_for`, the same cluster as a `prefect_dask.DaskTaskRunner`.

Results do not depend on the runner: a job carries its seed and its inputs' paths, and every
worker computes with one thread. Dask's scratch space and config stay inside the repository
(DASK_TEMPORARY_DIRECTORY, DASK_CONFIG in hermetic.env).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import contextmanager
from typing import TYPE_CHECKING

from adapters.params import RunnerParams

if TYPE_CHECKING:   # distributed is imported only where a Dask runner is chosen
    from distributed import Client

#: Seconds to wait for a scheduler at `runner.address` before failing with its address.
CONNECT_TIMEOUT_S = 30


def local_cluster_kwargs(runner: RunnerParams) -> dict[str, object]:
    """`distributed.LocalCluster` arguments of the runner's params: worker processes (torch and
    numpy are not free-threaded), and no dashboard (it would open a port for nobody)."""
    return {"n_workers": runner.workers, "threads_per_worker": runner.threads_per_worker,
            "processes": True, "dashboard_address": None}


@contextmanager
def dask_client(runner: RunnerParams,
                initializer: Callable[[], None] | None = None) -> Iterator[Client]:
    """A client of the scheduler at `runner.address`, or of a LocalCluster started here (and
    closed on exit); `initializer` runs in every worker before its first task."""
    from distributed import Client, LocalCluster, WorkerPlugin

    if runner.address is not None:
        try:
            client = Client(runner.address, timeout=CONNECT_TIMEOUT_S)
        except OSError as exc:
            raise ConnectionError(f"params.yaml runner.address: no Dask scheduler answers at "
                                  f"{runner.address} within {CONNECT_TIMEOUT_S} s ({exc}); "
                                  "start one with `dask scheduler`") from None
        cluster = None
    else:
        cluster = LocalCluster(**local_cluster_kwargs(runner))
        client = Client(cluster)
    try:
        if initializer is not None:
            client.register_plugin(_call_on_start(initializer, WorkerPlugin))
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _call_on_start(initializer: Callable[[], None], base: type) -> object:
    """A Dask worker plugin (`base`: distributed's WorkerPlugin, imported only when Dask runs)
    that calls `initializer` in every worker once, as a process pool's initializer does; a
    worker that joins later runs it too. Defined here so that it travels by value: a worker
    needs only the initializer's module."""

    class CallOnStart(base):  # type: ignore[misc, valid-type]
        name = f"call-on-start-{initializer.__module__}.{initializer.__qualname__}"

        def setup(self, worker: object) -> None:
            initializer()

    return CallOnStart()


@contextmanager
def open_executor(runner: RunnerParams, local_workers: int,
                  initializer: Callable[[], None] | None = None) -> Iterator[Executor | None]:
    """The executor fan-out work goes to: a local pool of `local_workers` processes (None for
    one: the caller's own process), or the Dask cluster of `runner`."""
    if runner.kind == "dask":
        with dask_client(runner, initializer) as client:
            # pure=False: jobs are not hashed for Dask's cache; each runs once anyway
            yield client.get_executor(pure=False)
        return
    if local_workers <= 1:
        yield None
        return
    with ProcessPoolExecutor(local_workers, initializer=initializer) as pool:
        yield pool
