"""Stage `evaluate`: every trained model (with MC dropout uncertainty, raw and calibrated, and
without) and every baseline on the test years, per delta and lead time.

Spread calibration is fitted on validation-year forecasts only. Writes metrics/evaluate.json,
the paper's figures and per-lead CSVs for `dvc plots`, and logs one MLflow run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from pasture.evaluation.forecasts import Forecast, baseline_forecasts, model_forecasts
from pasture.evaluation.metrics import MetricAccumulator
from pasture.prediction.baselines import BASELINES
from pasture.prediction.calibration import spread_scales, standardised_errors
from pasture.prediction.sequences import calendar_days, climatology_table, sequence_starts
from pasture.prediction.tiling import Tiling
from stages.common import Progress, run
from stages.io import Heightmaps, open_heightmaps, staged_outputs, write_json
from stages.models import TrainedModel, load_trained, model_folder
from stages.params import EvaluateParams, Params
from stages.plots import (
    error_against_spread_figure,
    lead_boxplot_figure,
    lead_maps_figure,
    predicted_against_true_figure,
)
from stages.tracking import flat_metrics, log_run

HEIGHTMAPS = Path("data/processed/heightmaps")
METRICS = Path("metrics/evaluate.json")
PLOTS = Path("plots/evaluate")


class FigureSamples:
    """What the figures need from a stream of forecasts: the maps of one forecast, a pixel
    sample for scatter plots and the field means per lead for box plots."""

    def __init__(self, map_start: int, pixels: int, rng: np.random.Generator) -> None:
        self.map_start, self.pixels, self.rng = map_start, pixels, rng
        self.maps: Forecast | None = None
        self.truth: list[np.ndarray] = []
        self.mean: list[np.ndarray] = []
        self.std: list[np.ndarray] = []
        self.field_means: list[np.ndarray] = []
        self.truth_means: list[np.ndarray] = []

    def add(self, forecast: Forecast, std: np.ndarray | None, per_forecast: int) -> None:
        if forecast.start == self.map_start:
            self.maps = Forecast(forecast.start, forecast.truth_mm, forecast.mean_mm, std)
        chosen = self.rng.integers(0, forecast.truth_mm.size, size=per_forecast)
        self.truth.append(forecast.truth_mm.ravel()[chosen])
        self.mean.append(forecast.mean_mm.ravel()[chosen])
        if std is not None:
            self.std.append(std.ravel()[chosen])
        self.field_means.append(forecast.mean_mm.mean(axis=(1, 2)))
        self.truth_means.append(forecast.truth_mm.mean(axis=(1, 2)))


def calibrate(trained: TrainedModel, maps: Heightmaps, days_of_year: np.ndarray,
              starts: np.ndarray, settings: EvaluateParams, tiling: Tiling | None,
              rng: np.random.Generator) -> np.ndarray:
    """Per-lead spread factors from MC forecasts of validation sequences."""
    per_forecast = max(1, settings.calibration.max_pixels // max(len(starts), 1))
    samples = [
        standardised_errors(f.mean_mm[None], f.std_mm[None], f.truth_mm[None], per_forecast, rng)
        for f in model_forecasts(trained.module, trained.encoder, maps.heights, days_of_year,
                                 starts, settings.mc_samples, settings.mc_chunk, tiling,
                                 settings.seed + 1)
    ]
    return spread_scales(samples, settings.calibration.level)


def main(params: Params) -> None:
    settings, alpha = params.evaluate, params.sequences.alpha
    torch.set_num_threads(params.train.loop.threads)
    maps = open_heightmaps(HEIGHTMAPS)
    index = maps.index
    days_of_year = calendar_days(index["date"])
    climatology = climatology_table(index)
    tiling = Tiling(**settings.tiling.model_dump()) if settings.tiling else None
    rng = np.random.default_rng(settings.seed)
    results: dict[str, dict[str, object]] = {}
    figures: dict[int, dict[str, FigureSamples]] = {}
    for delta in params.sequences.deltas:
        test_starts = sequence_starts(index, "test", alpha, delta)[::settings.forecast_every_days]
        validation_starts = sequence_starts(index, "validation", alpha, delta)[
            ::settings.calibration.forecast_every_days]
        if len(test_starts) == 0 or len(validation_starts) == 0:
            raise ValueError(f"delta {delta}: the test or validation years are too short for "
                             f"{2 * alpha} frames at stride {delta}")
        map_start = int(test_starts[len(test_starts) // 2])
        per_forecast = max(1, settings.scatter_pixels // len(test_starts))
        scores, samples_for = {}, {}
        progress = Progress(len(params.train.models) * 2 + 1, f"evaluate delta {delta} (models)")
        for name in params.train.models:
            trained = load_trained(model_folder(name, delta))
            scales = calibrate(trained, maps, days_of_year, validation_starts, settings,
                               tiling, rng)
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
                                            days_of_year, test_starts, 0, 1, tiling,
                                            settings.seed):
                deterministic.update(forecast.mean_mm[None], forecast.truth_mm[None])
            progress.advance()
            scores[name] = calibrated.summary() | {"spread_scale": [float(s) for s in scales]}
            scores[f"{name}_uncalibrated"] = raw.summary()
            scores[f"{name}_no_ue"] = deterministic.summary()
        for name, baseline in BASELINES.items():
            accumulator = MetricAccumulator(alpha, with_uncertainty=False)
            samples_for[name] = FigureSamples(map_start, per_forecast, rng)
            for forecast in baseline_forecasts(baseline, climatology, maps.heights,
                                               days_of_year, test_starts, alpha, delta):
                accumulator.update(forecast.mean_mm[None], forecast.truth_mm[None])
                samples_for[name].add(forecast, None, per_forecast)
            scores[name] = accumulator.summary()
        progress.advance()
        results[f"delta_{delta}"] = scores | {"forecasts": int(len(test_starts))}
        figures[delta] = samples_for

    with staged_outputs() as outputs:
        write_json(results, outputs.path(METRICS))
        for delta, samples_for in figures.items():
            models = {name: samples_for[name] for name in params.train.models}
            lead_maps_figure(models, settings.map_leads, delta,
                             outputs.path(PLOTS / f"maps_delta{delta}.png"))
            predicted_against_true_figure(samples_for, delta,
                                          outputs.path(PLOTS / f"predicted_true_delta{delta}.png"))
            error_against_spread_figure(models, delta,
                                        outputs.path(PLOTS / f"error_spread_delta{delta}.png"))
            lead_boxplot_figure(samples_for, delta,
                                outputs.path(PLOTS / f"mean_by_lead_delta{delta}.png"))
            _lead_table(results[f"delta_{delta}"], outputs.path(PLOTS / f"rmse_delta{delta}.csv"))
    log_run(params.tracking.experiment, "evaluate",
            {"evaluate": settings.model_dump(), "sequences": params.sequences.model_dump(),
             "models": params.train.models},
            flat_metrics(results), artifacts=[METRICS, *sorted(PLOTS.glob("*"))])


def _lead_table(scores: dict[str, object], path: Path) -> None:
    """RMSE per lead time, one column per model or baseline (a `dvc plots` source)."""
    names = [name for name, values in scores.items() if isinstance(values, dict)]
    leads = len(scores[names[0]]["by_lead"]["rmse"])
    lines = [",".join(["lead", *names])]
    for lead in range(leads):
        lines.append(",".join([str(lead + 1)] + [f"{scores[n]['by_lead']['rmse'][lead]:.4f}"
                                                 for n in names]))
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    run(main)
