"""Spread calibration on validation forecasts (a Gaussian predictive distribution is assumed).

Plain MC dropout under-estimates spread, and its errors are correlated within a forecast: most
of a forecast's error is one level over the whole field (the sward grows with weather that 15
frames of heights cannot show), the rest varies from pixel to pixel. One factor per lead fitted
to pixel coverage on validation years (`spread_scales`, kept for consumers that have no
field-level spread) then fails out of sample. `SpreadCalibration` models the two parts apart:

    std^2 = k_l^2 (a_l^2 pixel_std^2 + b_l^2 field_std^2 + c_l^2)

per lead l: the pixel part scales the model's own spread map to the within-forecast residuals
(error minus its field mean); the field part regresses the forecasts' squared field-mean errors
on the crop-model ensemble's variance (`field_std`: weather uncertainty, small right after a
mowing, large in spring) plus a constant; k_l then sets the central `level` interval's coverage
on the validation pixels, as a single factor would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import norm


def spread_scales(abs_z_samples: list[np.ndarray], level: float = 0.9) -> np.ndarray:
    """One factor per lead time from |error| / std samples, each array (n, leads)."""
    _check_level(level)
    z = np.concatenate(abs_z_samples, axis=0)
    if z.shape[0] == 0:
        raise ValueError("no validation forecasts to calibrate on")
    return np.quantile(z, level, axis=0) / norm.ppf(0.5 + level / 2)


def standardised_errors(mean: np.ndarray, std: np.ndarray, truth: np.ndarray,
                        max_pixels: int, rng: np.random.Generator) -> np.ndarray:
    """|truth - mean| / std for a random subset of pixels, as (pixels, leads): forecasts
    (B, leads, M, N); keeps calibration memory small whatever K and field size."""
    leads = mean.shape[1]
    z = np.abs(truth - mean) / np.maximum(std, 1e-6)
    flat = np.moveaxis(z, 1, -1).reshape(-1, leads)
    if flat.shape[0] > max_pixels:
        flat = flat[rng.choice(flat.shape[0], size=max_pixels, replace=False)]
    return flat


def _check_level(level: float) -> None:
    if not 0.0 < level < 1.0:
        raise ValueError(f"calibration level must be in (0, 1), got {level}")


@dataclass(frozen=True)
class SpreadCalibration:
    """Per-lead coefficients of the two-part spread (module docstring)."""

    pixel: np.ndarray        # a_l
    field: np.ndarray        # b_l
    field_floor_mm: np.ndarray   # c_l
    coverage: np.ndarray     # k_l

    def std(self, pixel_std: np.ndarray, field_std: np.ndarray) -> np.ndarray:
        """Calibrated std (leads, M, N) from a forecast's spread map (leads, M, N) and its
        field-level spread (leads,)."""
        field = (np.square(self.field * np.asarray(field_std, np.float64))
                 + np.square(self.field_floor_mm))[:, None, None]
        pixel = np.square(self.pixel[:, None, None] * np.asarray(pixel_std, np.float64))
        return self.coverage[:, None, None] * np.sqrt(pixel + field)

    def as_dict(self) -> dict[str, list[float]]:
        return {"pixel": self.pixel.tolist(), "field": self.field.tolist(),
                "field_floor_mm": self.field_floor_mm.tolist(),
                "coverage": self.coverage.tolist()}


class CalibrationFit:
    """Collects validation forecasts one at a time, then `fit`s a `SpreadCalibration`."""

    def __init__(self, pixels_per_forecast: int, rng: np.random.Generator) -> None:
        self.pixels_per_forecast, self.rng = pixels_per_forecast, rng
        self.forecasts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    def add(self, error: np.ndarray, pixel_std: np.ndarray, field_std: np.ndarray) -> None:
        """One forecast's error (leads, M, N), spread map and field-level spread (leads,); its
        field-mean error from every pixel, the rest from `pixels_per_forecast` of them."""
        error = np.asarray(error, np.float64)
        level = error.mean(axis=(1, 2))
        residual = (error - level[:, None, None]).reshape(len(error), -1)
        pixel_std = np.broadcast_to(np.asarray(pixel_std, np.float64),
                                    error.shape).reshape(len(error), -1)
        if residual.shape[1] > self.pixels_per_forecast:
            chosen = self.rng.choice(residual.shape[1], self.pixels_per_forecast, replace=False)
            residual, pixel_std = residual[:, chosen], pixel_std[:, chosen]
        self.forecasts.append((level, residual, pixel_std, np.asarray(field_std, np.float64)))

    def fit(self, level: float) -> SpreadCalibration:
        _check_level(level)
        if not self.forecasts:
            raise ValueError("no validation forecasts to calibrate on")
        levels = np.stack([f[0] for f in self.forecasts])              # (F, leads)
        field_var = np.square(np.stack([f[3] for f in self.forecasts]))
        residual_ratio = np.concatenate(
            [np.square(f[1] / np.maximum(f[2], 1e-6)) for f in self.forecasts], axis=1)
        pixel = np.sqrt(residual_ratio.mean(axis=1))
        field, floor = _variance_regression(np.square(levels), field_var)
        partial = SpreadCalibration(pixel, field, floor, np.ones_like(pixel))
        z = []
        for lead_level, residual, pixel_std, field_std in self.forecasts:
            std = partial.std(pixel_std[:, :, None], field_std)[:, :, 0]
            z.append(np.abs(residual + lead_level[:, None]) / np.maximum(std, 1e-9))
        coverage = np.quantile(np.concatenate(z, axis=1), level, axis=1) / norm.ppf(
            0.5 + level / 2)
        return SpreadCalibration(pixel, field, floor, coverage)


def _variance_regression(squared_levels: np.ndarray,
                         field_var: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per lead, b^2 and c^2 >= 0 of squared level errors ~ b^2 field_var + c^2 (least squares;
    where the ensemble's variance carries no information, b = 0 and c^2 is their mean)."""
    field, floor = [], []
    for target, variance in zip(squared_levels.T, field_var.T, strict=True):
        design = np.stack([variance, np.ones_like(variance)], axis=1)
        (slope, intercept), *_ = np.linalg.lstsq(design, target, rcond=None)
        if slope < 0:
            slope, intercept = 0.0, target.mean()
        elif intercept < 0:
            slope, intercept = target @ variance / max(variance @ variance, 1e-12), 0.0
        field.append(np.sqrt(slope))
        floor.append(np.sqrt(intercept))
    return np.array(field), np.array(floor)
