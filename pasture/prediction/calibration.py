"""Spread calibration on validation forecasts (a Gaussian predictive distribution is assumed).

Plain MC dropout under-estimates spread, and its errors are correlated within a forecast: most
of a forecast's error is one level over the whole field (the sward grows with weather that 15
frames of heights cannot show), the rest varies from pixel to pixel. One factor per lead fitted
to pixel coverage on validation years (`spread_scales`, kept for consumers that have no
field-level spread) then fails out of sample. `SpreadCalibration` models the two parts apart:

    std^2 = k_l^2 (a_l^2 pixel_std^2 + e_l^2 pattern_l^2 + sum_c b_lc^2 x_lc^2 + c_l^2)

per lead l. The pixel part explains the within-forecast residuals (error minus its field mean)
by the model's own spread map and by the field's `pattern_spread`: how far each pixel's height
moves against the field mean over that lead in the training years (large where the sward's
patches wax and wane, small where it stays even). MC dropout alone gives a nearly flat map that
ranks pixels no better than chance, so the pattern is what lets a calibrated spread map say
*where* the errors will be (the planners still plan on `spread_scales` x the MC map). The
field part regresses the forecasts' squared field-mean errors on
the squares of the `field_covariates` x_c known at the origin (the crop-model ensemble's spread:
weather uncertainty, small right after a mowing, large in spring; how far the field and its
recent growth lie from the climatology: a dry year's errors are larger) plus a constant; k_l
then sets the central `level` interval's coverage on the validation pixels, as a single factor
would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls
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


def pattern_spread(heights: np.ndarray, starts: np.ndarray, last_input: int,
                   target_offsets: np.ndarray, chunk: int = 64) -> np.ndarray:
    """RMS over `starts` of each pixel's height change, less the field's mean change, from frame
    start + `last_input` to the frames start + `target_offsets` (leads,): (leads, M, N) in the
    heights' unit. `heights` (frames, M, N) may be a memory map; it is read `chunk` starts at a
    time."""
    starts = np.asarray(starts, np.int64)
    if len(starts) == 0:
        raise ValueError("no sequences to measure the field's pattern spread on")
    offsets = np.asarray(target_offsets, np.int64)
    total = np.zeros((len(offsets), *heights.shape[1:]))
    for first in range(0, len(starts), chunk):
        batch = starts[first:first + chunk]
        origin = np.asarray(heights[batch + last_input], np.float64)
        targets = np.asarray(heights[(batch[:, None] + offsets).reshape(-1)], np.float64)
        change = targets.reshape(len(batch), len(offsets), *origin.shape[1:]) - origin[:, None]
        change -= change.mean(axis=(2, 3), keepdims=True)
        total += np.square(change).sum(axis=0)
    return np.sqrt(total / len(starts))


#: The field-level spreads the level part regresses on (`field_covariates`' columns).
FIELD_COVARIATES = ("ensemble_std", "anomaly", "trend_anomaly")


def field_covariates(input_means_mm: np.ndarray, input_days: np.ndarray,
                     climatology_mm: np.ndarray, ensemble_std: np.ndarray) -> np.ndarray:
    """What a forecast's origin says about how far its field level may go wrong, (leads, C) in
    mm: the crop ensemble's spread per lead, and, the same at every lead, how far the field mean
    on the origin day lies from the day-of-year climatology and how far its change over the
    input frames does from the climatology's change. A dry year shows in the last two before
    it shows in the errors. `input_means_mm` and `input_days` (calendar days 1..365) are the
    input frames' field means and days; `climatology_mm` the table by calendar day."""
    means = np.asarray(input_means_mm, np.float64)
    normal = np.asarray(climatology_mm, np.float64)[np.asarray(input_days) - 1]
    anomaly = means[-1] - normal[-1]
    trend = (means[-1] - means[0]) - (normal[-1] - normal[0])
    spread = np.asarray(ensemble_std, np.float64)
    return np.column_stack([spread, np.full(len(spread), abs(anomaly)),
                            np.full(len(spread), abs(trend))])


def _check_level(level: float) -> None:
    if not 0.0 < level < 1.0:
        raise ValueError(f"calibration level must be in (0, 1), got {level}")


@dataclass(frozen=True)
class SpreadCalibration:
    """Per-lead coefficients of the two-part spread (module docstring)."""

    pixel: np.ndarray        # a_l
    pattern: np.ndarray      # e_l
    field: np.ndarray        # b_l: (leads, C), one per field covariate
    field_floor_mm: np.ndarray   # c_l
    coverage: np.ndarray     # k_l
    pattern_mm: np.ndarray   # pattern_l (leads, M, N), the field's `pattern_spread`

    def std(self, pixel_std: np.ndarray | None, field_std: np.ndarray) -> np.ndarray:
        """Calibrated std (leads, M, N) from a forecast's spread map (leads, M, N; None for a
        forecaster without one) and its field-level spread (leads,) or field covariates
        (leads, C), as fitted."""
        shape = self.pattern_mm.shape
        return self.sampled_std(_spread_map(pixel_std, shape).reshape(shape[0], -1),
                                self.pattern_mm.reshape(shape[0], -1),
                                field_std).reshape(shape)

    def sampled_std(self, pixel_std: np.ndarray, pattern_mm: np.ndarray,
                    field_std: np.ndarray) -> np.ndarray:
        """`std` on sampled pixels: spread and pattern (leads, P), field spread (leads,) or
        field covariates (leads, C)."""
        field = np.square(self.field * _as_covariates(field_std)).sum(axis=1) + np.square(
            self.field_floor_mm)
        return self.coverage[:, None] * np.sqrt(
            np.square(self.pixel[:, None] * pixel_std)
            + np.square(self.pattern[:, None] * pattern_mm) + field[:, None])

    def as_dict(self) -> dict[str, list[float]]:
        return {"pixel": self.pixel.tolist(), "pattern": self.pattern.tolist(),
                "field": self.field.tolist(), "field_floor_mm": self.field_floor_mm.tolist(),
                "coverage": self.coverage.tolist()}


class CalibrationFit:
    """Collects validation forecasts one at a time, then `fit`s a `SpreadCalibration`."""

    def __init__(self, pixels_per_forecast: int, pattern_mm: np.ndarray,
                 rng: np.random.Generator) -> None:
        """`pattern_mm` (leads, M, N): the field's `pattern_spread` at this stride."""
        self.pixels_per_forecast, self.rng = pixels_per_forecast, rng
        self.pattern_mm = np.asarray(pattern_mm, np.float64)
        self.forecasts: list[tuple[np.ndarray, ...]] = []

    def add(self, error: np.ndarray, pixel_std: np.ndarray | None,
            field_std: np.ndarray) -> None:
        """One forecast's error (leads, M, N), spread map (None: the forecaster has none) and
        field-level spread (leads,) or covariates (leads, C, e.g. `field_covariates`); its
        field-mean error from every pixel, the rest from `pixels_per_forecast` of them."""
        error = np.asarray(error, np.float64)
        if error.shape != self.pattern_mm.shape:
            raise ValueError(f"a forecast of shape {error.shape} against a pattern spread of "
                             f"{self.pattern_mm.shape}")
        level = error.mean(axis=(1, 2))
        leads = len(error)
        residual = (error - level[:, None, None]).reshape(leads, -1)
        pixel_std = _spread_map(pixel_std, error.shape).reshape(leads, -1)
        pattern = self.pattern_mm.reshape(leads, -1)
        if residual.shape[1] > self.pixels_per_forecast:
            chosen = self.rng.choice(residual.shape[1], self.pixels_per_forecast, replace=False)
            residual, pixel_std, pattern = (residual[:, chosen], pixel_std[:, chosen],
                                            pattern[:, chosen])
        self.forecasts.append((level, residual, pixel_std, pattern, _as_covariates(field_std)))

    def fit(self, level: float) -> SpreadCalibration:
        _check_level(level)
        if not self.forecasts:
            raise ValueError("no validation forecasts to calibrate on")
        levels = np.stack([f[0] for f in self.forecasts])              # (F, leads)
        covariates = np.stack([f[4] for f in self.forecasts])             # (F, leads, C)
        residual, pixel_std, pattern = (np.concatenate([f[k] for f in self.forecasts], axis=1)
                                        for k in (1, 2, 3))
        pixel, pattern_scale = _pixel_regression(residual, pixel_std, pattern)
        field, floor = _variance_regression(np.square(levels), covariates)
        partial = SpreadCalibration(pixel, pattern_scale, field, floor, np.ones_like(pixel),
                                    self.pattern_mm)
        z = []
        for lead_level, lead_residual, lead_pixel_std, lead_pattern, field_std in self.forecasts:
            std = partial.sampled_std(lead_pixel_std, lead_pattern, field_std)
            z.append(np.abs(lead_residual + lead_level[:, None]) / np.maximum(std, 1e-9))
        coverage = np.quantile(np.concatenate(z, axis=1), level, axis=1) / norm.ppf(
            0.5 + level / 2)
        return SpreadCalibration(pixel, pattern_scale, field, floor, coverage, self.pattern_mm)


def _spread_map(pixel_std: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray:
    """A forecaster's spread map broadcast to `shape`; zeros for one that has none."""
    if pixel_std is None:
        return np.zeros(shape)
    return np.broadcast_to(np.asarray(pixel_std, np.float64), shape)


def _as_covariates(field_std: np.ndarray) -> np.ndarray:
    """A field-level spread (leads,) as one covariate (leads, 1); covariates (leads, C) as
    they are."""
    values = np.asarray(field_std, np.float64)
    return values[:, None] if values.ndim == 1 else values


def _pixel_regression(residual: np.ndarray, pixel_std: np.ndarray,
                      pattern: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per lead, a and e >= 0 of squared residuals ~ a^2 pixel_std^2 + e^2 pattern^2
    (non-negative least squares over the sampled pixels (leads, P))."""
    pixel, pattern_scale = [], []
    for target, spread, shape in zip(residual, pixel_std, pattern, strict=True):
        design = np.stack([np.square(spread), np.square(shape)], axis=1)
        weights, _ = nnls(design, np.square(target))
        pixel.append(np.sqrt(weights[0]))
        pattern_scale.append(np.sqrt(weights[1]))
    return np.array(pixel), np.array(pattern_scale)


def _variance_regression(squared_levels: np.ndarray,
                         covariates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per lead, b_c^2 >= 0 and c^2 >= 0 of squared level errors (F, leads) ~ sum_c b_c^2 x_c^2
    + c^2 over the field covariates x (F, leads, C) (non-negative least squares; a covariate
    that carries no information gets b_c = 0, and without any c^2 is their mean)."""
    field, floor = [], []
    for lead, target in enumerate(squared_levels.T):
        design = np.column_stack([np.square(covariates[:, lead]), np.ones(len(target))])
        weights, _ = nnls(design, target)
        field.append(np.sqrt(weights[:-1]))
        floor.append(np.sqrt(weights[-1]))
    return np.array(field), np.array(floor)
