"""`pasture trials`: the plan stage's Monte Carlo trials as a Prefect flow, one task per trial,
on the task runner params `runner` chooses (Prefect's DaskTaskRunner for `kind: dask`).

The same jobs as the `plan` stage (adapters/trials.py), so the same rows: for watching a large
trial run task by task in the Prefect UI, or spreading it over a Dask cluster from outside DVC.
It reads the plan stage's inputs (heightmaps, the trained model, metrics/evaluate.json) and
writes only the trial table it is given; the DVC pipeline's outputs are left alone.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd

from adapters import catalog
from adapters.model_store import spread_scale
from adapters.params import Params
from adapters.tables import open_heightmaps, write_parquet
from adapters.trials import plan_jobs, run_job
from flows.fanout import map_on_task_runner, task_runner_for


@contextmanager
def shared_prefect_api() -> Iterator[None]:
    """One Prefect API for the flow and its task runner's workers. Dask workers are processes
    of their own: with no PREFECT_API_URL each would start a temporary Prefect server of its
    own (20 s each) and record its task runs there, not beside the flow run. Where none is
    configured, one temporary server is started here and handed to the workers."""
    if os.environ.get("PREFECT_API_URL"):
        yield
        return
    from prefect.server.api.server import SubprocessASGIServer
    from prefect.settings import PREFECT_API_URL, temporary_settings

    server = SubprocessASGIServer()
    server.start()
    os.environ["PREFECT_API_URL"] = server.api_url     # read by the workers started later
    try:
        with temporary_settings(updates={PREFECT_API_URL: server.api_url}):
            yield
    finally:
        del os.environ["PREFECT_API_URL"]
        server.stop()


def plan_trials(params: Params, out: Path) -> pd.DataFrame:
    """The `plan.trials` trials (not the budget curve's) as Prefect tasks; their rows, as the
    plan stage's data/plan/trials.parquet holds them, written to `out`."""
    plan = params.plan
    scale = spread_scale(catalog.EVALUATE_METRICS, plan.model, plan.delta)
    jobs = plan_jobs(params, open_heightmaps(catalog.HEIGHTMAPS),
                     catalog.TRAINED_MODEL(model=plan.model, delta=plan.delta),
                     catalog.HEIGHTMAPS, scale)[:plan.trials]
    with shared_prefect_api():
        results = map_on_task_runner(run_job, jobs,
                                     task_runner_for(params.runner, plan.workers),
                                     name="plan-trials")
    table = pd.DataFrame([row for result in results for row in result.rows])
    out.parent.mkdir(parents=True, exist_ok=True)
    write_parquet(table, out, units={"post_error_mm": "mm"})
    return table
