"""The paper's accuracy metrics (RMSE, MAE, MAPE, ASTD) plus proper uncertainty scores.

All are means over every pixel of every forecast at each lead time (the paper's sums over the
horizon divided by the number of forecasts, normalised per pixel and lead so figures compare
across field sizes and horizons). MAPE skips pixels whose true height is 0 (clipped bare
ground). `truth_mean` and `prediction_mean` are the mean true and predicted heights (the paper's
"Truth" and "Prediction" columns; their difference is its "Error"). ASTD is the root mean
predicted variance; spread/skill is ASTD / RMSE (1 when the
spread matches the error). CRPS is the closed form for a Gaussian predictive distribution.

Beside the means, the accumulator keeps each forecast's totals (for bootstrap intervals and
paired tests over forecasts, `pasture.evaluation.bootstrap`) under a label (its test year), a
PIT histogram and the coverage of central intervals at every tenth (reliability), and
`spatial_skill`: the within-forecast rank correlation between per-pixel spread and absolute
error, averaged over forecasts and leads. The planner chooses *where* to measure from the spread
map, so this says whether the map's pattern means anything; a constant map scores 0.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr
from scipy.stats import norm

INTERVALS = (0.5, 0.9)
RELIABILITY_LEVELS = tuple(round(0.1 * step, 1) for step in range(1, 10))
#: |z| bound of each central interval, computed once (a scipy.stats call per forecast and level
#: cost a tenth of the scoring).
_INTERVAL_Z = {level: float(norm.ppf(0.5 + level / 2)) for level in INTERVALS}
_RELIABILITY_Z = np.array([norm.ppf(0.5 + level / 2) for level in RELIABILITY_LEVELS])
PIT_BINS = 10
#: Pixels per forecast and lead that the spatial rank correlation uses (an even subsample).
SPATIAL_PIXELS = 2048
#: Per-forecast totals kept for bootstrap and paired tests.
PER_FORECAST = ("squared", "count", "hit_90")


def gaussian_crps(error: np.ndarray, std: np.ndarray) -> np.ndarray:
    """CRPS of N(mean, std^2) at the truth, with error = truth - mean."""
    std = np.maximum(std, 1e-9)
    z = error / std
    density = np.exp(-0.5 * np.square(z)) / np.sqrt(2 * np.pi)
    return std * (z * (2 * ndtr(z) - 1) + 2 * density - 1 / np.sqrt(np.pi))


def rank_correlation(spread: np.ndarray, abs_error: np.ndarray) -> np.ndarray:
    """Spearman correlation of each row of two (rows, P) arrays (tied values take distinct
    ranks in a fixed order); 0 in a row where the spread is constant, so a map without a
    pattern scores 0."""
    spread, abs_error = np.atleast_2d(spread), np.atleast_2d(abs_error)
    flat = np.ptp(spread, axis=1) <= 1e-9 * np.maximum(np.abs(spread).max(axis=1), 1.0)
    centred = [_ranks(values) - (values.shape[1] - 1) / 2 for values in (spread, abs_error)]
    covariance = (centred[0] * centred[1]).sum(axis=1)
    scale = np.sqrt(np.square(centred[0]).sum(axis=1) * np.square(centred[1]).sum(axis=1))
    return np.where(flat, 0.0, covariance / np.maximum(scale, 1e-300))


def _ranks(values: np.ndarray) -> np.ndarray:
    """0-based ranks along axis 1: the inverse of the sort order (numpy's default sort, 2.4x
    faster than a stable one on these rows; ties, which only bare-ground zeros have, get
    distinct ranks in a fixed order)."""
    order = np.argsort(values, axis=1)
    ranks = np.empty_like(order)
    np.put_along_axis(ranks, order, np.arange(values.shape[1])[None], axis=1)
    return ranks.astype(np.float64)


def central_interval_hit(error: np.ndarray, std: np.ndarray, level: float) -> np.ndarray:
    """Whether the truth lies in the central `level` interval of N(mean, std^2)."""
    bound = _INTERVAL_Z[level] if level in _INTERVAL_Z else norm.ppf(0.5 + level / 2)
    return np.abs(error) <= bound * std


class MetricAccumulator:
    """Sums per lead time over forecasts (B, leads, M, N), so a whole test year streams through
    without holding every forecast."""

    def __init__(self, leads: int, with_uncertainty: bool) -> None:
        self.with_uncertainty = with_uncertainty
        names = ["squared", "absolute", "percentage", "count", "percentage_count", "truth",
                 "prediction"]
        if with_uncertainty:
            names += ["variance", "crps", "spatial", "spatial_count"] + [
                f"hit_{int(level * 100)}" for level in INTERVALS]
        self.sums = {name: np.zeros(leads) for name in names}
        self.pit = np.zeros(PIT_BINS)
        self.reliability_hits = np.zeros(len(RELIABILITY_LEVELS))
        self.labels: list[object] = []
        self.per_forecast: dict[str, list[float]] = {
            name: [] for name in PER_FORECAST if name in self.sums}

    def update(self, mean: np.ndarray, truth: np.ndarray, std: np.ndarray | None = None,
               labels: list[object] | None = None) -> None:
        """Score forecasts (B, leads, M, N); `labels` (one per forecast, e.g. its year) group
        the per-forecast totals."""
        if self.with_uncertainty and std is None:
            raise ValueError("this accumulator scores uncertainty: pass std")
        axes = (0, 2, 3)
        error = np.asarray(truth, np.float64) - np.asarray(mean, np.float64)
        positive = truth > 0
        self.labels += list(labels) if labels is not None else [None] * len(error)
        self.per_forecast["squared"] += np.square(error).sum(axis=(1, 2, 3)).tolist()
        self.per_forecast["count"] += [float(error[0].size)] * len(error)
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
                if level == 0.9:
                    self.per_forecast["hit_90"] += hits.sum(axis=(1, 2, 3)).tolist()
            z = error / np.maximum(std, 1e-9)
            self.pit += np.histogram(ndtr(z), bins=PIT_BINS, range=(0.0, 1.0))[0]
            abs_z = np.abs(z)
            self.reliability_hits += [int((abs_z <= bound).sum()) for bound in _RELIABILITY_Z]
            step = max(1, error[0, 0].size // SPATIAL_PIXELS)
            for forecast_std, forecast_error in zip(std, error, strict=True):
                self.sums["spatial"] += rank_correlation(
                    forecast_std.reshape(len(forecast_std), -1)[:, ::step],
                    np.abs(forecast_error.reshape(len(forecast_error), -1)[:, ::step]))
                self.sums["spatial_count"] += 1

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
                "spatial_skill": sums["spatial"] / np.maximum(sums["spatial_count"], 1),
            }
        return values

    def forecast_totals(self) -> dict[str, np.ndarray]:
        """Per-forecast totals (`PER_FORECAST`), in the order scored."""
        return {name: np.asarray(values) for name, values in self.per_forecast.items()}

    def by_label(self) -> dict[str, dict[str, float]]:
        """RMSE (and 90% coverage) per label, in label order."""
        labels = np.array([str(label) for label in self.labels])
        totals = self.forecast_totals()
        result: dict[str, dict[str, float]] = {}
        for label in sorted(set(labels)):
            chosen = labels == label
            count = totals["count"][chosen].sum()
            entry = {"rmse": float(np.sqrt(totals["squared"][chosen].sum() / count))}
            if "hit_90" in totals:
                entry["coverage_90"] = float(totals["hit_90"][chosen].sum() / count)
            result[label] = entry
        return result

    def calibration_curves(self) -> dict[str, list[float]]:
        """PIT histogram (shares per bin; flat when calibrated) and observed coverage of the
        central intervals at `RELIABILITY_LEVELS` (on the diagonal when calibrated)."""
        if not self.with_uncertainty:
            raise ValueError("this accumulator scores no uncertainty")
        count = self.sums["count"].sum()
        return {"pit": [float(v) for v in self.pit / max(self.pit.sum(), 1)],
                "reliability": [float(v) for v in self.reliability_hits / count]}

    def summary(self) -> dict[str, object]:
        """Overall metrics plus `by_lead` lists, as in metrics/evaluate.json."""
        if self.sums["count"].sum() == 0:
            raise ValueError("no forecasts were scored")
        overall = self._metrics({name: value.sum() for name, value in self.sums.items()})
        by_lead = self._metrics(self.sums)
        result: dict[str, object] = {name: float(value) for name, value in overall.items()}
        result["by_lead"] = {name: [float(v) for v in value] for name, value in by_lead.items()}
        if any(label is not None for label in self.labels):
            years = self.by_label()
            result["rmse_by_year"] = {label: entry["rmse"] for label, entry in years.items()}
            if self.with_uncertainty:
                result["coverage_90_by_year"] = {label: entry["coverage_90"]
                                                 for label, entry in years.items()}
        return result
