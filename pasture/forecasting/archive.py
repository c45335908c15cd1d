"""A heightmap series (synthesised or perceived) as the forecasters' source of inputs and the
truth they are scored on."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from pasture.forecasting.interface import Forecast, Forecaster, Inputs


@dataclass(frozen=True)
class Archive:
    heights_mm: np.ndarray               # (frames, M, N), e.g. memory-mapped
    days_of_year: np.ndarray             # calendar day of every frame
    cell_m: float
    soil_water: np.ndarray | None = None  # the growth model's on every frame's day

    def frames(self, start: int, delta: int, count: int) -> np.ndarray:
        """The `count` frames from `start`, `delta` apart."""
        return start + delta * np.arange(count)

    def inputs(self, start: int, alpha: int, delta: int, count: int) -> Inputs:
        """The alpha input maps from frame `start` and the calendar of `count` frames."""
        frames = self.frames(start, delta, count)
        water = None if self.soil_water is None else self.soil_water[frames]
        return Inputs(self.maps(frames[:alpha]), self.days_of_year[frames], self.cell_m,
                      water, int(frames[alpha - 1]))

    def maps(self, frames: np.ndarray) -> np.ndarray:
        return np.asarray(self.heights_mm[frames], np.float64)


@dataclass(frozen=True)
class OriginForecast:
    """A forecast from the sequence at `start` beside the truth of its frames."""

    start: int
    truth_mm: np.ndarray             # (alpha, M, N)
    mean_mm: np.ndarray              # (alpha, M, N)
    std_mm: np.ndarray | None        # (alpha, M, N); None without spread


def origin_seed(seed: int, start: int) -> int:
    """The seed of the forecast from `start`, so a forecast does not depend on which others
    ran."""
    return seed * 1_000_003 + start


def origin_forecasts(forecaster: Forecaster, archive: Archive, starts: np.ndarray, alpha: int,
                     delta: int, samples: int, seed: int) -> Iterator[OriginForecast]:
    """`forecaster`'s forecast from every sequence start, beside its truth."""
    for start in starts:
        inputs = archive.inputs(int(start), alpha, delta, 2 * alpha)
        forecast: Forecast = forecaster.forecast(inputs, samples,
                                                 origin_seed(seed, int(start)))
        truth = archive.maps(archive.frames(int(start), delta, 2 * alpha)[alpha:])
        yield OriginForecast(int(start), truth, forecast.mean_mm, forecast.std_mm)
