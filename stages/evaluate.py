"""Stage `evaluate`: every trained model (with MC dropout uncertainty, raw and calibrated, and
without), every baseline and every fitted GP forecaster (`gp_<kernel>`, with its own posterior
spread) on the test years, per delta and lead time.

Spread calibration is fitted on validation-year forecasts only. Writes metrics/evaluate.json
(and its headline), the paper's figures, RMSE-by-lead series for `dvc plots`, and one MLflow
run with a nested run per forecaster and stride; puts the test scores on the registered model
versions it scored and moves the `champion` alias (adapters/model_registry.py has the rule).
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from adapters import catalog
from adapters.figures import (
    FigureSamples,
    error_against_spread_figure,
    lead_boxplot_figure,
    lead_maps_figure,
    predicted_against_true_figure,
)
from adapters.model_store import load_gp, load_trained
from adapters.params import Params
from adapters.stage import Progress, run
from adapters.tables import Heightmaps, open_heightmaps, staged_outputs, write_csv, write_json
from adapters.model_registry import publish_evaluation
from adapters.tracking import StageRun, flat_metrics
from pasture.errors import InputError
from pasture.evaluation.forecasts import (
    baseline_forecasts,
    gp_forecasts,
    model_forecasts,
    spread_calibration,
)
from pasture.evaluation.metrics import MetricAccumulator
from pasture.prediction.baselines import BASELINES, get_baseline
from pasture.prediction.sequences import calendar_days, climatology_table, sequence_starts
from pasture.prediction.tiling import Tiling


def score_delta(params: Params, maps: Heightmaps, delta: int, rng: np.random.Generator,
                ) -> tuple[dict[str, object], dict[str, FigureSamples]]:
    """Scores of every model and baseline at stride `delta`, and the figures' samples."""
    settings, alpha, index = params.evaluate, params.sequences.alpha, maps.index
    days_of_year = calendar_days(index["date"])
    tiling = Tiling(**settings.tiling.model_dump()) if settings.tiling else None
    test_starts = sequence_starts(index, "test", alpha, delta)[::settings.forecast_every_days]
    validation_starts = sequence_starts(index, "validation", alpha, delta)[
        ::settings.calibration.forecast_every_days]
    if len(test_starts) == 0 or len(validation_starts) == 0:
        raise InputError(str(catalog.HEIGHTMAPS), f"delta {delta}: the test or validation years "
                         f"are too short for {2 * alpha} frames at stride {delta}")
    map_start = int(test_starts[len(test_starts) // 2])
    per_forecast = max(1, settings.scatter_pixels // len(test_starts))
    scores: dict[str, object] = {}
    samples_for: dict[str, FigureSamples] = {}
    progress = Progress(len(params.train.models) * 2 + 1, f"evaluate delta {delta} (models)")
    for name in params.train.models:
        trained = load_trained(catalog.TRAINED_MODEL(model=name, delta=delta))
        scales = spread_calibration(trained.module, trained.encoder, maps.heights, days_of_year,
                                    validation_starts, settings.mc_samples, settings.mc_chunk,
                                    tiling, settings.seed + 1, settings.calibration.max_pixels,
                                    settings.calibration.level, rng)
        progress.advance()
        raw = MetricAccumulator(alpha, with_uncertainty=True)
        calibrated = MetricAccumulator(alpha, with_uncertainty=True)
        samples_for[name] = FigureSamples(map_start, per_forecast, rng)
        for forecast in model_forecasts(trained.module, trained.encoder, maps.heights,
                                        days_of_year, test_starts, settings.mc_samples,
                                        settings.mc_chunk, tiling, settings.seed):
            std = forecast.std_mm * scales[:, None, None]
            raw.update(forecast.mean_mm[None], forecast.truth_mm[None], forecast.std_mm[None])
            calibrated.update(forecast.mean_mm[None], forecast.truth_mm[None], std[None])
            samples_for[name].add(forecast, std, per_forecast)
        deterministic = MetricAccumulator(alpha, with_uncertainty=False)
        for forecast in model_forecasts(trained.module, trained.encoder, maps.heights,
                                        days_of_year, test_starts, 0, 1, tiling, settings.seed):
            deterministic.update(forecast.mean_mm[None], forecast.truth_mm[None])
        progress.advance()
        scores[name] = calibrated.summary() | {"spread_scale": [float(s) for s in scales]}
        scores[f"{name}_uncalibrated"] = raw.summary()
        scores[f"{name}_no_ue"] = deterministic.summary()
    climatology = climatology_table(index)
    for name in BASELINES:
        accumulator = MetricAccumulator(alpha, with_uncertainty=False)
        samples_for[name] = FigureSamples(map_start, per_forecast, rng)
        for forecast in baseline_forecasts(get_baseline(name), climatology, maps.heights,
                                           days_of_year, test_starts, alpha, delta):
            accumulator.update(forecast.mean_mm[None], forecast.truth_mm[None])
            samples_for[name].add(forecast, None, per_forecast)
        scores[name] = accumulator.summary()
    for kernel in params.gp.kernels:
        forecaster = load_gp(catalog.GP_FIT(kernel=kernel, delta=delta))
        name = f"gp_{kernel}"
        accumulator = MetricAccumulator(alpha, with_uncertainty=True)
        # its own sample stream, so the models' calibration and figures draw as before
        samples_for[name] = FigureSamples(map_start, per_forecast,
                                          np.random.default_rng((settings.seed, delta)))
        for forecast in gp_forecasts(forecaster, climatology, maps.heights, days_of_year,
                                     test_starts, alpha, delta, settings.seed):
            accumulator.update(forecast.mean_mm[None], forecast.truth_mm[None],
                               forecast.std_mm[None])
            samples_for[name].add(forecast, forecast.std_mm, per_forecast)
        scores[name] = accumulator.summary()
    progress.advance()
    return scores | {"forecasts": int(len(test_starts))}, samples_for


def evaluate_headline(scores: dict[str, object], models: list[str],
                      baselines: list[str]) -> dict[str, float]:
    """The best trained model of one stride: its RMSE, its skill (1 - its RMSE over the best
    baseline's) and its calibrated 90% coverage."""
    best = min(models, key=lambda name: scores[name]["rmse"])
    baseline = min(scores[name]["rmse"] for name in baselines)
    return {"rmse_mm": scores[best]["rmse"], "skill": 1.0 - scores[best]["rmse"] / baseline,
            "coverage_90": scores[best]["coverage_90"]}


def main(params: Params, tracked: StageRun) -> None:
    torch.set_num_threads(params.train.loop.threads)
    maps = open_heightmaps(catalog.HEIGHTMAPS)
    rng = np.random.default_rng(params.evaluate.seed)
    results, figures = {}, {}
    baselines = [*BASELINES.names(), *(f"gp_{kernel}" for kernel in params.gp.kernels)]
    for delta in params.sequences.deltas:
        results[f"delta_{delta}"], figures[delta] = score_delta(params, maps, delta, rng)
    with staged_outputs() as outputs:
        write_json(results, outputs.path(catalog.EVALUATE_METRICS))
        write_json(evaluate_headline(results[f"delta_{params.sequences.deltas[0]}"],
                                     params.train.models, baselines),
                   outputs.path(catalog.EVALUATE_HEADLINE))
        plots = outputs.path(catalog.EVALUATE_FIGURES)
        series = outputs.path(catalog.EVALUATE_SERIES)
        plots.mkdir()
        series.mkdir()
        for delta, samples_for in figures.items():
            models = {name: samples_for[name] for name in params.train.models}
            lead_maps_figure(models, params.evaluate.map_leads, delta,
                             plots / f"maps_delta{delta}.png")
            predicted_against_true_figure(samples_for, delta,
                                          plots / f"predicted_true_delta{delta}.png")
            error_against_spread_figure(models, delta, plots / f"error_spread_delta{delta}.png")
            lead_boxplot_figure(samples_for, delta, plots / f"mean_by_lead_delta{delta}.png")
            for name, values in results[f"delta_{delta}"].items():
                if isinstance(values, dict):
                    rmse = values["by_lead"]["rmse"]
                    write_csv(series / f"delta{delta}-{name}.csv",
                              {"lead": range(1, len(rmse) + 1),
                               "rmse_mm": [f"{value:.4f}" for value in rmse]})
    tracked.log_metrics(flat_metrics(results))
    tracked.log_artifacts([catalog.EVALUATE_METRICS, *sorted(catalog.EVALUATE_FIGURES.glob("*"))])
    champions = publish_evaluation(
        {delta: results[f"delta_{delta}"] for delta in params.sequences.deltas},
        params.train.models, baselines,
        lambda model, delta: catalog.TRAINED_MODEL(model=model, delta=delta), tracked.run_id)
    for delta, winner in champions.items():
        verdict = winner or "none (no model beats every baseline)"
        print(f"evaluate: delta {delta}: champion {verdict}", file=sys.stderr)


if __name__ == "__main__":
    run(main, tracked="evaluate")
