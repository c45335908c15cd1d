"""Stage `gp`: the paper's second comparison, a Gaussian-process + mutual-information pipeline
against the DL pipeline, as a factorial (`pasture.planning.pipelines`).

On the first `gp.comparison.trials` of the plan stage's trials (same origins, budgets, teams,
truth and noise streams), each forecaster {dl, gp} plans with each placement, is updated by
its own rule and forecasts the frames after the horizon. Also: the paper's prediction table at
forecast steps 5 and 15 (from metrics/evaluate.json, where the DL models and the GPs are scored
on the same test forecasts) and the exactness of structured MI against the dense covariance on
the paper's reduced ground set. Writes data/gp/comparison/trials.parquet, metrics/gp.json,
plots/gp/, metrics/gp_tables.md (ours beside the paper's numbers) and one MLflow run.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from adapters import catalog
from adapters.fanout import map_items
from adapters.figures import gp_figures
from adapters.forecast_jobs import StoredForecaster, worker_forecaster
from adapters.gp_store import load_gp
from adapters.model_store import spread_scale
from adapters.params import Params
from adapters.runner import open_executor
from adapters.stage import Progress, run
from adapters.tables import (TRACKED_DIGITS, open_heightmaps, staged_outputs, write_json,
                             write_parquet)
from adapters.tracking import StageRun, flat_metrics
from adapters.settings.planning import build_objectives
from adapters.trials import build_trial_settings, trial_network
from pasture.errors import InputError
from pasture.planning.comparison import pipeline_ceilings, pipeline_summary, pipeline_tests
from pasture.planning.mi_check import dense_check
from pasture.planning.mutual_information import MutualInformation
from pasture.planning.pipelines import PipelineResult, PipelineSettings, pipeline_trial
from pasture.planning.problem import Budget, Instance
from pasture.planning.trials import TrialDraw, draw_trials, random_team
from pasture.prediction.sequences import window_starts

PAPER_PAIR = ("dl+intermittent", "gp+mutual_information")   # the paper's two pipelines
STEPS = (5, 15)                       # the paper's table and figure (the horizon's last, if shorter)
PAPER = {   # the paper's Tables (mm): prediction at steps 5 and 15; pipelines over 50 trials
    "prediction": {"alpha_5": {"truth": 181.53, "dl": 169.82, "dl_error": 11.71,
                               "gp": 149.87, "gp_error": 31.66},
                   "alpha_15": {"truth": 164.42, "dl": 158.83, "dl_error": 5.60,
                                "gp": 117.08, "gp_error": 47.34}},
    "pipeline": {"dl": {"post_error_mm_mean": 11.39, "post_error_mm_std": 0.08},
                 "gp": {"post_error_mm_mean": 36.09, "post_error_mm_std": 0.21}},
}


@dataclass(frozen=True)
class PipelineJob:
    draw: TrialDraw
    settings: PipelineSettings
    forecasters: dict[str, StoredForecaster]     # by name: the paper's "dl" and "gp"
    keep_maps: bool = False


def picks(job: PipelineJob) -> int:
    """A trial's plan size, which its cost grows with: the pool starts the largest first."""
    return job.draw.days * job.draw.per_day


def run_job(job: PipelineJob) -> PipelineResult:
    opened = {name: worker_forecaster(source, catalog.HEIGHTMAPS)
              for name, source in job.forecasters.items()}
    archive = next(iter(opened.values()))[1]
    return pipeline_trial(job.draw, {name: forecaster for name, (forecaster, _) in opened.items()},
                          archive, job.settings, job.keep_maps)


def steps(alpha: int) -> list[int]:
    return sorted({min(step, alpha) for step in STEPS})


def prediction_table(params: Params) -> dict[str, dict[str, dict[str, float]]]:
    """Steps 5 and 15 of every DL model and GP at the plan's stride, from evaluate's scores,
    all on the GP's origins (the models' `on_gp_origins`), so they share the truth."""
    scores = json.loads(catalog.EVALUATE_METRICS.read_text())[f"delta_{params.plan.delta}"]
    by_lead = {model: scores[model]["on_gp_origins"]["by_lead"]
               for model in params.train.models}
    by_lead |= {f"gp_{k}": scores[f"gp_{k}"]["by_lead"] for k in params.gp.kernels}
    table = {}
    for step in steps(params.sequences.alpha):
        table[f"alpha_{step}"] = {
            model: {name: leads[name][step - 1]
                    for name in ("rmse", "mae", "mape", "truth_mean", "prediction_mean")}
            for model, leads in by_lead.items()}
    return table


def markdown_tables(metrics: dict, params: Params) -> str:
    """The paper's two tables with ours beside them."""
    dl = params.plan.model
    gp = f"gp_{params.gp.comparison.kernel}"
    lines = ["# The paper's second comparison, reproduced", "",
             f"Prediction at forecast steps 5 and 15 (test years, stride "
             f"{params.plan.delta}; DL = {dl}, GP = {gp}; both from the GP's forecast origins, "
             "evaluate.gp_every_forecasts): mean true and predicted height, and the paper's "
             "error (their difference); our RMSE beside it.", "",
             "| step | source | truth | DL | DL error | DL RMSE | GP | GP error | GP RMSE |",
             "|---|---|---|---|---|---|---|---|---|"]
    for key, rows in metrics["prediction"].items():
        ours_dl, ours_gp = rows[dl], rows[gp]
        lines.append(f"| {key.split('_')[1]} | ours | {ours_dl['truth_mean']:.2f} | "
                     f"{ours_dl['prediction_mean']:.2f} | "
                     f"{abs(ours_dl['truth_mean'] - ours_dl['prediction_mean']):.2f} | "
                     f"{ours_dl['rmse']:.2f} | {ours_gp['prediction_mean']:.2f} | "
                     f"{abs(ours_gp['truth_mean'] - ours_gp['prediction_mean']):.2f} | "
                     f"{ours_gp['rmse']:.2f} |")
        paper = PAPER["prediction"].get(key)
        if paper:
            lines.append(f"| {key.split('_')[1]} | paper | {paper['truth']:.2f} | "
                         f"{paper['dl']:.2f} | {paper['dl_error']:.2f} | | {paper['gp']:.2f} | "
                         f"{paper['gp_error']:.2f} | |")
    lines += ["", f"Error after deployment over {metrics['trials']} trials (mm): the paper's DL "
              f"pipeline ({PAPER_PAIR[0]}) and GP pipeline ({PAPER_PAIR[1]}).", "",
              "| pipeline | ours mean | ours std | paper mean | paper std |", "|---|---|---|---|---|"]
    for name, paper in zip(PAPER_PAIR, PAPER["pipeline"].values(), strict=True):
        ours = metrics["pipeline"][name]
        lines.append(f"| {name} | {ours['post_error_mm_mean']:.2f} | "
                     f"{ours['post_error_mm_std']:.2f} | {paper['post_error_mm_mean']:.2f} | "
                     f"{paper['post_error_mm_std']:.2f} |")
    lines += ["", "Every forecaster + placement (mean +- std over trials, mm):", "",
              "| combination | error after deployment | horizon error |", "|---|---|---|"]
    for name, row in metrics["pipeline"].items():
        lines.append(f"| {name} | {row['post_error_mm_mean']:.2f} +- "
                     f"{row['post_error_mm_std']:.2f} | {row['horizon_error_mm_mean']:.2f} |")
    return "\n".join(lines) + "\n"


def mi_exactness(params: Params, objective: MutualInformation, cell_m: float,
                 shape: tuple[int, int]) -> dict[str, object]:
    """Structured against dense MI on the paper's reduced ground set (side x side cells)."""
    check = params.gp.comparison.dense_check
    rows, cols = shape
    per_day, days = check.per_day, min(check.days, params.sequences.alpha)
    robots = random_team(tuple(params.plan.robots.noise_mm), tuple(params.plan.robots.cost),
                         per_day * days, np.random.default_rng(params.plan.seed))
    reduced = Instance(np.zeros((params.sequences.alpha, check.side, check.side)),
                       np.ones((params.sequences.alpha, check.side, check.side)), robots,
                       Budget(per_day, days), cell_m * rows / check.side)
    error, picks = dense_check(objective, reduced, check.locations,
                               np.random.default_rng(params.plan.seed))
    return {"dense_grid": [check.side, check.side, params.sequences.alpha],
            "dense_picks": picks, "dense_max_rel_error": power_of_ten_above(error)}


def power_of_ten_above(error: float) -> float:
    """The power of ten at or above `error`: the structured MI's error against the dense one
    is floating-point noise whose last bits differ on every CPU, so the metrics keep its order
    of magnitude."""
    return 0.0 if error <= 0 else 10.0 ** math.ceil(math.log10(error))


def main(params: Params, tracked: StageRun) -> None:
    settings, plan, alpha = params.gp, params.plan, params.sequences.alpha
    comparison = settings.comparison
    maps = open_heightmaps(catalog.HEIGHTMAPS)
    starts = window_starts(maps.index, "test", 3 * alpha, plan.delta)
    if len(starts) == 0:
        raise InputError(str(catalog.HEIGHTMAPS / "index.parquet"), f"the test years hold no "
                         f"run of {3 * alpha} frames at stride {plan.delta}")
    gp = load_gp(catalog.GP_FIT(kernel=comparison.kernel, delta=plan.delta))
    mutual_information = MutualInformation(gp.kernel, gp.theta, plan.delta, plan.delta)
    objectives = build_objectives(plan, plan.paper.w1[0]) | {
        "mutual_information": mutual_information}
    pipeline = PipelineSettings(build_trial_settings(plan, alpha, plan.paper.w1[:1]),
                                tuple(comparison.placements), objectives, ceiling_for=("dl",))
    forecasters = {
        "dl": trial_network(plan, catalog.TRAINED_MODEL(model=plan.model, delta=plan.delta),
                            spread_scale(catalog.EVALUATE_METRICS, plan.model, plan.delta)),
        "gp": StoredForecaster("gp", catalog.GP_FIT(kernel=comparison.kernel, delta=plan.delta))}
    draws = draw_trials(plan.trials, starts, tuple(plan.budget.days), plan.budget.per_day,
                        plan.seed)[:comparison.trials]
    jobs = [PipelineJob(d, pipeline, forecasters, keep_maps=d.index == comparison.example_trial)
            for d in draws]
    started = time.perf_counter()
    progress = Progress(len(jobs), "gp trials")
    with open_executor(params.runner, comparison.workers) as executor:   # params `runner`
        results = map_items(run_job, jobs, executor=executor, done=progress.advance,
                            cost=picks)
    timings = {"seconds_all_trials": time.perf_counter() - started}
    table = pd.DataFrame([row for result in results for row in result.rows])
    metrics: dict[str, object] = {"trials": len(draws), "kernel": comparison.kernel,
                                  "prediction": prediction_table(params)}
    metrics["pipeline"] = pipeline_summary(table)
    metrics["ceiling"] = pipeline_ceilings(table)
    metrics["paired_tests"] = pipeline_tests(table, comparison.placements, PAPER_PAIR)
    mi_rows = table[table["placement"] == "mutual_information"]
    check = params.gp.comparison.dense_check
    print(f"gp: structured MI against the dense covariance on {check.side} x {check.side} "
          f"cells, {check.locations} locations ...", file=sys.stderr, flush=True)
    started = time.perf_counter()
    metrics["mi"] = {"grid": [*maps.heights.shape[1:], alpha],
                     "picks": int(mi_rows["picks"].max()) if len(mi_rows) else 0} | \
        mi_exactness(params, mutual_information, maps.grid.square_cell_m, maps.heights.shape[1:])
    timings["seconds_dense_check"] = time.perf_counter() - started
    metrics["paper_reference"] = PAPER
    print("gp: " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()), file=sys.stderr)
    example = results[comparison.example_trial]
    frames = example.rows[0]["start"] + plan.delta * np.arange(alpha, 2 * alpha)
    error_maps = {key: np.mean([r.error_maps[key] for r in results], axis=0)
                  for key in example.error_maps}
    with staged_outputs() as outputs:
        folder = outputs.path(catalog.GP_COMPARISON)
        folder.mkdir()
        write_parquet(table, folder / "trials.parquet",
                      units={"post_error_mm": "mm", "horizon_error_mm": "mm"},
                      digits=TRACKED_DIGITS)
        write_json(metrics, outputs.path(catalog.GP_METRICS))
        headline = {"post_deployment_rmse_mm": metrics["pipeline"]["gp+mutual_information"]
                    ["post_error_mm_mean"]}
        write_json(headline, outputs.path(catalog.GP_HEADLINE))
        figures = outputs.path(catalog.GP_FIGURES)
        gp_figures(table, example, np.asarray(maps.heights[frames], np.float64), steps(alpha),
                   error_maps, PAPER_PAIR, maps.grid.cell_size_m, figures,
                   outputs.path(catalog.GP_SERIES))
        outputs.path(catalog.GP_TABLES).write_text(markdown_tables(metrics, params))
    tracked.log_metrics(headline | flat_metrics({k: v for k, v in metrics.items()
                                      if k != "paper_reference"}) | timings)
    tracked.log_artifacts([catalog.GP_METRICS, catalog.GP_TABLES,
                           *sorted(catalog.GP_FIGURES.glob("*.png"))])


if __name__ == "__main__":
    run(main, tracked="gp")
