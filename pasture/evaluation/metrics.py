"""The paper's accuracy metrics (RMSE, MAE, MAPE, ASTD) plus proper uncertainty scores.

All are means over every pixel of every forecast at each lead time (the paper's sums over the
horizon divided by the number of forecasts, normalised per pixel and lead so figures compare
across field sizes and horizons). MAPE skips pixels whose true height is 0 (clipped bare
ground). `truth_mean` and `prediction_mean` are the mean true and predicted heights (the paper's
"Truth" and "Prediction" columns; their difference is its "Error"). ASTD is the root mean
predicted variance; spread/skill is ASTD / RMSE (1 when the
spread matches the error). CRPS is the closed form for a Gaussian predictive distribution.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import norm

INTERVALS = (0.5, 0.9)


def gaussian_crps(error: np.ndarray, std: np.ndarray) -> np.ndarray:
    """CRPS of N(mean, std^2) at the truth, with error = truth - mean."""
    std = np.maximum(std, 1e-9)
    z = error / std
    return std * (z * (2 * norm.cdf(z) - 1) + 2 * norm.pdf(z) - 1 / np.sqrt(np.pi))


def central_interval_hit(error: np.ndarray, std: np.ndarray, level: float) -> np.ndarray:
    """Whether the truth lies in the central `level` interval of N(mean, std^2)."""
    return np.abs(error) <= norm.ppf(0.5 + level / 2) * std


class MetricAccumulator:
    """Sums per lead time over forecasts (B, leads, M, N), so a whole test year streams through
    without holding every forecast."""

    def __init__(self, leads: int, with_uncertainty: bool) -> None:
        self.with_uncertainty = with_uncertainty
        names = ["squared", "absolute", "percentage", "count", "percentage_count", "truth",
                 "prediction"]
        if with_uncertainty:
            names += ["variance", "crps"] + [f"hit_{int(level * 100)}" for level in INTERVALS]
        self.sums = {name: np.zeros(leads) for name in names}

    def update(self, mean: np.ndarray, truth: np.ndarray, std: np.ndarray | None = None) -> None:
        if self.with_uncertainty and std is None:
            raise ValueError("this accumulator scores uncertainty: pass std")
        axes = (0, 2, 3)
        error = np.asarray(truth, np.float64) - np.asarray(mean, np.float64)
        positive = truth > 0
        self.sums["squared"] += np.square(error).sum(axis=axes)
        self.sums["absolute"] += np.abs(error).sum(axis=axes)
        ratio = np.divide(np.abs(error), truth, out=np.zeros_like(error), where=positive)
        self.sums["percentage"] += 100.0 * ratio.sum(axis=axes)
        self.sums["percentage_count"] += positive.sum(axis=axes)
        self.sums["count"] += np.ones_like(error).sum(axis=axes)
        self.sums["truth"] += np.asarray(truth, np.float64).sum(axis=axes)
        self.sums["prediction"] += np.asarray(mean, np.float64).sum(axis=axes)
        if self.with_uncertainty:
            std = np.asarray(std, np.float64)
            self.sums["variance"] += np.square(std).sum(axis=axes)
            self.sums["crps"] += gaussian_crps(error, std).sum(axis=axes)
            for level in INTERVALS:
                hits = central_interval_hit(error, std, level)
                self.sums[f"hit_{int(level * 100)}"] += hits.sum(axis=axes)

    def _metrics(self, sums: dict[str, np.ndarray | float]) -> dict[str, np.ndarray | float]:
        count = sums["count"]
        rmse = np.sqrt(sums["squared"] / count)
        values: dict[str, np.ndarray | float] = {
            "rmse": rmse,
            "mae": sums["absolute"] / count,
            "mape": sums["percentage"] / np.maximum(sums["percentage_count"], 1),
            "truth_mean": sums["truth"] / count,
            "prediction_mean": sums["prediction"] / count,
        }
        if self.with_uncertainty:
            astd = np.sqrt(sums["variance"] / count)
            values |= {
                "astd": astd,
                "crps": sums["crps"] / count,
                **{f"coverage_{int(level * 100)}": sums[f"hit_{int(level * 100)}"] / count
                   for level in INTERVALS},
                "spread_skill": astd / np.maximum(rmse, 1e-12),
            }
        return values

    def summary(self) -> dict[str, object]:
        """Overall metrics plus `by_lead` lists, as in metrics/evaluate.json."""
        if self.sums["count"].sum() == 0:
            raise ValueError("no forecasts were scored")
        overall = self._metrics({name: value.sum() for name, value in self.sums.items()})
        by_lead = self._metrics(self.sums)
        result: dict[str, object] = {name: float(value) for name, value in overall.items()}
        result["by_lead"] = {name: [float(v) for v in value] for name, value in by_lead.items()}
        return result
