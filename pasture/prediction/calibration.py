"""Spread calibration: plain MC dropout under-estimates spread, so the predicted standard
deviation is rescaled per lead time on validation forecasts until the central interval at
`level` covers that share of the errors (a Gaussian predictive distribution is assumed)."""

from __future__ import annotations

import numpy as np
from scipy.stats import norm


def spread_scales(abs_z_samples: list[np.ndarray], level: float = 0.9) -> np.ndarray:
    """One factor per lead time from |error| / std samples, each array (n, leads)."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"calibration level must be in (0, 1), got {level}")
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
