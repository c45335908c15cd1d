"""Baselines every model must beat, chosen by name (`get_baseline`); none is trained.

Each maps input frames (B, alpha, M, N) in mm, the days of year of all 2 alpha frames (B, 2 alpha)
and the training-years day-of-year climatology (366 values, mm) to forecasts (B, alpha, M, N).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


Baseline = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def persistence(inputs_mm: np.ndarray, days_of_year: np.ndarray,
                climatology_mm: np.ndarray) -> np.ndarray:
    """The last input frame, for every lead time."""
    alpha = inputs_mm.shape[1]
    return np.repeat(inputs_mm[:, -1:], alpha, axis=1)


def shifted_climatology(inputs_mm: np.ndarray, days_of_year: np.ndarray,
                        climatology_mm: np.ndarray) -> np.ndarray:
    """The last input frame moved by the climatological change from its day to each target day:
    seasonal growth and fixed-date mowing, anchored at the level seen last."""
    alpha = inputs_mm.shape[1]
    clim = np.asarray(climatology_mm)[days_of_year - 1]
    change = clim[:, alpha:] - clim[:, alpha - 1: alpha]
    return inputs_mm[:, -1:] + change[:, :, None, None]


def linear_trend(inputs_mm: np.ndarray, days_of_year: np.ndarray,
                 climatology_mm: np.ndarray) -> np.ndarray:
    """A least-squares line through each pixel's input frames, extrapolated (frames are evenly
    spaced, so frame number is time)."""
    alpha = inputs_mm.shape[1]
    t = np.arange(alpha, dtype=np.float64)
    centred = t - t.mean()
    level = inputs_mm.mean(axis=1)
    slope = np.tensordot(centred, inputs_mm - level[:, None], axes=(0, 1)) / np.sum(centred**2)
    leads = np.arange(alpha, 2 * alpha) - t.mean()
    return level[:, None] + slope[:, None] * leads[None, :, None, None]


