"""A simple baseline (`pasture.prediction.baselines`) as a forecaster: no spread, no training."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pasture.forecasting.interface import Forecast, Inputs
from pasture.prediction.baselines import Baseline


@dataclass(frozen=True)
class BaselineForecaster:
    baseline: Baseline
    climatology_mm: np.ndarray          # the training years' day-of-year climatology

    def forecast(self, inputs: Inputs, samples: int, seed: int) -> Forecast:
        """The same forecast for any `samples` and `seed`: a baseline draws nothing."""
        alpha = inputs.alpha
        mean = self.baseline(np.asarray(inputs.maps_mm, np.float64)[None],
                             inputs.days_of_year[None, :2 * alpha], self.climatology_mm)[0]
        return Forecast(np.maximum(mean, 0.0), None)
