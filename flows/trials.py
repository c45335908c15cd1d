"""Monte Carlo trials of the `plan` stage as Prefect tasks.

`run_trials` maps one task per trial onto a task runner: a process pool locally (each worker
loads the model and maps once). Any Prefect task runner drops in through `task_runner`, e.g.
`prefect_dask.DaskTaskRunner(address=...)` or `prefect_ray.RayTaskRunner()` for a cluster.
"""

from __future__ import annotations

from prefect import flow, task
from prefect.task_runners import ProcessPoolTaskRunner, TaskRunner

from stages.trials import TrialSpec, run_trial


@task(name="trial")
def trial_task(spec: TrialSpec) -> dict[str, object]:
    return run_trial(spec)


def run_trials(specs: list[TrialSpec], workers: int,
               task_runner: TaskRunner | None = None) -> list[dict[str, object]]:
    """Results in the order of `specs`."""
    runner = task_runner or ProcessPoolTaskRunner(max_workers=workers)

    @flow(name="plan-trials", task_runner=runner, log_prints=False)
    def plan_trials(specs: list[TrialSpec]) -> list[dict[str, object]]:
        futures = trial_task.map(specs)
        return [future.result() for future in futures]

    return plan_trials(specs)
