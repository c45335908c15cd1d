"""Map a function over items as Prefect tasks, on any Prefect task runner.

For flows that fan work out and want each item as a task in the Prefect UI (retries, logs, a
`prefect_dask.DaskTaskRunner` for a cluster). DVC stages do not use it: a stage is a plain
subprocess of `dvc repro`, and a flow started inside it would need a Prefect API of its own
(a temporary server per process where none is configured), so stages fan out with
`adapters.fanout.map_items` instead.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TypeVar

from prefect import flow, task
from prefect.task_runners import TaskRunner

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
