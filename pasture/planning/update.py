"""What a plan's measurements do to a forecast: simulated measurements from the true field,
and the forecast corrected by simple kriging of the residuals (measured - predicted).

The residual field is taken as zero-mean Gaussian with covariance
s_t(p) s_t'(q) exp(-|p - q|^2 / (2 L^2)) exp(-|t - t'| / tau), s the forecast's standard
deviation (so a measurement corrects most where the forecast was least sure), plus the robot's
noise variance on each measurement. The corrected mean is the forecast plus the kriged
residual, clipped at 0 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.linalg import cho_factor, cho_solve

from pasture.planning.problem import Plan, Robots


@dataclass(frozen=True)
class Measurements:
    day: np.ndarray
    row: np.ndarray
    col: np.ndarray
    value_mm: np.ndarray
    noise_mm: np.ndarray

    def __len__(self) -> int:
        return len(self.day)


def footprint_values(plan: Plan, field_mm: np.ndarray, footprint_cells: int) -> np.ndarray:
    """What each pick reads of the maps `field_mm` (T, M, N): their mean over a
    (2 f + 1)^2 footprint around the pick's cell on its day."""
    field = np.asarray(field_mm, np.float64)
    if footprint_cells > 0:
        field = ndimage.uniform_filter(field, size=(1, 2 * footprint_cells + 1,
                                                    2 * footprint_cells + 1), mode="nearest")
    return field[plan.day, plan.row, plan.col]


def simulate_measurements(plan: Plan, truth_mm: np.ndarray, robots: Robots,
                          footprint_cells: int, rng: np.random.Generator) -> Measurements:
    """Each pick reads the true field over its footprint (`footprint_values`), plus Gaussian
    noise of its robot's level."""
    noise = np.asarray(robots.noise_mm, np.float64)[plan.robot]
    value = (footprint_values(plan, truth_mm, footprint_cells)
             + rng.normal(0.0, 1.0, len(plan)) * noise)
    return Measurements(plan.day, plan.row, plan.col, value, noise)


def krige_update(mean_mm: np.ndarray, std_mm: np.ndarray, measurements: Measurements,
                 length_m: float, tau_days: float, cell_m: float,
                 level_share: float = 0.0) -> np.ndarray:
    """The forecast mean (T, M, N) corrected by the measurements (see the module docstring).
    `level_share` of the residual's variance is one level over the whole field (its spatial
    correlation level_share + (1 - level_share) exp(-d^2 / 2 L^2)): a forecast that is off
    everywhere by the same amount is corrected everywhere, not only near the picks."""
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
