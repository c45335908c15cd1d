"""A trained network as a forecaster: its module, the feature encoder it was trained with, the
calibration of its MC dropout spread and how measurements correct its forecasts."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import nn

from pasture.forecasting.assimilation import Kriging, Measurements, krige_update
from pasture.forecasting.interface import Assimilated, Forecast, Inputs
from pasture.prediction.mc_dropout import forecast_field
from pasture.prediction.sequences import FeatureEncoder
from pasture.prediction.tiling import Tiling


@dataclass(frozen=True)
class NetworkForecaster:
    """MC dropout over `module`: `samples` passes give the mean and spread (0: one
    deterministic pass and no spread), `chunk` of them at a time (None: all), fully
    convolutional or by `tiling`'s blended windows. `spread_scale` (per lead) calibrates the
    spread; `kriging` corrects a forecast by measurements of it (`assimilate`)."""

    module: nn.Module
    encoder: FeatureEncoder
    spread_scale: tuple[float, ...] | None = None
    chunk: int | None = None
    tiling: Tiling | None = None
    kriging: Kriging | None = None

    @property
    def alpha(self) -> int:
        return self.encoder.alpha

    @property
    def delta(self) -> int:
        return self.encoder.delta

    def configured(self, **settings: object) -> NetworkForecaster:
        """The same network with other settings (e.g. a calibration, an MC chunk)."""
        return replace(self, **settings)

    def forecast(self, inputs: Inputs, samples: int, seed: int) -> Forecast:
        """The encoder sees the inputs and the calendar of the alpha frames after them; the
        growth model's soil water on the origin weights the crop prior's members."""
        generator = torch.Generator().manual_seed(seed) if samples else None
        mean, std = self.forecast_batch(np.asarray(inputs.maps_mm)[None],
                                        inputs.days_of_year[None],
                                        np.array([inputs.soil_water_on(self.alpha - 1)]),
                                        samples, generator)
        return Forecast(mean[0], None if std is None else std[0])

    def forecast_batch(self, maps_mm: np.ndarray, days_of_year: np.ndarray,
                       soil_water: np.ndarray | None, samples: int,
                       generator: torch.Generator | None,
                       ) -> tuple[np.ndarray, np.ndarray | None]:
        """Mean and spread (B, alpha, M, N) of a batch of inputs (B, alpha, M, N) at once,
        their calendars (B, >= 2 alpha) and origins' soil water (B,; None: unknown), the
        dropout masks drawn in turn from `generator` (a season's one stream)."""
        encoded, future = self.encoder.encode(
            np.asarray(maps_mm, np.float64), np.asarray(days_of_year)[:, :2 * self.alpha],
            origin_soil_water=soil_water)
        mean, variance = forecast_field(self.module, encoded, future, samples,
                                        self.chunk or samples, self.tiling, generator)
        mean_mm = np.maximum(self.encoder.to_mm(mean.double().numpy()), 0.0)
        if variance is None:
            return mean_mm, None
        std_mm = np.sqrt(variance.double().numpy()) * self.encoder.std_mm
        if self.spread_scale is not None:
            std_mm = std_mm * np.asarray(self.spread_scale)[:, None, None]
        return mean_mm, std_mm

    def assimilate(self, inputs: Inputs, horizon: Forecast, measurements: Measurements,
                   leads: int, seed: int) -> Assimilated:
        """The horizon kriged towards the measurements, then the network's deterministic
        forecast from the corrected horizon."""
        if self.kriging is None or horizon.std_mm is None:
            raise ValueError("assimilating needs the network's kriging settings and a "
                             "forecast with spread")
        corrected = krige_update(horizon.mean_mm, horizon.std_mm, measurements,
                                 self.kriging, inputs.cell_m)
        alpha = self.alpha
        water = (None if inputs.soil_water is None
                 else np.asarray(inputs.soil_water)[alpha:])
        after = self.forecast(Inputs(corrected, inputs.days_of_year[alpha:3 * alpha],
                                     inputs.cell_m, water), 0, seed)
        return Assimilated(corrected, after.mean_mm[:leads])
