"""Map a function over items as Prefect tasks, on any Prefect task runner, and the task runner
that params `runner` chooses.

For flows that fan work out and want each item as a task in the Prefect UI (retries, logs, a
`prefect_dask.DaskTaskRunner` for a cluster). DVC stages do not use it: a stage is a plain
subprocess of `dvc repro`, and a flow started inside it would need a Prefect API of its own
(a temporary server per process where none is configured), so stages fan out with
`adapters.fanout.map_items` on `adapters.runner.open_executor` instead: the same cluster.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TypeVar

from prefect import flow, task
from prefect.task_runners import ProcessPoolTaskRunner, TaskRunner

from adapters.params import RunnerParams
from adapters.runner import local_cluster_kwargs

Item = TypeVar("Item")
Result = TypeVar("Result")


def map_on_task_runner(function: Callable[[Item], Result], items: Sequence[Item],
                       task_runner: TaskRunner, name: str = "fan-out") -> list[Result]:
    """`function(item)` for every item as one Prefect task each; results in the items' order."""
    as_task = task(function, name=getattr(function, "__name__", "item"))

    @flow(name=name, task_runner=task_runner, log_prints=False)
    def fan_out(items: Sequence[Item]) -> list[Result]:
        return [future.result() for future in as_task.map(items)]

    return fan_out(items)


def task_runner_for(runner: RunnerParams, local_workers: int) -> TaskRunner:
    """Prefect's task runner for params `runner`: a pool of `local_workers` processes, or
    Prefect's Dask task runner on the scheduler at `runner.address` or on a LocalCluster it
    starts for the flow run (the stages' LocalCluster arguments)."""
    if runner.kind == "local":
        return ProcessPoolTaskRunner(max_workers=local_workers)
    from prefect_dask import DaskTaskRunner

    if runner.address is not None:
        return DaskTaskRunner(address=runner.address)
    return DaskTaskRunner(cluster_class="distributed.LocalCluster",
                          cluster_kwargs=local_cluster_kwargs(runner))
