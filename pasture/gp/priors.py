"""Prior means of the GP forecaster, chosen by name (`pasture.registry.get_prior`), in a module
of their own: neither the kernels nor the torch-based regression are needed to compute them."""

from __future__ import annotations

import numpy as np



def climatology_prior(inputs_mm: np.ndarray, days_of_year: np.ndarray,
                      climatology_mm: np.ndarray) -> np.ndarray:
    """The day-of-year mean height of every frame, the same at every cell (frames, 1, 1)."""
    return np.asarray(climatology_mm, np.float64)[np.asarray(days_of_year) - 1][:, None, None]


def shifted_climatology_prior(inputs_mm: np.ndarray, days_of_year: np.ndarray,
                              climatology_mm: np.ndarray) -> np.ndarray:
    """The last input map plus the climatological change from its day (frames, M, N)."""
    alpha = len(inputs_mm)
    clim = np.asarray(climatology_mm, np.float64)[np.asarray(days_of_year) - 1]
    return np.asarray(inputs_mm[-1], np.float64)[None] + (clim - clim[alpha - 1])[:, None, None]
