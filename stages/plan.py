"""Stage `plan`: Monte Carlo trials of the deployment policies, as the paper's comparison.

Every policy plans on the same instances (`pasture.planning.trials`): utility under the paper's
objective (for each w1), its two parts, and the error of the forecast made after the
deployment. A budget curve (error against deployment days at a fixed l_t) gives the days the
intermittent policies save at the heuristic's error. Writes data/plan/ (trials.parquet,
budget_curve.parquet), metrics/plan.json, plots/plan/ and one MLflow run; timings go to the
log and MLflow only.

Trials run where params `runner` says: a plain process pool (`plan.workers`) or a Dask cluster,
through the Dask client's executor (adapters/runner.py), not as Prefect tasks on Prefect's
DaskTaskRunner: a DVC stage is a subprocess of `dvc repro` (under the pipeline flow's task or
not), and a flow started inside it would need a Prefect API of its own, a temporary server in
the stage and in every worker. `pasture trials` runs the same trials (adapters/trials.py) as
Prefect tasks, on the same runner as a DaskTaskRunner. Either way the results are identical.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import pandas as pd

from adapters import catalog
from adapters.fanout import map_items
from adapters.figures import plan_figures
from adapters.model_store import spread_scale
from adapters.params import Params
from adapters.runner import open_executor
from adapters.stage import Progress, run
from adapters.tables import (TRACKED_DIGITS, open_heightmaps, staged_outputs, with_reasons,
                             write_json, write_parquet)
from adapters.tracking import StageRun, flat_metrics
from adapters.trials import picks, plan_jobs, run_job
from adapters.settings.planning import build_objectives
from pasture.planning.comparison import (
    captured_share,
    ceiling,
    days_saved,
    paired_tests,
    policy_summary,
)
from pasture.planning.greedy import greedy
from pasture.planning.problem import Budget, Instance
from pasture.planning.trials import random_team


def largest_plan_seconds(params: Params, mean: np.ndarray, std: np.ndarray,
                         cell_m: float) -> dict[str, float]:
    """Seconds to plan the largest instance of the distribution with each objective's greedy."""
    settings = params.plan
    per_day, days = max(settings.budget.per_day), settings.budget.days[1]
    robots = random_team(tuple(settings.robots.noise_mm), tuple(settings.robots.cost),
                         per_day * days, np.random.default_rng(0))
    instance = Instance(mean, std**2, robots, Budget(per_day, days), cell_m)
    seconds = {}
    for name, objective in build_objectives(settings, settings.paper.w1[0]).items():
        started = time.perf_counter()
        greedy(instance, objective)
        seconds[f"seconds_per_plan_largest_{name}"] = time.perf_counter() - started
    return seconds


def main(params: Params, tracked: StageRun) -> None:
    settings = params.plan
    maps = open_heightmaps(catalog.HEIGHTMAPS)
    scale = spread_scale(catalog.EVALUATE_METRICS, settings.model, settings.delta)
    model = catalog.TRAINED_MODEL(model=settings.model, delta=settings.delta)
    jobs = plan_jobs(params, maps, model, catalog.HEIGHTMAPS, scale)
    started = time.perf_counter()
    with open_executor(params.runner, settings.workers) as executor:
        results = map_items(run_job, jobs, executor=executor, cost=picks,
                            done=Progress(len(jobs), "plan (trials and budget curve)").advance)
    timings = {"seconds_all_trials": time.perf_counter() - started}
    trials, curve_results = results[:settings.trials], results[settings.trials:]
    timings |= largest_plan_seconds(params, trials[0].mean_mm, trials[0].std_mm,
                                    maps.grid.square_cell_m)
    print("plan: " + ", ".join(f"{k} {v:.2f}" for k, v in timings.items()), file=sys.stderr)
    table = pd.DataFrame([row for result in trials for row in result.rows])
    curve = pd.DataFrame([row for result in curve_results for row in result.rows])
    references = table[table["w1"].isna()]          # no deployment and the perfect horizon
    metrics: dict[str, object] = {"trials": settings.trials, "ceiling": ceiling(references)}
    for w1 in settings.paper.w1:
        rows = pd.concat([table[table["w1"] == w1], references])
        summary = policy_summary(rows)
        for policy in settings.policies:
            summary[policy] |= captured_share(rows, policy)
        metrics[f"w1_{w1:g}"] = summary | {
            "paired_tests": paired_tests(table[table["w1"] == w1], settings.policies)}
    most = int(curve["days"].max())
    metrics |= with_reasons(
        {"days_saved_at_heuristic_error": days_saved(curve, "intermittent"),
         "days_saved_at_heuristic_error_submodular": days_saved(curve,
                                                                "intermittent_submodular")},
        {key: f"at no budget up to {most} days is the {policy} policy's mean error as low "
              f"as the heuristic's at {most} days"
         for key, policy in (("days_saved_at_heuristic_error", "intermittent"),
                             ("days_saved_at_heuristic_error_submodular",
                              "intermittent_submodular"))})
    with staged_outputs() as outputs:
        folder = outputs.path(catalog.PLAN)
        folder.mkdir()
        write_parquet(table, folder / "trials.parquet", units={"post_error_mm": "mm"},
                      digits=TRACKED_DIGITS)
        write_parquet(curve, folder / "budget_curve.parquet", units={"post_error_mm": "mm"},
                      digits=TRACKED_DIGITS)
        write_json(metrics, outputs.path(catalog.PLAN_METRICS))
        first = metrics[f"w1_{settings.paper.w1[0]:g}"]["intermittent"]
        headline = {"post_deployment_rmse_mm": first["post_error_mm_mean"]}
        write_json(headline, outputs.path(catalog.PLAN_HEADLINE))
        plan_figures(table, curve, trials, settings.paper.w1, settings.budget_curve.per_day,
                     maps.grid.cell_size_m, outputs.path(catalog.PLAN_FIGURES),
                     outputs.path(catalog.PLAN_SERIES))
    tracked.log_metrics(flat_metrics(metrics) | headline | timings)
    tracked.log_artifacts([catalog.PLAN_METRICS, *sorted(catalog.PLAN_FIGURES.glob("*.png"))])


if __name__ == "__main__":
    run(main, tracked="plan")
