"""The hindsight oracle: the flight days that minimise a season's nowcast error given the
truth, at a budget of days. What timing can buy is the gap between a fixed schedule and it.

The nowcast's error on a day depends on the whole history of flights, so no schedule can be
searched exactly. The oracle makes one assumption: a day's error depends only on the last
flight before it. `hindsight_errors` measures that error for every last flight day and every
day after it (up to `max_gap` days): a reference team flies the lattice every day, and from
each day's kriged nowcast a branch runs on without flights. `hindsight_days` then chooses the
days by dynamic programming over them. The chosen days are played like every other schedule
(`season.GivenDays`), so the oracle's reported error is what its days achieve, not what the
assumption promised (a branch starts from the every-day reference's better state, so the
table flatters every choice alike).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pasture.forecasting.assimilation import Kriging, krige_update
from pasture.monitoring.nowcast import BatchForecaster, Nowcast, Stride, daily_forecast
from pasture.planning.problem import Plan

MeanForecaster = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""A `BatchForecaster`'s mean alone (a deterministic pass: the branches need no spread)."""


def hindsight_errors(truth_mm: np.ndarray, calendar: np.ndarray, first: int, stride: Stride,
                     forecaster: BatchForecaster, mean_forecaster: MeanForecaster,
                     days: int, lattice: Plan, measure: Callable[[int, Plan], object],
                     kriging: Kriging, cell_m: float, survey_std_mm: float,
                     max_gap: int) -> np.ndarray:
    """`errors[b, d]`, the mean squared nowcast error on season day d when the last flight was
    on day b - 1 (b = 0: none since the survey before the season), for d - (b - 1) <= `max_gap`
    (NaN elsewhere). `kriging` takes each flight into the map; `measure(day,
    picks)` measures the lattice `lattice` (day 0) on a season day."""
    span = stride.delta * (stride.alpha - 1) + 1
    survey = np.asarray(truth_mm[first - span:first], np.float64)
    reference = Nowcast(first - span, survey.copy(), np.full(survey.shape, survey_std_mm))
    branches = {0: Nowcast(reference.first_day, survey.copy(), reference.std_mm.copy())}
    errors = np.full((days + 1, days), np.nan)
    for day in range(days):
        truth = np.asarray(truth_mm[first + day], np.float64)
        frame_days = calendar[stride.frame_days(first + day - 1)]
        alive = sorted(branches)
        branch_means = mean_forecaster(np.stack([branches[b].inputs(stride) for b in alive]),
                                       np.tile(frame_days, (len(alive), 1)))
        for k, b in enumerate(alive):
            state = branches[b]
            zeros = np.zeros_like(branch_means[k])
            today = daily_forecast(state.mean_mm[-1], zeros[0], branch_means[k], zeros,
                                   stride.delta)[0][0]
            state.append(today[None], zeros[:1])
            state.keep_last(span)
            errors[b, day] = np.mean((today - truth) ** 2)
            if day + 1 - (b - 1) > max_gap:          # its last day covered
                del branches[b]
        frames_mean, frames_std = forecaster(reference.inputs(stride)[None], frame_days[None])
        mean, std = daily_forecast(reference.mean_mm[-1], reference.std_mm[-1], frames_mean[0],
                                   frames_std[0], stride.delta)
        flown = krige_update(mean[:1], std[:1], measure(day, lattice), kriging, cell_m)[0]
        reference.append(flown[None], std[:1])
        reference.keep_last(span)
        errors[day + 1, day] = np.mean((flown - truth) ** 2)
        branches[day + 1] = Nowcast(reference.first_day, reference.mean_mm.copy(),
                                    reference.std_mm.copy())
    return errors


def hindsight_days(errors: np.ndarray, budget: int) -> list[int]:
    """The flight days (at most `budget`) that minimise the summed errors of `hindsight_errors`
    (`errors[b, d]`, b - 1 the last flight before or on day d; each row's values contiguous
    from its flight day, NaN elsewhere: not allowed). Dynamic programming over the last
    flight; ties keep the fewer flights, then the earlier days."""
    days = errors.shape[1]
    valid = np.isfinite(errors)
    cumulative = np.concatenate([np.zeros((len(errors), 1)),
                                 np.cumsum(np.where(valid, errors, 0.0), axis=1)], axis=1)

    def covered(b: np.ndarray, start: np.ndarray, stop: int) -> np.ndarray:
        """Branch b's errors summed over days start .. stop - 1 (inf where it has none)."""
        total = cumulative[b, stop] - cumulative[b, start]
        reaches = (start >= stop) | valid[b, max(stop - 1, 0)]
        return np.where(start >= stop, 0.0, np.where(reaches, total, np.inf))

    none = np.array([0])
    best = np.full((budget + 1, days), np.inf)     # best[k, f]: k flights, the last on f
    previous = np.full((budget + 1, days), -1)
    for f in range(days):
        if budget:
            best[1, f] = covered(none, none, f)[0] + errors[f + 1, f]
        if budget >= 2 and f:
            earlier = np.arange(f)
            options = best[1:budget, :f] + covered(earlier + 1, earlier + 1, f)[None]
            chosen = np.argmin(options, axis=1)           # the first of equal options
            best[2:, f] = options[np.arange(budget - 1), chosen] + errors[f + 1, f]
            previous[2:, f] = chosen
    ends = np.arange(days)
    totals = best[1:] + covered(ends + 1, ends + 1, days)[None]    # (flights, last day)
    lowest, chosen = covered(none, none, days)[0], (0, -1)
    for k, f in zip(*np.nonzero(np.isfinite(totals)), strict=True):
        if totals[k, f] < (lowest - 1e-12 * max(1.0, lowest) if np.isfinite(lowest)
                           else np.inf):
            lowest, chosen = totals[k, f], (int(k) + 1, int(f))
    if not np.isfinite(lowest):
        raise ValueError(f"no {budget} flights cover the season's {days} days within the "
                         "errors' gaps")
    flights, (k, f) = [], chosen
    while k > 0:
        flights.append(f)
        k, f = k - 1, int(previous[k, f])
    return flights[::-1]
