"""Forecasts from measured maps scored beside forecasts from the synthesised maps of the same
days: what flying in place of synthesis does to a forecast."""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
import pandas as pd

from pasture.evaluation.metrics import MetricAccumulator
from pasture.forecasting.interface import Forecaster, Inputs
from pasture.prediction.sequences import frame_offsets, frame_soil_water, sequence_starts


def score_forecasts_from_inputs(
    models: Mapping[str, Callable[[], Forecaster]], index: pd.DataFrame, heights: np.ndarray,
    days_of_year: np.ndarray, cell_m: float, measured: Mapping[int, np.ndarray], alpha: int,
    delta: int, samples: int, seed: int,
) -> dict[str, object]:
    """The latest test forecast at `delta` whose alpha input days were all measured: each
    model's forecast from the measured maps (`point_cloud`) and from the synthesised maps of
    the same days (`synthetic`), scored on the synthesised maps after. `measured` maps
    heightmap frames to measured maps (mm); `models` loads each model by name (only when
    there is a forecast to make). Empty when no forecast's inputs were measured."""
    inputs = frame_offsets(alpha, delta)[:alpha]
    starts = [s for s in sequence_starts(index, "test", alpha, delta).tolist()
              if all(int(s + o) in measured for o in inputs)]
    if not starts:
        return {}
    frames = max(starts) + frame_offsets(alpha, delta)
    truth = np.asarray(heights[frames[alpha:]], np.float64)
    sources = {"point_cloud": np.stack([measured[int(f)] for f in frames[:alpha]]),
               "synthetic": np.asarray(heights[frames[:alpha]], np.float64)}
    scores: dict[str, object] = {
        "origin": str(pd.Timestamp(index["date"].iloc[int(frames[alpha - 1])]).date())}
    soil_water = frame_soil_water(index)[frames]
    for name, load in models.items():
        forecaster = load()
        scores[name] = {}
        for source, frames_mm in sources.items():
            forecast = forecaster.forecast(
                Inputs(frames_mm, days_of_year[frames], cell_m, soil_water), samples, seed)
            accumulator = MetricAccumulator(alpha, with_uncertainty=True)
            accumulator.update(forecast.mean_mm[None], truth[None], forecast.std_mm[None])
            summary = accumulator.summary()
            scores[name][source] = {"rmse_mm": summary["rmse"], "mae_mm": summary["mae"],
                                    "mape_pct": summary["mape"], "astd_mm": summary["astd"]}
    return scores
