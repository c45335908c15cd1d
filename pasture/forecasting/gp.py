"""A fitted Gaussian process (`pasture.gp.forecast.GPForecaster`) as a forecaster: its exact
posterior given random pixels of the input maps, and, given measurements of the horizon, the
exact posterior given both (each measurement with its robot's noise)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pasture.forecasting.assimilation import Measurements
from pasture.forecasting.interface import Assimilated, Forecast, Inputs
from pasture.gp.forecast import GPForecaster
from pasture.gp.regression import Points


@dataclass(frozen=True)
class GPFieldForecaster:
    gp: GPForecaster
    climatology_mm: np.ndarray          # the prior means' climatology

    def _conditioned(self, inputs: Inputs, seed: int) -> tuple[np.ndarray, Points]:
        """The prior mean of every frame of `inputs` and the training pixels drawn with
        `seed` (the same for a forecast and its assimilation)."""
        maps = np.asarray(inputs.maps_mm, np.float64)
        prior = np.broadcast_to(self.gp.prior_mean(maps, inputs.days_of_year,
                                                   self.climatology_mm),
                                (len(inputs.days_of_year), *maps.shape[1:]))
        return prior, self.gp.training_points(maps, prior, np.random.default_rng(seed))

    def forecast(self, inputs: Inputs, samples: int, seed: int) -> Forecast:
        """The posterior's mean and pixel spread; `samples` plays no part (it is exact)."""
        alpha = inputs.alpha
        prior, training = self._conditioned(inputs, seed)
        mean, std = self.gp.predict(self.gp.posterior(training), np.arange(alpha, 2 * alpha),
                                    alpha, inputs.maps_mm.shape[1:], prior)
        return Forecast(mean, std)

    def assimilate(self, inputs: Inputs, horizon: Forecast, measurements: Measurements,
                   leads: int, seed: int) -> Assimilated:
        alpha, shape = inputs.alpha, inputs.maps_mm.shape[1:]
        prior, training = self._conditioned(inputs, seed)
        points = [training]
        if len(measurements):
            m = measurements
            points.append(self.gp.measurement_points(alpha + m.day, m.row, m.col, m.value_mm,
                                                     m.noise_mm, prior, alpha, shape))
        posterior = self.gp.posterior(*points)

        def mean(frames: np.ndarray) -> np.ndarray:
            return self.gp.predict(posterior, frames, alpha, shape, prior, variance=False)[0]

        return Assimilated(mean(np.arange(alpha, 2 * alpha)),
                           mean(np.arange(2 * alpha, 2 * alpha + leads)))
