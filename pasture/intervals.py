"""Paired comparisons' intervals, shared by every sub-package that makes a claim of one method
against another (plan trials, seasons, growth forecasts on real experiments)."""

from __future__ import annotations

import numpy as np
from scipy.stats import t


def student_interval(differences: np.ndarray) -> tuple[float, list[float]]:
    """The mean of paired differences and its 95% Student t interval (unbounded for one)."""
    values = np.asarray(differences, np.float64)
    n, mean = len(values), float(np.mean(values))
    half = (float(t.ppf(0.975, n - 1) * values.std(ddof=1) / np.sqrt(n)) if n > 1
            else float("inf"))
    return mean, [mean - half, mean + half]


def units_for_half_width(differences: np.ndarray, half_width: float) -> int | None:
    """How many paired units (trials, seasons) a 95% Student t interval of `half_width` needs
    at the differences' spread (None: fewer than two differences to measure it by)."""
    values = np.asarray(differences, np.float64)
    if len(values) < 2:
        return None
    spread, n = float(values.std(ddof=1)), 2
    while t.ppf(0.975, n - 1) * spread / np.sqrt(n) > half_width:
        n += 1
    return n
