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
from collections.abc import Iterator
from concurrent.futures import Executor
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from adapters import catalog
from adapters.crop_tables import open_frame_ensemble
from adapters.fanout import stream_items
from adapters.figures import (
    FigureSamples,
    error_against_spread_figure,
    lead_boxplot_figure,
    lead_maps_figure,
    predicted_against_true_figure,
)
from adapters.forecast_jobs import ForecastJob, StoredForecaster, open_archive, run_forecast_job
from adapters.model_registry import publish_evaluation
from adapters.model_store import single_torch_thread
from adapters.params import Params
from adapters.runner import open_executor
from adapters.stage import Progress, run
from adapters.tables import Heightmaps, open_heightmaps, staged_outputs, write_csv, write_json
from adapters.tracking import StageRun, flat_metrics
from pasture.days import calendar_days
from pasture.errors import InputError
from pasture.evaluation.metrics import RELIABILITY_LEVELS
from pasture.evaluation.protocol import Design, Scoring, StrideScores, score_stride, scoring
from pasture.forecasting.archive import OriginForecast, origin_forecasts
from pasture.forecasting.baseline import BaselineForecaster
from pasture.forecasting.crop_ensemble import CropEnsembleForecaster, FrameEnsemble
from pasture.forecasting.interface import Forecaster
from pasture.prediction.calibration import field_covariates, pattern_spread
from pasture.prediction.sequences import climatology_table, frame_offsets, sequence_starts
from pasture.prediction.tiling import Tiling
from pasture.registry import BASELINES, get_baseline

#: The crop-model ensemble's name among the forecasters.
CROP_ENSEMBLE = "crop_ensemble"
#: Model forecasts submitted to the workers and not yet scored (each a few MB).
FORECASTS_AHEAD = 8


def scorings(params: Params) -> list[Scoring]:
    """Every forecaster evaluate scores, in the order the figures' random draws follow."""
    kinds = ({name: "network" for name in params.train.models}
             | {name: "baseline" for name in BASELINES.names()} | {CROP_ENSEMBLE: "crop_ensemble"}
             | {f"gp_{kernel}": "gp" for kernel in params.gp.kernels})
    return [scoring(name, kind) for name, kind in kinds.items()]


def score_delta(params: Params, maps: Heightmaps, ensemble: FrameEnsemble, delta: int,
                rng: np.random.Generator, executor: Executor | None) -> StrideScores:
    """`pasture.evaluation.protocol` on stride `delta`: the networks' and the GPs' forecasts
    run on `executor`'s workers (None: in this process), the baselines' and the crop
    ensemble's here."""
    settings, alpha, index = params.evaluate, params.sequences.alpha, maps.index
    days_of_year = calendar_days(index["date"])
    tiling = Tiling(**settings.tiling.model_dump()) if settings.tiling else None
    test_starts = sequence_starts(index, "test", alpha, delta)[::settings.forecast_every_days]
    validation_starts = sequence_starts(index, "validation", alpha, delta)[
        ::settings.calibration.forecast_every_days]
    if len(test_starts) == 0 or len(validation_starts) == 0:
        raise InputError(str(catalog.HEIGHTMAPS), f"delta {delta}: the test or validation years "
                         f"are too short for {2 * alpha} frames at stride {delta}")
    field_means = index["mean_mm"].to_numpy(np.float64)
    climatology = climatology_table(index)

    def field_spread(start: int) -> np.ndarray:
        inputs = start + frame_offsets(alpha, delta)[:alpha]
        return field_covariates(field_means[inputs], days_of_year[inputs], climatology,
                                ensemble.change(int(inputs[-1]), alpha, delta)[1])

    design = Design(
        alpha, delta, test_starts, validation_starts,
        origin_year=pd.to_datetime(index["date"]).dt.year.to_numpy()[
            test_starts + (alpha - 1) * delta],
        sparse_every=settings.gp_every_forecasts, mc_samples=settings.mc_samples,
        seed=settings.seed, level=settings.calibration.level,
        pixels=settings.calibration.max_pixels // len(validation_starts),
        pattern_mm=pattern_spread(
            maps.heights, sequence_starts(index, "train", alpha, delta)[
                ::settings.calibration.pattern_every_days],
            (alpha - 1) * delta, frame_offsets(alpha, delta)[alpha:]),
        field_spread=field_spread,
        per_forecast=max(1, settings.scatter_pixels // len(test_starts)),
        bootstrap_block=-(-alpha * delta // settings.forecast_every_days),
        bootstrap_draws=settings.bootstrap_draws, references=(CROP_ENSEMBLE,))
    archive = open_archive(maps)
    here: dict[str, Forecaster] = {
        name: BaselineForecaster(get_baseline(name), climatology) for name in BASELINES.names()}
    here[CROP_ENSEMBLE] = CropEnsembleForecaster(ensemble, delta)
    stored = {name: StoredForecaster("network", catalog.TRAINED_MODEL(model=name, delta=delta),
                                     chunk=settings.mc_chunk, tiling=tiling)
              for name in params.train.models}
    stored |= {f"gp_{kernel}": StoredForecaster("gp", catalog.GP_FIT(kernel=kernel, delta=delta))
               for kernel in params.gp.kernels}
    progress = Progress(sum(1 + s.calibrated + s.mc_dropout for s in scorings(params)),
                        f"evaluate delta {delta}")

    def forecasts(name: str, starts: np.ndarray, samples: int,
                  seed: int) -> Iterator[OriginForecast]:
        if name in here:
            yield from origin_forecasts(here[name], archive, starts, alpha, delta, samples, seed)
        else:
            jobs = (ForecastJob(stored[name], catalog.HEIGHTMAPS, int(start), alpha, delta,
                                samples, seed) for start in starts)
            yield from stream_items(run_forecast_job, jobs, executor, ahead=FORECASTS_AHEAD)
        progress.advance(note=f"{name} ({len(starts)} forecasts)")

    map_start = int(test_starts[len(test_starts) // 2])
    result = score_stride(design, scorings(params), forecasts,
                          lambda stream: FigureSamples(map_start, design.per_forecast, stream),
                          rng)
    result.scores.update({"n_forecasts": int(len(test_starts)),
                          "test_years": sorted({int(year) for year in design.origin_year})})
    return result


def evaluate_headline(summary: dict[str, object]) -> dict[str, object]:
    """The best trained model of the first stride: its test RMSE and its bootstrap range (a
    list, which `dvc metrics show` leaves out of its table); its skill, coverage and p-values
    are in the summary of metrics/evaluate.json and in the report."""
    return {"test_rmse_mm": summary["rmse_mm"],
            "ranges_90": {"test_rmse_mm": summary["rmse_mm_ci"]}}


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
    ensemble = open_frame_ensemble(maps.index, catalog.CROP_ENSEMBLE, catalog.HEIGHT_HISTORY)
    rng = np.random.default_rng(params.evaluate.seed)
    results, figures, curves = {}, {}, {}
    baselines = [s.name for s in scorings(params) if not s.mc_dropout]
    # the forecasts run on evaluate.workers local processes or the Dask cluster of `runner`
    with open_executor(params.runner, params.evaluate.workers, single_torch_thread) as executor:
        for delta in params.sequences.deltas:
            scored = score_delta(params, maps, ensemble, delta, rng, executor)
            results[f"delta_{delta}"] = scored.scores
            figures[delta], curves[delta] = scored.figures, scored.curves
    with staged_outputs() as outputs:
        write_json(results, outputs.path(catalog.EVALUATE_METRICS))
        headline = evaluate_headline(results[f"delta_{params.sequences.deltas[0]}"]["summary"])
        write_json(headline, outputs.path(catalog.EVALUATE_HEADLINE))
        plots = outputs.path(catalog.EVALUATE_FIGURES)
        series = outputs.path(catalog.EVALUATE_SERIES)
        pit = outputs.path(catalog.EVALUATE_PIT)
        reliability = outputs.path(catalog.EVALUATE_RELIABILITY)
        for folder in (plots, series, pit, reliability):
            folder.mkdir()
        for delta, samples_for in figures.items():
            models = {name: samples_for[name] for name in params.train.models}
            lead_maps_figure(models, params.evaluate.map_leads, delta, maps.grid.cell_size_m,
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
    tracked.log_metrics(flat_metrics(results) | flat_metrics(headline))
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
