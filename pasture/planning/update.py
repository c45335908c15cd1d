"""Measurements of a plan, simulated from the true field: each pick reads its footprint, plus
its robot's noise (`pasture.forecasting.assimilation` says what they do to a forecast)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from pasture.forecasting.assimilation import Measurements
from pasture.planning.problem import Plan, Robots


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
