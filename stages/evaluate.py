"""Stage `evaluate`: every trained model (with MC dropout uncertainty, raw and calibrated, and
without), every baseline and every fitted GP forecaster (`gp_<kernel>`, with its own posterior
spread) on the test years, per delta and lead time. The GP forecasters, whose exact posterior on
the field is the dearest forecast, forecast from every `evaluate.gp_every_forecasts`-th test
origin; their entries give their own `n_forecasts`, and each model's `on_gp_origins` its
per-lead scores on those same origins, for tables that set the two side by side.

Spread calibration is fitted on validation-year forecasts only. Writes metrics/evaluate.json
(and its headline), the paper's figures, RMSE-by-lead series for `dvc plots`, and one MLflow
run with a nested run per forecaster and stride; puts the test scores on the registered model
versions it scored and moves the `champion` alias (adapters/model_registry.py has the rule).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from concurrent.futures import Executor
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from adapters import catalog
from adapters.figures import (
    FigureSamples,
    error_against_spread_figure,
    lead_boxplot_figure,
    lead_maps_figure,
    predicted_against_true_figure,
)
from adapters.fanout import stream_items, submit_items
from adapters.forecast_jobs import ForecastJob, GPForecastJob, run_forecast_job, run_gp_forecast_job
from adapters.model_store import single_torch_thread
from adapters.params import Params
from adapters.runner import open_executor
from adapters.stage import Progress, run
from adapters.tables import Heightmaps, open_heightmaps, staged_outputs, write_csv, write_json
from adapters.model_registry import publish_evaluation
from adapters.tracking import StageRun, flat_metrics
from pasture.errors import InputError
from pasture.evaluation.bootstrap import headline_intervals
from pasture.evaluation.forecasts import (
    Forecast,
    FrameEnsemble,
    baseline_forecasts,
    crop_ensemble_forecasts,
)
from pasture.evaluation.metrics import RELIABILITY_LEVELS, MetricAccumulator
from pasture.prediction.calibration import (
    FIELD_COVARIATES,
    CalibrationFit,
    SpreadCalibration,
    field_covariates,
    pattern_spread,
    spread_scales,
    standardised_errors,
)
from pasture.registry import BASELINES, get_baseline
from pasture.days import calendar_days
from pasture.prediction.sequences import climatology_table, frame_offsets, sequence_starts
from pasture.prediction.tiling import Tiling

#: The crop-model ensemble's name among the forecasters.
CROP_ENSEMBLE = "crop_ensemble"
#: Model forecasts submitted to the workers and not yet scored (each a few MB).
FORECASTS_AHEAD = 8


def score_delta(params: Params, maps: Heightmaps, ensemble: FrameEnsemble, delta: int,
                rng: np.random.Generator, executor: Executor | None,
                ) -> tuple[dict[str, object], dict[str, FigureSamples], dict[str, dict]]:
    """Scores of every model and baseline at stride `delta`, the figures' samples and each
    scored forecaster's per-forecast totals and calibration curves; the models' and the GPs'
    forecasts run on `executor`'s workers (None: in this process)."""
    settings, alpha, index = params.evaluate, params.sequences.alpha, maps.index
    days_of_year = calendar_days(index["date"])
    tiling = Tiling(**settings.tiling.model_dump()) if settings.tiling else None
    test_starts = sequence_starts(index, "test", alpha, delta)[::settings.forecast_every_days]
    validation_starts = sequence_starts(index, "validation", alpha, delta)[
        ::settings.calibration.forecast_every_days]
    if len(test_starts) == 0 or len(validation_starts) == 0:
        raise InputError(str(catalog.HEIGHTMAPS), f"delta {delta}: the test or validation years "
                         f"are too short for {2 * alpha} frames at stride {delta}")
    origin_year = pd.to_datetime(index["date"]).dt.year.to_numpy()[
        test_starts + (alpha - 1) * delta]
    year_of = dict(zip(test_starts.tolist(), origin_year.tolist(), strict=True))
    pixels = settings.calibration.max_pixels // len(validation_starts)
    pattern = pattern_spread(
        maps.heights, sequence_starts(index, "train", alpha, delta)[
            ::settings.calibration.pattern_every_days],
        (alpha - 1) * delta, frame_offsets(alpha, delta)[alpha:])
    map_start = int(test_starts[len(test_starts) // 2])
    per_forecast = max(1, settings.scatter_pixels // len(test_starts))
    scores: dict[str, object] = {}
    samples_for: dict[str, FigureSamples] = {}
    scored: dict[str, MetricAccumulator] = {}

    field_means = index["mean_mm"].to_numpy(np.float64)
    climatology = climatology_table(index)

    def field_spread(start: int) -> np.ndarray:
        inputs = start + frame_offsets(alpha, delta)[:alpha]
        return field_covariates(field_means[inputs], days_of_year[inputs], climatology,
                                ensemble.change(start, alpha, delta)[1])

    def model_forecasts(name: str, starts: np.ndarray, samples: int, chunk: int,
                        seed: int) -> Iterator[Forecast]:
        jobs = (ForecastJob(catalog.TRAINED_MODEL(model=name, delta=delta), catalog.HEIGHTMAPS,
                            int(start), samples, chunk, tiling, seed) for start in starts)
        return stream_items(run_forecast_job, jobs, executor, ahead=FORECASTS_AHEAD)

    gp_starts = test_starts[::settings.gp_every_forecasts]
    on_gp_origins = set(gp_starts.tolist())
    progress = Progress(len(params.train.models) * 2 + 1, f"evaluate delta {delta} (models)")
    for name in params.train.models:
        fit = CalibrationFit(max(1, pixels), pattern, rng)
        single: list[np.ndarray] = []
        for forecast in model_forecasts(name, validation_starts, settings.mc_samples,
                                        settings.mc_chunk, settings.seed + 1):
            fit.add(forecast.truth_mm - forecast.mean_mm, forecast.std_mm,
                    field_spread(forecast.start))
            single.append(standardised_errors(forecast.mean_mm[None], forecast.std_mm[None],
                                              forecast.truth_mm[None], max(1, pixels), rng))
        calibration = fit.fit(settings.calibration.level)
        scales = spread_scales(single, settings.calibration.level)
        progress.advance()
        raw = MetricAccumulator(alpha, with_uncertainty=True)
        calibrated = MetricAccumulator(alpha, with_uncertainty=True)
        beside_gp = MetricAccumulator(alpha, with_uncertainty=False)
        samples_for[name] = FigureSamples(map_start, per_forecast, rng)
        for forecast in model_forecasts(name, test_starts, settings.mc_samples,
                                        settings.mc_chunk, settings.seed):
            std = calibration.std(forecast.std_mm, field_spread(forecast.start))
            year = [year_of[forecast.start]]
            raw.update(forecast.mean_mm[None], forecast.truth_mm[None], forecast.std_mm[None],
                       year)
            calibrated.update(forecast.mean_mm[None], forecast.truth_mm[None], std[None], year)
            if forecast.start in on_gp_origins:
                beside_gp.update(forecast.mean_mm[None], forecast.truth_mm[None], labels=year)
            samples_for[name].add(forecast, std, per_forecast)
        deterministic = MetricAccumulator(alpha, with_uncertainty=False)
        for forecast in model_forecasts(name, test_starts, 0, 1, settings.seed):
            deterministic.update(forecast.mean_mm[None], forecast.truth_mm[None],
                                 labels=[year_of[forecast.start]])
        progress.advance()
        scores[name] = calibrated.summary() | {
            "calibration": calibration_entry(calibration),
            "spread_scale": [float(s) for s in scales],
            "on_gp_origins": {"by_lead": beside_gp.summary()["by_lead"],
                              "n_forecasts": int(len(gp_starts))}}
        scored |= {name: calibrated, f"{name}_uncalibrated": raw,
                   f"{name}_no_ue": deterministic}
        scores[f"{name}_uncalibrated"] = raw.summary()
        scores[f"{name}_no_ue"] = deterministic.summary()
    gp_pending = {kernel: submit_items(run_gp_forecast_job, [
        GPForecastJob(catalog.GP_FIT(kernel=kernel, delta=delta), catalog.HEIGHTMAPS,
                      int(start), alpha, delta, settings.seed, climatology)
        for start in gp_starts], executor) for kernel in params.gp.kernels}   # while the
    for name in BASELINES:                                                   # baselines run
        accumulator = MetricAccumulator(alpha, with_uncertainty=False)
        samples_for[name] = FigureSamples(map_start, per_forecast, rng)
        for forecast in baseline_forecasts(get_baseline(name), climatology, maps.heights,
                                           days_of_year, test_starts, alpha, delta):
            accumulator.update(forecast.mean_mm[None], forecast.truth_mm[None],
                               labels=[year_of[forecast.start]])
            samples_for[name].add(forecast, None, per_forecast)
        scores[name], scored[name] = accumulator.summary(), accumulator
    scores[CROP_ENSEMBLE], scored[CROP_ENSEMBLE], samples_for[CROP_ENSEMBLE] = score_crop_ensemble(
        ensemble, maps.heights, days_of_year, validation_starts, test_starts, year_of, alpha,
        delta, settings.calibration.level, CalibrationFit(max(1, pixels), pattern, rng),
        field_spread, map_start, per_forecast, rng)
    for kernel, forecasts in gp_pending.items():
        name = f"gp_{kernel}"
        accumulator = MetricAccumulator(alpha, with_uncertainty=True)
        # its own sample stream, so the models' calibration and figures draw as before
        samples_for[name] = FigureSamples(map_start, per_forecast,
                                          np.random.default_rng((settings.seed, delta)))
        for forecast in forecasts:
            accumulator.update(forecast.mean_mm[None], forecast.truth_mm[None],
                               forecast.std_mm[None], [year_of[forecast.start]])
            samples_for[name].add(forecast, forecast.std_mm, per_forecast)
        scores[name] = accumulator.summary() | {"n_forecasts": int(len(gp_starts))}
        scored[name] = accumulator
    progress.advance()
    totals = {name: accumulator.forecast_totals() for name, accumulator in scored.items()}

    def intervals(model: str) -> dict[str, object]:
        return headline_intervals(
            totals, origin_year, model, list(BASELINES.names()), [CROP_ENSEMBLE],
            block=-(-alpha * delta // settings.forecast_every_days),
            draws=settings.bootstrap_draws, rng=np.random.default_rng((settings.seed, delta, 2)))

    tested = {name: intervals(name) for name in params.train.models}   # every model's, not
    for name, tests in tested.items():                                  # only the champion's
        scores[name]["against_baselines"] = {key: tests[key] for key in (
            "best_baseline", "skill", "skill_ci", "p_value")}
    best = min(params.train.models, key=lambda name: scores[name]["rmse"])
    scores["summary"] = tested[best]
    curves = {name: accumulator.calibration_curves() for name, accumulator in scored.items()
              if accumulator.with_uncertainty}
    return (scores | {"n_forecasts": int(len(test_starts)),
                      "test_years": sorted({int(year) for year in origin_year})},
            samples_for, curves)


def score_crop_ensemble(ensemble: FrameEnsemble, heights: np.ndarray, days_of_year: np.ndarray,
                        validation_starts: np.ndarray, test_starts: np.ndarray,
                        year_of: dict[int, int], alpha: int, delta: int, level: float,
                        fit: CalibrationFit, field_spread: Callable[[int], np.ndarray],
                        map_start: int, per_forecast: int, rng: np.random.Generator,
                        ) -> tuple[dict[str, object], MetricAccumulator, FigureSamples]:
    """The crop-model ensemble as a forecaster with spread: the field covariates (its own
    spread among them) and the field's pattern spread, calibrated on the validation years as
    the models' are."""
    for forecast in crop_ensemble_forecasts(ensemble, heights, days_of_year, validation_starts,
                                            alpha, delta):
        fit.add(forecast.truth_mm - forecast.mean_mm, None, field_spread(forecast.start))
    calibration = fit.fit(level)
    accumulator = MetricAccumulator(alpha, with_uncertainty=True)
    samples = FigureSamples(map_start, per_forecast, rng)
    for forecast in crop_ensemble_forecasts(ensemble, heights, days_of_year, test_starts,
                                            alpha, delta):
        std = calibration.std(None, field_spread(forecast.start))
        accumulator.update(forecast.mean_mm[None], forecast.truth_mm[None], std[None],
                           [year_of[forecast.start]])
        samples.add(forecast, std, per_forecast)
    return (accumulator.summary() | {"calibration": calibration_entry(calibration)}, accumulator,
            samples)


def calibration_entry(calibration: SpreadCalibration) -> dict[str, list]:
    """A fitted calibration as metrics/evaluate.json lists it: `field` per lead holds one
    coefficient per name in `field_covariates`."""
    return calibration.as_dict() | {"field_covariates": list(FIELD_COVARIATES)}


def frame_ensemble(index: pd.DataFrame) -> FrameEnsemble:
    """The crop ensemble and the growth model's height at every heightmap frame (its site and
    date), from the crop_ensemble and height stages' tables."""
    table = pd.read_parquet(catalog.CROP_ENSEMBLE)
    history = pd.read_parquet(catalog.HEIGHT_HISTORY, columns=["site", "date", "height_mm"])
    keys = pd.MultiIndex.from_arrays([index["site"].astype(str),
                                      pd.to_datetime(index["date"])])
    leads = int(table["lead"].max())
    wide = table.assign(site=table["site"].astype(str)).pivot_table(
        index=["site", "date"], columns="lead", values=["mean_mm", "std_mm"])
    wide = wide.reindex(keys)
    origin = history.assign(site=history["site"].astype(str)).set_index(
        ["site", "date"])["height_mm"].reindex(keys).to_numpy()
    mean = wide["mean_mm"].to_numpy()
    if np.isnan(origin).any() or mean.shape[1] != leads:
        raise InputError(str(catalog.CROP_ENSEMBLE), "the crop ensemble does not cover every "
                         "heightmap frame: run the crop_ensemble stage on the same history")
    return FrameEnsemble(mean, wide["std_mm"].to_numpy(), origin)


def evaluate_headline(summary: dict[str, object]) -> dict[str, object]:
    """The best trained model of one stride: its RMSE, its skill (1 - its RMSE over the best
    simple baseline's) and its calibrated 90% coverage, and their bootstrap ranges (lists,
    which `dvc metrics show` leaves out of its table; the p-values are in the summary)."""
    keys = ("rmse_mm", "skill", "coverage_90")
    return {key: summary[key] for key in keys} | {
        "ranges_90": {key: summary[f"{key}_ci"] for key in keys}}


def forecasters(scores: dict[str, object]) -> dict[str, dict]:
    """The scored forecasters of one stride (entries with per-lead scores)."""
    return {name: entry for name, entry in scores.items()
            if isinstance(entry, dict) and "by_lead" in entry}


def write_curves(curves: dict[str, dict], delta: int, pit: Path, reliability: Path) -> None:
    """PIT histograms and reliability curves of every forecaster with spread, as DVC plots."""
    for name, curve in curves.items():
        bins = len(curve["pit"])
        write_csv(pit / f"delta{delta}-{name}.csv",
                  {"pit": [f"{(b + 0.5) / bins:.3f}" for b in range(bins)],
                   "share": [f"{value:.5f}" for value in curve["pit"]]})
        write_csv(reliability / f"delta{delta}-{name}.csv",
                  {"nominal": [f"{level:.1f}" for level in RELIABILITY_LEVELS],
                   "observed": [f"{value:.5f}" for value in curve["reliability"]]})


def main(params: Params, tracked: StageRun) -> None:
    torch.set_num_threads(params.train.loop.threads)
    maps = open_heightmaps(catalog.HEIGHTMAPS)
    ensemble = frame_ensemble(maps.index)
    rng = np.random.default_rng(params.evaluate.seed)
    results, figures, curves = {}, {}, {}
    baselines = [*BASELINES.names(), CROP_ENSEMBLE,
                 *(f"gp_{kernel}" for kernel in params.gp.kernels)]
    # the forecasts run on evaluate.workers local processes or the Dask cluster of `runner`
    with open_executor(params.runner, params.evaluate.workers, single_torch_thread) as executor:
        for delta in params.sequences.deltas:
            results[f"delta_{delta}"], figures[delta], curves[delta] = score_delta(
                params, maps, ensemble, delta, rng, executor)
    with staged_outputs() as outputs:
        write_json(results, outputs.path(catalog.EVALUATE_METRICS))
        write_json(evaluate_headline(results[f"delta_{params.sequences.deltas[0]}"]["summary"]),
                   outputs.path(catalog.EVALUATE_HEADLINE))
        plots = outputs.path(catalog.EVALUATE_FIGURES)
        series = outputs.path(catalog.EVALUATE_SERIES)
        pit = outputs.path(catalog.EVALUATE_PIT)
        reliability = outputs.path(catalog.EVALUATE_RELIABILITY)
        for folder in (plots, series, pit, reliability):
            folder.mkdir()
        for delta, samples_for in figures.items():
            models = {name: samples_for[name] for name in params.train.models}
            lead_maps_figure(models, params.evaluate.map_leads, delta,
                             plots / f"maps_delta{delta}.png")
            predicted_against_true_figure(samples_for, delta,
                                          plots / f"predicted_true_delta{delta}.png")
            error_against_spread_figure(models, delta, plots / f"error_spread_delta{delta}.png")
            lead_boxplot_figure(samples_for, delta, plots / f"mean_by_lead_delta{delta}.png")
            for name, values in forecasters(results[f"delta_{delta}"]).items():
                rmse = values["by_lead"]["rmse"]
                write_csv(series / f"delta{delta}-{name}.csv",
                          {"lead": range(1, len(rmse) + 1),
                           "rmse_mm": [f"{value:.4f}" for value in rmse]})
            write_curves(curves[delta], delta, pit, reliability)
    tracked.log_metrics(flat_metrics(results))
    tracked.log_artifacts([catalog.EVALUATE_METRICS, *sorted(catalog.EVALUATE_FIGURES.glob("*"))])
    champions = publish_evaluation(
        {delta: forecasters(results[f"delta_{delta}"]) for delta in params.sequences.deltas},
        params.train.models, baselines,
        lambda model, delta: catalog.TRAINED_MODEL(model=model, delta=delta), tracked.run_id)
    for delta, winner in champions.items():
        verdict = winner or "none (no model beats every baseline)"
        print(f"evaluate: delta {delta}: champion {verdict}", file=sys.stderr)


if __name__ == "__main__":
    run(main, tracked="evaluate")
