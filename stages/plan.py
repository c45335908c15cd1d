"""Stage `plan`: Monte Carlo trials of the deployment policies, as the paper's comparison.

Every policy plans on the same instances (`pasture.planning.trials`): utility under the paper's
objective (for each w1), its two parts, and the error of the forecast made after the
deployment. A budget curve (error against deployment days at a fixed l_t) gives the days the
intermittent policies save at the heuristic's error. Writes data/plan/ (trials.parquet,
budget_curve.parquet), metrics/plan.json, plots/plan/ and one MLflow run; timings go to the
log and MLflow only.

Trials run on a plain process pool (`plan.workers`), not as Prefect tasks: a DVC stage is a
subprocess of `dvc repro` (under the pipeline flow's task or not), and a flow started inside it
would need a Prefect API of its own, a temporary server in the stage and in every worker.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from adapters import catalog
from adapters.fanout import map_items
from adapters.figures import plan_figures
from adapters.model_store import spread_scale, worker_world
from adapters.params import Params
from adapters.stage import run
from adapters.tables import open_heightmaps, staged_outputs, write_json, write_parquet
from adapters.tracking import StageRun, flat_metrics
from pasture.errors import InputError
from pasture.planning.comparison import days_saved, paired_tests, policy_summary
from pasture.planning.greedy import greedy
from pasture.planning.problem import Budget, Instance
from pasture.planning.trials import (
    TrialDraw,
    TrialResult,
    TrialSettings,
    draw_trials,
    monte_carlo_trial,
    random_team,
)
from pasture.prediction.sequences import window_starts


@dataclass(frozen=True)
class TrialJob:
    draw: TrialDraw
    settings: TrialSettings
    model: str
    keep_maps: bool = False


def picks(job: TrialJob) -> int:
    """A trial's plan size, which its cost grows with: the pool starts the largest first."""
    return job.draw.days * job.draw.per_day


def run_job(job: TrialJob) -> TrialResult:
    world = worker_world(catalog.TRAINED_MODEL(model=job.model, delta=job.settings.delta),
                         catalog.HEIGHTMAPS)
    return monte_carlo_trial(job.draw, world, job.settings, job.keep_maps)


def largest_plan_seconds(params: Params, mean: np.ndarray, std: np.ndarray,
                         cell_m: float) -> dict[str, float]:
    """Seconds to plan the largest instance of the distribution with each objective's greedy."""
    settings = params.plan
    per_day, days = max(settings.budget.per_day), settings.budget.days[1]
    robots = random_team(tuple(settings.robots.noise_mm), tuple(settings.robots.cost),
                         per_day * days, np.random.default_rng(0))
    instance = Instance(mean, std**2, robots, Budget(per_day, days), cell_m)
    seconds = {}
    for name, objective in settings.build_objectives(settings.paper.w1[0]).items():
        started = time.perf_counter()
        greedy(instance, objective)
        seconds[f"seconds_per_plan_largest_{name}"] = time.perf_counter() - started
    return seconds


def main(params: Params, tracked: StageRun) -> None:
    settings, alpha = params.plan, params.sequences.alpha
    maps = open_heightmaps(catalog.HEIGHTMAPS)
    starts = window_starts(maps.index, "test", 3 * alpha, settings.delta)
    if len(starts) == 0:
        raise InputError(str(catalog.HEIGHTMAPS / "index.parquet"), f"the test years hold no "
                         f"run of {3 * alpha} frames at stride {settings.delta} (inputs, "
                         "horizon, after)")
    if max(settings.budget.days[1], *settings.budget_curve.days) > alpha:
        raise InputError("params.yaml", f"plan.budget.days and plan.budget_curve.days must "
                         f"not exceed the horizon of {alpha} days")
    scale = spread_scale(catalog.EVALUATE_METRICS, settings.model, settings.delta)
    trial_settings = settings.build_trial_settings(scale)
    curve_settings = settings.build_trial_settings(scale, settings.paper.w1[:1])
    draws = draw_trials(settings.trials, starts, tuple(settings.budget.days),
                        settings.budget.per_day, settings.seed)
    jobs = [TrialJob(d, trial_settings, settings.model, keep_maps=d.index == 0) for d in draws]
    jobs += [TrialJob(TrialDraw(d.index, d.start, days, settings.budget_curve.per_day, d.seed),
                      curve_settings, settings.model)
             for d in draws[:settings.budget_curve.instances]
             for days in settings.budget_curve.days]
    started = time.perf_counter()
    results = map_items(run_job, jobs, settings.workers, cost=picks)
    timings = {"seconds_all_trials": time.perf_counter() - started}
    trials, curve_results = results[:len(draws)], results[len(draws):]
    timings |= largest_plan_seconds(params, trials[0].mean_mm, trials[0].std_mm,
                                    maps.grid.square_cell_m)
    print("plan: " + ", ".join(f"{k} {v:.2f}" for k, v in timings.items()), file=sys.stderr)
    table = pd.DataFrame([row for result in trials for row in result.rows])
    curve = pd.DataFrame([row for result in curve_results for row in result.rows])
    baseline = table[table["policy"] == "no_deployment"]
    metrics: dict[str, object] = {"trials": settings.trials}
    for w1 in settings.paper.w1:
        rows = pd.concat([table[table["w1"] == w1], baseline])
        metrics[f"w1_{w1:g}"] = policy_summary(rows) | {
            "paired_tests": paired_tests(table[table["w1"] == w1], settings.policies)}
    metrics["days_saved_at_heuristic_error"] = days_saved(curve, "intermittent")
    metrics["days_saved_at_heuristic_error_submodular"] = days_saved(
        curve, "intermittent_submodular")
    with staged_outputs() as outputs:
        folder = outputs.path(catalog.PLAN)
        folder.mkdir()
        write_parquet(table, folder / "trials.parquet", units={"post_error_mm": "mm"})
        write_parquet(curve, folder / "budget_curve.parquet", units={"post_error_mm": "mm"})
        write_json(metrics, outputs.path(catalog.PLAN_METRICS))
        first = metrics[f"w1_{settings.paper.w1[0]:g}"]["intermittent"]
        write_json({"rmse_mm": first["post_error_mm_mean"],
                    "days_saved": metrics["days_saved_at_heuristic_error"]},
                   outputs.path(catalog.PLAN_HEADLINE))
        plan_figures(table, curve, trials, settings.paper.w1, settings.budget_curve.per_day,
                     outputs.path(catalog.PLAN_FIGURES), outputs.path(catalog.PLAN_SERIES))
    tracked.log_metrics(flat_metrics(metrics) | timings)
    tracked.log_artifacts([catalog.PLAN_METRICS, *sorted(catalog.PLAN_FIGURES.glob("*.png"))])


if __name__ == "__main__":
    run(main, tracked="plan")
