"""Measurements of a forecast's frames and the correction a network's forecast takes from them:
simple kriging of the residuals (measured - predicted).

The residual field is taken as zero-mean Gaussian with covariance
s_t(p) s_t'(q) exp(-|p - q|^2 / (2 L^2)) exp(-|t - t'| / tau), s the forecast's standard
deviation (so a measurement corrects most where the forecast was least sure), plus the robot's
noise variance on each measurement. The corrected mean is the forecast plus the kriged
residual, clipped at 0 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_factor, cho_solve


@dataclass(frozen=True)
class Measurements:
    """Point measurements of forecast frames (`day` 0 the horizon's first), each with its
    robot's noise."""

    day: np.ndarray
    row: np.ndarray
    col: np.ndarray
    value_mm: np.ndarray
    noise_mm: np.ndarray

    def __len__(self) -> int:
        return len(self.day)


@dataclass(frozen=True)
class Kriging:
    """How far a measurement's correction reaches (`krige_update`): `level_share` of the
    residual's variance is one level over the whole field (its spatial correlation
    level_share + (1 - level_share) exp(-d^2 / 2 L^2)), so a forecast that is off everywhere by
    the same amount is corrected everywhere, not only near the picks."""

    length_m: float
    tau_days: float
    level_share: float = 0.0


def krige_update(mean_mm: np.ndarray, std_mm: np.ndarray, measurements: Measurements,
                 kriging: Kriging, cell_m: float) -> np.ndarray:
    """The forecast mean (T, M, N) corrected by the measurements (see the module docstring)."""
    length_m, tau_days, level_share = kriging.length_m, kriging.tau_days, kriging.level_share
    mean = np.asarray(mean_mm, np.float64)
    if len(measurements) == 0:
        return mean.copy()
    std = np.asarray(std_mm, np.float64)
    days, rows, cols = mean.shape
    m = measurements
    s = std[m.day, m.row, m.col]
    residual = m.value_mm - mean[m.day, m.row, m.col]
    xy = np.column_stack([m.row, m.col]) * cell_m
    spatial = level_share + (1 - level_share) * np.exp(
        -np.sum((xy[:, None] - xy[None]) ** 2, axis=-1) / (2 * length_m**2))
    temporal = np.exp(-np.abs(m.day[:, None] - m.day[None]) / tau_days)
    covariance = s[:, None] * s[None] * spatial * temporal + np.diag(m.noise_mm**2)
    covariance[np.diag_indices_from(covariance)] += 1e-9 * max(1.0, float(np.max(s)) ** 2)
    weights = cho_solve(cho_factor(covariance), residual)
    grid = np.stack(np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij"),
                    -1).reshape(-1, 2) * cell_m
    to_cells = level_share + (1 - level_share) * np.exp(
        -(np.sum(grid**2, axis=1)[:, None] - 2 * grid @ xy.T + np.sum(xy**2, axis=1)[None])
        / (2 * length_m**2))
    per_day = (np.exp(-np.abs(np.arange(days)[None, :] - m.day[:, None]) / tau_days)
               * (s * weights)[:, None])                                 # (n, T)
    correction = (to_cells @ per_day).T.reshape(days, rows, cols) * std
    return np.maximum(mean + correction, 0.0)

