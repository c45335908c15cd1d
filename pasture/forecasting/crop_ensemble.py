"""The crop-model ensemble (`pasture.history.ensemble`) as a forecaster: the last input map
moved by the ensemble's mean change of the field from the origin (its spatial pattern kept, as
the climatology baseline does)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pasture.forecasting.interface import Forecast, Inputs


@dataclass(frozen=True)
class FrameEnsemble:
    """The ensemble run from every heightmap frame as origin: field-mean height mean and std
    (frames, lead days 1..L) and the growth model's own height on the origin day (frames,),
    from which the ensemble's change is measured."""

    mean_mm: np.ndarray
    std_mm: np.ndarray
    origin_mm: np.ndarray

    def change(self, origin: int, alpha: int, delta: int) -> tuple[np.ndarray, np.ndarray]:
        """Field-mean change from frame `origin` to each of the alpha frames after it (delta
        days apart), and the ensemble's spread there: (alpha,) each."""
        leads = delta * np.arange(1, alpha + 1) - 1
        if leads[-1] >= self.mean_mm.shape[1]:
            raise ValueError(f"the crop ensemble reaches {self.mean_mm.shape[1]} days, the "
                             f"forecast {leads[-1] + 1}")
        return (self.mean_mm[origin, leads] - self.origin_mm[origin],
                self.std_mm[origin, leads])


@dataclass(frozen=True)
class CropEnsembleForecaster:
    """Its spread is the whole field's, not a pixel's: it is `FrameEnsemble.change`'s second
    part, which calibration takes as a field covariate, so the forecast has no pixel spread."""

    ensemble: FrameEnsemble
    delta: int

    def forecast(self, inputs: Inputs, samples: int, seed: int) -> Forecast:
        if inputs.origin_frame is None:
            raise ValueError("the crop ensemble forecasts from archive frames only: the inputs "
                             "name no origin frame")
        change, _ = self.ensemble.change(inputs.origin_frame, inputs.alpha, self.delta)
        return Forecast(np.maximum(np.asarray(inputs.maps_mm, np.float64)[-1][None]
                                   + change[:, None, None], 0.0), None)
