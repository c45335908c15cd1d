"""What every forecaster takes and gives.

`forecast(inputs, samples, seed)` predicts the alpha frames after the inputs (alpha = the
number of input maps): a mean (mm, at least 0) and, where the forecaster has one, a pixel
spread. A forecaster that can take measurements of its forecast frames also has
`assimilate(inputs, horizon, measurements, leads, seed)`: the horizon corrected by them and the
`leads` frames after it forecast from there.

The random stream is a seed, not a generator: a network draws its dropout masks from torch's
generator, a GP its training pixels from numpy's; an integer seeds either, so the same seed
gives the same forecast wherever it runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from pasture.forecasting.assimilation import Measurements


@dataclass(frozen=True)
class Inputs:
    """What a forecaster sees at a forecast origin (the last input frame)."""

    maps_mm: np.ndarray                 # (alpha, M, N), the last one on the origin
    days_of_year: np.ndarray            # calendar day of every frame: the inputs', then after
    cell_m: float
    soil_water: np.ndarray | None = None  # the growth model's on every frame's day (NaN: none)
    origin_frame: int | None = None     # the origin's frame in an archive (None: a live flight)

    @property
    def alpha(self) -> int:
        return len(self.maps_mm)

    def soil_water_on(self, frame: int) -> float:
        """The soil water on sequence frame `frame` (0 the first input; NaN: unknown)."""
        return float("nan") if self.soil_water is None else float(self.soil_water[frame])


@dataclass(frozen=True)
class Forecast:
    mean_mm: np.ndarray                 # (alpha, M, N)
    std_mm: np.ndarray | None           # (alpha, M, N); None: no pixel spread


@dataclass(frozen=True)
class Assimilated:
    """A forecast after measurements of its horizon."""

    horizon_mm: np.ndarray              # the corrected horizon (alpha, M, N)
    after_mm: np.ndarray                # the frames after the horizon (leads, M, N)


@runtime_checkable
class Forecaster(Protocol):
    def forecast(self, inputs: Inputs, samples: int, seed: int) -> Forecast:
        """The alpha frames after `inputs`; `samples` draws for a spread (0: deterministic)."""
        ...


@runtime_checkable
class AssimilatingForecaster(Forecaster, Protocol):
    def assimilate(self, inputs: Inputs, horizon: Forecast, measurements: Measurements,
                   leads: int, seed: int) -> Assimilated:
        """`horizon` (this forecaster's forecast from `inputs` with `seed`) corrected by
        `measurements` of its frames, and the `leads` frames after it; `inputs.days_of_year`
        covers the inputs, the horizon and the alpha frames after."""
        ...
