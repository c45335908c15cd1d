"""Stage `plan`: Monte Carlo trials of the deployment policies, as the paper's comparison.

Every policy plans on the same instances (forecast origin, budget l ~ U{low..high}, l_t from
`plan.budget.per_day`, l_t * l robots of random noise and cost): utility under the paper's
objective (for each w1), its two parts, and the error of the forecast made after the
deployment. A budget curve (error against deployment days at a fixed l_t) gives the days the
intermittent policy saves at the heuristic's error. Trials fan out as Prefect tasks
(`plan.runner`). Writes data/plan/ (trials.parquet, budget_curve.parquet), metrics/plan.json,
plots/plan/ and one MLflow run.
"""

from __future__ import annotations

import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import wilcoxon

from pasture.errors import InputError
from pasture.planning.greedy import greedy
from pasture.planning.problem import Budget, Instance
from pasture.prediction.sequences import window_starts
from stages.common import run
from stages.io import open_heightmaps, staged_outputs, write_json, write_parquet
from stages.params import Params, PlanParams
from stages.plots import (
    budget_curve_figure,
    deployment_maps_figure,
    error_raster_figure,
    policy_boxplots_figure,
)
from stages.tracking import flat_metrics, log_run
from stages.trials import TrialSpec, cell_size_m, objectives, random_team, run_trial

HEIGHTMAPS = Path("data/processed/heightmaps")
EVALUATION = Path("metrics/evaluate.json")
OUTPUT = Path("data/plan")
METRICS = Path("metrics/plan.json")
PLOTS = Path("plots/plan")


def spread_scale(settings: PlanParams) -> tuple[float, ...]:
    try:
        scores = json.loads(EVALUATION.read_text())
        return tuple(scores[f"delta_{settings.delta}"][settings.model]["spread_scale"])
    except (FileNotFoundError, KeyError) as exc:
        raise InputError(str(EVALUATION), f"no spread_scale for {settings.model} at delta "
                         f"{settings.delta} ({exc}); `dvc repro evaluate` writes it") from None


def trial_specs(settings: PlanParams, starts: np.ndarray, scale: tuple[float, ...],
                alpha: int) -> tuple[list[TrialSpec], list[TrialSpec]]:
    """The Monte Carlo trials and the budget-curve runs (the first instances' origins and
    robots at each curve budget, the first w1 only)."""
    rng = np.random.default_rng(settings.seed)
    low, high = settings.budget.days
    if high > alpha or max(settings.budget_curve.days) > alpha:
        raise InputError("params.yaml", f"plan.budget.days and plan.budget_curve.days must not "
                         f"exceed the horizon of {alpha} days")
    trials = [TrialSpec(i, int(rng.choice(starts)), int(rng.integers(low, high + 1)),
                        int(rng.choice(settings.budget.per_day)), settings.seed * 1000 + i,
                        settings, scale, keep_maps=i == 0)
              for i in range(settings.trials)]
    curve_settings = settings.model_copy(update={
        "paper": settings.paper.model_copy(update={"w1": settings.paper.w1[:1]})})
    curve = [TrialSpec(t.index, t.start, days, settings.budget_curve.per_day, t.seed,
                       curve_settings, scale)
             for t in trials[:settings.budget_curve.instances]
             for days in settings.budget_curve.days]
    return trials, curve


def execute(specs: list[TrialSpec], settings: PlanParams) -> list[dict[str, object]]:
    if settings.runner == "prefect":
        from flows.trials import run_trials

        return run_trials(specs, settings.workers)
    if settings.workers == 1:
        return [run_trial(spec) for spec in specs]
    with ProcessPoolExecutor(max_workers=settings.workers) as pool:
        return list(pool.map(run_trial, specs))


def policy_summary(table: pd.DataFrame) -> dict[str, dict[str, float]]:
    summary = {}
    for policy, rows in table.groupby("policy", sort=False):
        values = {"post_error_mm_mean": float(rows["post_error_mm"].mean()),
                  "post_error_mm_std": float(rows["post_error_mm"].std(ddof=0)),
                  "horizon_error_mm_mean": float(rows["horizon_error_mm"].mean())}
        if rows["utility"].notna().all():
            values |= {"utility_mean": float(rows["utility"].mean()),
                       "utility_std": float(rows["utility"].std(ddof=0)),
                       "uncertainty_mean": float(rows["uncertainty"].mean()),
                       "waiting_mean": float(rows["waiting"].mean()),
                       "picks_mean": float(rows["picks"].mean()),
                       "days_used_mean": float(rows["days_used"].mean())}
        summary[str(policy)] = values
    return summary


def paired_tests(table: pd.DataFrame, policies: list[str]) -> dict[str, dict[str, float]]:
    """Post-deployment error of each intermittent policy against each baseline, paired by
    trial: mean difference (negative: intermittent better), trials won, Wilcoxon p."""
    errors = table.pivot_table(index="trial", columns="policy", values="post_error_mm")
    tests = {}
    for ours in ("intermittent", "intermittent_submodular"):
        for other in ("heuristic", "random", "lawnmower"):
            if ours in policies and other in policies:
                difference = errors[ours] - errors[other]
                p = float(wilcoxon(difference).pvalue) if np.any(difference != 0) else 1.0
                tests[f"{ours}_vs_{other}"] = {"mean_difference_mm": float(difference.mean()),
                                               "wins": int((difference < 0).sum()),
                                               "trials": int(len(difference)), "p_value": p}
    return tests


def days_saved(curve: pd.DataFrame, ours: str) -> float | None:
    """Deployment days `ours` saves at the heuristic's error with the most days: the most
    days minus the fewest days at which `ours` is at least as accurate (None: never)."""
    means = curve.groupby(["policy", "days"])["post_error_mm"].mean()
    if ours not in means.index.get_level_values(0):
        return None
    most = int(curve["days"].max())
    target = means.loc[("heuristic", most)]
    enough = [d for d, error in means.loc[ours].items() if error <= target]
    return float(most - min(enough)) if enough else None


def largest_plan_seconds(settings: PlanParams, mean: np.ndarray,
                         std: np.ndarray) -> dict[str, float]:
    """Seconds to plan the largest instance of the distribution (most days x most per day)
    with each objective's greedy, on a trial's horizon maps."""
    per_day, days = max(settings.budget.per_day), settings.budget.days[1]
    robots = random_team(settings, per_day * days, np.random.default_rng(0))
    instance = Instance(mean, std**2, robots, Budget(per_day, days), cell_size_m(mean))
    seconds = {}
    for name, objective in objectives(settings, settings.paper.w1[0]).items():
        started = time.perf_counter()
        greedy(instance, objective)
        seconds[name] = time.perf_counter() - started
    return seconds


def main(params: Params) -> None:
    settings, alpha = params.plan, params.sequences.alpha
    maps = open_heightmaps(HEIGHTMAPS)
    starts = window_starts(maps.index, "test", 3 * alpha, settings.delta)
    if len(starts) == 0:
        raise InputError(str(HEIGHTMAPS / "index.parquet"), f"the test years hold no run of "
                         f"{3 * alpha} frames at stride {settings.delta} (inputs, horizon, after)")
    trials, curve_specs = trial_specs(settings, starts, spread_scale(settings), alpha)
    started = time.perf_counter()
    results = execute(trials + curve_specs, settings)
    trial_seconds = time.perf_counter() - started
    main_results, curve_results = results[:len(trials)], results[len(trials):]
    figure_trial = main_results[0]
    largest = largest_plan_seconds(settings, figure_trial["mean"], figure_trial["std"])
    table = pd.DataFrame([row for result in main_results for row in result["rows"]])
    curve = pd.DataFrame([row for result in curve_results for row in result["rows"]])
    baseline = table[table["policy"] == "no_deployment"]
    metrics: dict[str, object] = {}
    for w1 in settings.paper.w1:
        rows = pd.concat([table[table["w1"] == w1], baseline])
        metrics[f"w1_{w1:g}"] = policy_summary(rows) | {
            "paired_tests": paired_tests(table[table["w1"] == w1], settings.policies)}
    metrics |= {
        "days_saved_at_heuristic_error": days_saved(curve, "intermittent"),
        "days_saved_at_heuristic_error_submodular": days_saved(curve, "intermittent_submodular"),
        "seconds_per_plan_largest": largest["paper"],
        "seconds_per_plan_largest_submodular": largest["variance_reduction"],
        "seconds_all_trials": trial_seconds, "trials": settings.trials,
    }
    error_maps = {name: np.mean([r["error_maps"][name] for r in main_results], axis=0)
                  for name in main_results[0]["error_maps"]}
    with staged_outputs() as outputs:
        folder = outputs.path(OUTPUT)
        folder.mkdir()
        write_parquet(table, folder / "trials.parquet", units={"post_error_mm": "mm"})
        write_parquet(curve, folder / "budget_curve.parquet", units={"post_error_mm": "mm"})
        write_json(metrics, outputs.path(METRICS))
        plots = outputs.path(PLOTS)
        plots.mkdir()
        for w1 in settings.paper.w1:
            policy_boxplots_figure(table[table["w1"] == w1], baseline, w1,
                                   plots / f"policies_w1_{w1:g}.png")
        first_w1 = f"intermittent@w1={settings.paper.w1[0]:g}"
        deployment_maps_figure(figure_trial["std"] ** 2, {
            name: figure_trial["plans"][key] for name, key in
            (("intermittent", first_w1), ("intermittent_submodular", "intermittent_submodular"),
             ("heuristic", "heuristic"))
            if key in figure_trial["plans"]}, plots / "deployments.png")
        error_raster_figure(error_maps, first_w1, plots / "error_raster.png")
        means = curve.groupby(["days", "policy"])["post_error_mm"].mean().unstack()
        means.reset_index().to_csv(plots / "budget_curve.csv", index=False)
        budget_curve_figure(means, settings.budget_curve.per_day, plots / "budget_curve.png")
    log_run(params.tracking.experiment, "plan", {"plan": settings.model_dump()},
            flat_metrics(metrics), artifacts=[METRICS, *sorted(PLOTS.glob("*.png"))])


if __name__ == "__main__":
    run(main)
