"""The pasture's daily state: one nowcast map per day (mean and spread, mm), forecast forward
from the latest days and corrected where measurements arrive.

A forecaster sees alpha maps `delta` days apart ending on the last known day and predicts the
alpha frames after them; `daily_forecast` spreads those frames over every day of the horizon
(linear between frames, so any stride gives a daily state). Before the first flight there is
no history, so the first flight's map is taken to hold for the input days before it
(persistence); the model's day-of-year conditioning still shapes the forecast from it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # a network imports torch; params reads the schedules beside it
    import torch

    from pasture.forecasting.network import NetworkForecaster

BatchForecaster = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""(B, alpha, M, N) input maps in mm at the stride, (B, 2 alpha) calendar days of the inputs
and the predicted frames -> mean and calibrated std (B, alpha, M, N) in mm."""


@dataclass(frozen=True)
class Stride:
    alpha: int          # input frames = predicted frames
    delta: int          # days between frames

    @property
    def horizon_days(self) -> int:
        return self.alpha * self.delta

    def input_days(self, last: int) -> np.ndarray:
        """Day numbers of the alpha inputs ending on day `last`."""
        return last - self.delta * np.arange(self.alpha - 1, -1, -1)

    def frame_days(self, last: int) -> np.ndarray:
        """Day numbers of the inputs and the predicted frames of a forecast from `last`."""
        return last + self.delta * np.arange(-(self.alpha - 1), self.alpha + 1)


def network_forecaster(network: NetworkForecaster, samples: int, generator: torch.Generator,
                       soil_water_by_day: np.ndarray | None = None) -> BatchForecaster:
    """A `BatchForecaster` of a trained network: the deterministic forecast (dropout off) as
    the mean, the spread of MC dropout over the whole batch at once, calibrated as the
    network is, the masks drawn in turn from the season's one `generator`. The mean of a few
    MC passes would carry their masks' luck into every nowcast (two batches of the same
    season differed by up to 2 mm in a season's RMSE), and a field's place in the batch would
    decide its masks; the deterministic mean is the same in any batch, so schedules compared
    in one differ by their decisions. `soil_water_by_day` (365,), the growth model's soil
    water on each calendar day of the season's year, weights the crop prior's members from
    each origin (None: the same weights)."""
    mean_of = network_mean_forecaster(network, soil_water_by_day)

    def forecast(inputs_mm: np.ndarray, days_of_year: np.ndarray) -> tuple[np.ndarray,
                                                                         np.ndarray]:
        water = (None if soil_water_by_day is None
                 else soil_water_by_day[days_of_year[:, network.alpha - 1] - 1])
        _, std = network.forecast_batch(inputs_mm, days_of_year, water, samples, generator)
        if std is None:
            raise ValueError("a season's forecasts need a spread: MC dropout samples >= 2")
        return mean_of(inputs_mm, days_of_year), std

    return forecast


def network_mean_forecaster(network: NetworkForecaster,
                            soil_water_by_day: np.ndarray | None = None,
                            ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The network's deterministic forecast alone (dropout off: one pass, no spread), the
    crop prior's members weighed by `soil_water_by_day` as in `network_forecaster`."""

    def forecast(inputs_mm: np.ndarray, days_of_year: np.ndarray) -> np.ndarray:
        water = (None if soil_water_by_day is None
                 else soil_water_by_day[days_of_year[:, network.alpha - 1] - 1])
        return network.forecast_batch(inputs_mm, days_of_year, water, 0, None)[0]

    return forecast


def daily_forecast(last_mean: np.ndarray, last_std: np.ndarray, frames_mean: np.ndarray,
                   frames_std: np.ndarray, delta: int) -> tuple[np.ndarray, np.ndarray]:
    """The forecast frames (alpha, M, N) at days delta, 2 delta, ... after the last known day,
    as one map per day 1 .. alpha delta: linear between the last known map and the frames."""
    alpha = len(frames_mean)
    if delta == 1:
        return np.asarray(frames_mean, np.float64), np.asarray(frames_std, np.float64)
    known = np.arange(alpha + 1) * delta
    days = np.arange(1, alpha * delta + 1)
    upper = np.searchsorted(known, days)
    weight = ((days - known[upper - 1]) / delta)[:, None, None]
    mean = np.concatenate([np.asarray(last_mean, np.float64)[None], frames_mean])
    std = np.concatenate([np.asarray(last_std, np.float64)[None], frames_std])
    return ((1 - weight) * mean[upper - 1] + weight * mean[upper],
            (1 - weight) * std[upper - 1] + weight * std[upper])


@dataclass
class Nowcast:
    """Daily maps from `first_day` on (day numbers are the caller's, e.g. days since 1970)."""

    first_day: int
    mean_mm: np.ndarray          # (days, M, N)
    std_mm: np.ndarray

    @property
    def last_day(self) -> int:
        return self.first_day + len(self.mean_mm) - 1

    @classmethod
    def from_first_map(cls, day: int, mean_mm: np.ndarray, std_mm: np.ndarray,
                       stride: Stride) -> Nowcast:
        """The history a first flight gives: its map on `day` and on the input days before
        it (persistence, see the module docstring)."""
        days = stride.delta * (stride.alpha - 1) + 1
        mean = np.broadcast_to(np.asarray(mean_mm, np.float64), (days, *np.shape(mean_mm)))
        std = np.broadcast_to(np.asarray(std_mm, np.float64), mean.shape)
        return cls(day - days + 1, mean.copy(), std.copy())

    def inputs(self, stride: Stride) -> np.ndarray:
        """The alpha input maps of a forecast from the last day."""
        return self.mean_mm[stride.input_days(self.last_day) - self.first_day]

    def append(self, mean_mm: np.ndarray, std_mm: np.ndarray) -> None:
        self.mean_mm = np.concatenate([self.mean_mm, np.asarray(mean_mm, np.float64)])
        self.std_mm = np.concatenate([self.std_mm, np.asarray(std_mm, np.float64)])

    def keep_last(self, days: int) -> None:
        """Forget all but the last `days` days (what a forecast needs as inputs)."""
        if len(self.mean_mm) > days:
            self.first_day = self.last_day - days + 1
            self.mean_mm, self.std_mm = self.mean_mm[-days:], self.std_mm[-days:]


def forecast_ahead(nowcasts: list[Nowcast], days: int, stride: Stride,
                   forecaster: BatchForecaster, calendar: Callable[[np.ndarray], np.ndarray],
                   ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each nowcast's daily mean and std for the `days` days after its last day (the nowcasts
    share that day; one forecaster batch per horizon). Past one horizon the forecast continues
    from its own maps (its spread then understates the error)."""
    states = [Nowcast(n.first_day, n.mean_mm, n.std_mm) for n in nowcasts]
    means: list[list[np.ndarray]] = [[] for _ in states]
    stds: list[list[np.ndarray]] = [[] for _ in states]
    made = 0
    while made < days:
        frames_mean, frames_std = forecaster(
            np.stack([state.inputs(stride) for state in states]),
            np.tile(calendar(stride.frame_days(states[0].last_day)), (len(states), 1)))
        for k, state in enumerate(states):
            mean, std = daily_forecast(state.mean_mm[-1], state.std_mm[-1], frames_mean[k],
                                       frames_std[k], stride.delta)
            take = min(days - made, len(mean))
            means[k].append(mean[:take])
            stds[k].append(std[:take])
            if made + take < days:
                state.append(mean, std)
        made += take
    return [(np.concatenate(m), np.concatenate(s)) for m, s in zip(means, stds, strict=True)]


def assimilate_map(nowcast: Nowcast | None, day: int, observed_mm: np.ndarray, noise_mm: float,
                   stride: Stride, forecaster: BatchForecaster,
                   calendar: Callable[[np.ndarray], np.ndarray],
                   ) -> tuple[int, np.ndarray, np.ndarray, list[str]]:
    """What a whole-field map flown on `day` (not before the nowcast's last day) adds to the
    nowcast: the first day it writes, the daily mean and std from there, and each day's
    source. The first flight also holds for the input days before it; a second flight of the
    same day is fused into that day; a later one after the days between are forecast."""
    if nowcast is None:
        first = Nowcast.from_first_map(day, observed_mm, np.full_like(observed_mm, noise_mm),
                                       stride)
        return (first.first_day, first.mean_mm, first.std_mm,
                ["before the first flight"] * (len(first.mean_mm) - 1) + ["flight"])
    if day < nowcast.last_day:
        raise ValueError(f"day {day} is before the nowcast's last day {nowcast.last_day}")
    if day == nowcast.last_day:
        mean, std = fuse_map(nowcast.mean_mm[-1], nowcast.std_mm[-1], observed_mm, noise_mm)
        return day, mean[None], std[None], ["flight"]
    gap = day - nowcast.last_day
    [(mean, std)] = forecast_ahead([nowcast], gap, stride, forecaster, calendar)
    mean[-1], std[-1] = fuse_map(mean[-1], std[-1], observed_mm, noise_mm)
    return nowcast.last_day + 1, mean, std, ["forecast"] * (gap - 1) + ["flight"]


def fuse_map(prior_mean: np.ndarray, prior_std: np.ndarray, observed_mm: np.ndarray,
             noise_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """A whole-field map (a perceived flight, error `noise_mm`) combined with the day's prior
    cell by cell (the Gaussian posterior); cells the map lacks (NaN) keep the prior."""
    prior_var = np.asarray(prior_std, np.float64) ** 2
    gain = prior_var / (prior_var + noise_mm**2)
    observed = np.asarray(observed_mm, np.float64)
    seen = np.isfinite(observed)
    mean = np.where(seen, prior_mean + gain * (np.where(seen, observed, 0.0) - prior_mean),
                    prior_mean)
    std = np.where(seen, np.sqrt(prior_var * (1 - gain)), prior_std)
    return np.maximum(mean, 0.0), std


def horizon_budget(remaining_days: int, horizon_days: int, season_days_left: int) -> int:
    """Deployment days a plan over the next `horizon_days` may use: the season's remaining
    days at the pace that spends them by the season's end (at least one while any is left;
    the pace corrects itself as the days run out)."""
    if remaining_days <= 0 or horizon_days <= 0 or season_days_left <= 0:
        return 0
    paced = int(round(remaining_days * horizon_days / season_days_left))
    return max(1, min(remaining_days, horizon_days, paced))
