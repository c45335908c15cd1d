"""The closed-loop season: a simulated drone team monitors a known field day by day, and
deployment schedules (`get_schedule`) are compared on what the farmer would have known.

Every schedule starts from the same surveyed days before the season (the forecaster's alpha
inputs) and then, each day: the forecaster's prior for the day comes from that schedule's own
nowcast so far; if the schedule flies, its picks are measured (`Measure`: the true field with
robot noise, or a simulated LiDAR flight) and krige the day's map (`update.krige_update`);
the day's nowcast and the forecast 7 days on are scored against the true field. The forecasts
of all schedules run as one batch per day.

The spread a day's prior carries grows with the age of the information (`aged_spread`): the
forecaster's lead profile read from the last measured day, not from yesterday's nowcast.

Schedules: `adaptive` decides each morning: over the forecast horizon, with the season's
remaining days at the pace that spends them (`nowcast.horizon_budget`), more of them while the
last flight found the forecaster off by more than its spread (`innovation`), the flight days that
minimise the summed field variance (`flight_days`); when today is one of them it flies the
day's picks of a deployment policy on the day's spread map; `heuristic` flies the paper's
heuristic at the same total budget (days evenly over the season, lattice cells);
`every_<n>_days` flies the lattice every n days, played in each of its n phases (which day of
the first n it starts on) and scored as their mean, since a fixed schedule's start day is
arbitrary.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from pasture.monitoring.nowcast import (
    BatchForecaster,
    Nowcast,
    Stride,
    daily_forecast,
    forecast_ahead,
    horizon_budget,
)
from pasture.planning.objectives import Objective
from pasture.planning.policies import evenly_spaced_days, lattice
from pasture.planning.deployment import plan_deployment
from pasture.registry import get_schedule
from pasture.planning.problem import Budget, Plan, Robots
from pasture.forecasting.assimilation import Measurements, krige_update

Measure = Callable[[str, int, Plan], Measurements]
"""(schedule, season day index, the day's picks with day 0) -> their measurements."""


@dataclass(frozen=True)
class SeasonSetup:
    days: int                     # season length
    per_day: int                  # picks on a deployment day
    total_days: int               # deployment days of the budgeted schedules
    robots: Robots
    cell_m: float
    length_m: float               # kriging of the measurements (plan.update)
    tau_days: float
    policy: str                   # adaptive's deployment policy
    objectives: Mapping[str, Objective]   # by name: the policy plans with its own
    level_share: float            # of the residual variance: one level over the field
    forecast_lead: int = 7


@dataclass
class Schedule:
    """One schedule's decisions; `picks_today` returns the day's picks (day 0) or none."""

    name: str
    setup: SeasonSetup
    rng: np.random.Generator
    shape: tuple[int, int]                      # the field's rows and columns
    used: int = 0                               # deployment days flown
    last_flown: int = -1                        # the survey counts as a flight the day before
    surprise: float = 1.0                       # the last flight's innovation ratio
    phase: int = 0                              # fixed intervals: days the first flight is
                                                # brought forward

    def observed(self, ratio: float) -> None:
        self.surprise = ratio

    def picks_today(self, day: int, mean_mm: np.ndarray, std_mm: np.ndarray,
                    age: int) -> Plan:
        """The day's picks from the prior of this day and the days after it (`std_mm` by
        lead from yesterday; `age` days since the last measurement)."""
        raise NotImplementedError

    def lattice_picks(self) -> Plan:
        rows, cols = self.shape
        cells = lattice(rows, cols, self.setup.per_day)
        return Plan.of([(0, int(r), int(c), k) for k, (r, c) in enumerate(cells)])


class EveryNDays(Schedule):
    interval: int = 7

    def picks_today(self, day: int, mean_mm: np.ndarray, std_mm: np.ndarray,
                    age: int) -> Plan:
        return (self.lattice_picks() if (day + 1 + self.phase) % self.interval == 0
                else Plan.of([]))


class Heuristic(Schedule):
    def picks_today(self, day: int, mean_mm: np.ndarray, std_mm: np.ndarray,
                    age: int) -> Plan:
        flown = evenly_spaced_days(self.setup.days, min(self.setup.total_days, self.setup.days))
        return self.lattice_picks() if day in set(flown.tolist()) else Plan.of([])


class Adaptive(Schedule):
    def picks_today(self, day: int, mean_mm: np.ndarray, std_mm: np.ndarray,
                    age: int) -> Plan:
        setup = self.setup
        horizon = min(len(mean_mm), setup.days - day)
        flights = horizon_budget(setup.total_days - self.used, horizon, setup.days - day,
                                 self.surprise**2)
        aged = aged_spread(std_mm, age)
        by_lead = np.mean(std_mm[:horizon] ** 2, axis=(1, 2))
        waiting = np.mean(aged[:horizon] ** 2, axis=(1, 2))
        if flights == 0 or 0 not in flight_days(waiting, by_lead, flights):
            return Plan.of([])
        return plan_deployment(mean_mm[:1], aged[:1], setup.robots, Budget(setup.per_day, 1),
                               setup.cell_m, setup.policy, setup.objectives, self.rng).plan


def flight_days(waiting: np.ndarray, by_lead: np.ndarray, flights: int) -> list[int]:
    """When to fly in a horizon: at most `flights` days minimising the summed field variance,
    where `waiting[j]` is day j's with no flight before it (by the information's present age)
    and a flight on day f makes day f + j's `by_lead[j - 1]` instead (0 on day f itself).
    Dynamic programming over the previous flight; ties keep the fewer flights."""
    days = len(waiting)
    profile = np.concatenate([[0.0], by_lead])              # by age since a flight

    def after(f: int, g: int) -> float:                     # flight on f, the next on g
        return float(profile[:g - f].sum())

    # best[(k, g)]: the least variance of the days before g with k flights, the k-th on g
    best: dict[tuple[int, int], tuple[float, list[int]]] = {}
    for g in range(days):
        best[(1, g)] = (float(waiting[:g].sum()), [g])
        for k in range(2, flights + 1):
            options = [(best[(k - 1, f)][0] + after(f, g), best[(k - 1, f)][1] + [g])
                       for f in range(g) if (k - 1, f) in best]
            if options:
                best[(k, g)] = min(options, key=lambda option: option[0])
    chosen, lowest = [], float(waiting.sum())               # no flight at all
    for (k, f), (value, days_flown) in sorted(best.items()):
        total = value + after(f, days)
        if total < lowest - 1e-12 * max(1.0, abs(lowest)):
            chosen, lowest = days_flown, total
    return chosen


def innovation(measured: Measurements, prior_mm: np.ndarray, prior_std_mm: np.ndarray) -> float:
    """How far the prior missed the measurements, relative to what it expected: RMS residual
    over the RMS of the prior's spread and the measurement noise at the picks (1: as
    expected; above 1: the forecaster is off more than it says)."""
    expected = prior_std_mm[measured.row, measured.col] ** 2 + measured.noise_mm**2
    residual = measured.value_mm - prior_mm[measured.row, measured.col]
    return float(np.sqrt(np.mean(residual**2) / max(np.mean(expected), 1e-12)))


def aged_spread(std_mm: np.ndarray, age: int) -> np.ndarray:
    """The forecast's daily spread (leads 1 .. H from yesterday) re-read by the information's
    age: `age` days after the last measurement, day j of the horizon carries the spread of
    lead age + j (the last lead beyond the horizon). The network's own spread cannot know how
    old its inputs' information is: its inputs are maps, measured or forecast alike."""
    leads = np.minimum(age + np.arange(len(std_mm)), len(std_mm)) - 1
    return std_mm[leads]


def _every(interval: int) -> type[Schedule]:
    return type(f"Every{interval}Days", (EveryNDays,), {"interval": interval})


Every7Days = _every(7)
Every14Days = _every(14)


def variants(name: str) -> list[int]:
    """The phases a schedule is played in: every phase of a fixed interval (its start day is
    arbitrary, and a season's few events make single phases differ a lot), else one."""
    interval = getattr(get_schedule(name), "interval", None)
    return list(range(interval)) if interval else [0]


def _lead_forecast(states: list[Nowcast], daily: list[tuple[np.ndarray, np.ndarray]],
                   lead: int, stride: Stride, forecaster: BatchForecaster,
                   calendar: np.ndarray) -> list[np.ndarray]:
    """Each state's forecast `lead` days on: from its daily forecast, continued from its own
    maps (`forecast_ahead`) where the horizon is shorter than the lead."""
    horizon = len(daily[0][0])
    if lead <= horizon:
        return [mean[lead - 1] for mean, _ in daily]
    extended = [Nowcast(state.first_day, np.concatenate([state.mean_mm, mean]),
                        np.concatenate([state.std_mm, std]))
                for state, (mean, std) in zip(states, daily, strict=True)]
    return [mean[-1] for mean, _ in forecast_ahead(extended, lead - horizon, stride,
                                                   forecaster, calendar.__getitem__)]


@dataclass(frozen=True)
class SeasonTrace:
    """A schedule's season, day by day (index 0: the season's first day), in each of its
    phases (`variants`; axis 0)."""

    nowcast_rmse_mm: np.ndarray        # (phases, days)
    forecast_rmse_mm: np.ndarray       # (phases, days) error of the forecast_lead-day forecast
                                       # made at the end of each day (NaN past the season)
    flown: np.ndarray                  # (phases, days) picks measured that day

    def summary(self) -> dict[str, object]:
        """The season's RMSEs and counts, each the mean over the phases."""
        nowcast = np.sqrt(np.mean(self.nowcast_rmse_mm**2, axis=1))
        forecast = np.sqrt(np.nanmean(self.forecast_rmse_mm**2, axis=1))
        days = (self.flown > 0).sum(axis=1)
        summary = {"nowcast_rmse_mm": float(nowcast.mean()),
                   "forecast7_rmse_mm": float(forecast.mean()),
                   "deployment_days": float(days.mean()),
                   "measurements": float(self.flown.sum(axis=1).mean())}
        if len(nowcast) > 1:
            summary |= {"phases": len(nowcast),
                        "nowcast_rmse_mm_by_phase": np.round(nowcast, 3).tolist()}
        else:
            summary |= {"deployment_days": int(days[0]),
                        "measurements": int(self.flown.sum())}
        return summary


def play_season(truth_mm: np.ndarray, calendar: np.ndarray, first: int, stride: Stride,
                forecaster: BatchForecaster, names: list[str], setup: SeasonSetup,
                measure: Measure, survey_std_mm: float, seed: int) -> dict[str, SeasonTrace]:
    """Play `names` over the season of `setup.days` days from frame `first` of the daily true
    field `truth_mm` (frames, M, N; `calendar` their 365-day calendar days). The days before
    `first` that the forecaster takes as inputs are surveyed for every schedule; `calendar`
    runs a lead and a horizon past the season's end (the last forecasts' calendar days)."""
    lead = setup.forecast_lead
    span = stride.delta * (stride.alpha - 1) + 1
    if first < span or first + setup.days > len(truth_mm):
        raise ValueError(f"the season (frames {first}..{first + setup.days - 1}) and its "
                         f"{span} surveyed days must lie within the {len(truth_mm)} frames")
    if len(calendar) < first + setup.days + lead + stride.horizon_days:
        raise ValueError("the calendar must run a forecast horizon past the season's end")
    rows, cols = truth_mm.shape[1:]
    survey = np.asarray(truth_mm[first - span:first], np.float64)
    played = [(name, phase) for name in names for phase in variants(name)]
    states = {key: Nowcast(first - span, survey.copy(), np.full(survey.shape, survey_std_mm))
              for key in played}
    schedules = {(name, phase): get_schedule(name)(name, setup,
                                                   np.random.default_rng([seed, k]),
                                                   (rows, cols), phase=phase)
                 for k, (name, phase) in enumerate(played)}
    nowcast_error = {key: np.zeros(setup.days) for key in played}
    forecast_error = {key: np.full(setup.days, np.nan) for key in played}
    flown = {key: np.zeros(setup.days, np.int64) for key in played}
    for day in range(setup.days):
        frame = first + day
        last = frame - 1
        inputs = np.stack([states[key].inputs(stride) for key in played])
        days = np.tile(calendar[stride.frame_days(last)], (len(played), 1))
        frames_mean, frames_std = forecaster(inputs, days)
        truth = np.asarray(truth_mm[frame], np.float64)
        daily = [daily_forecast(states[key].mean_mm[-1], states[key].std_mm[-1],
                                frames_mean[k], frames_std[k], stride.delta)
                 for k, key in enumerate(played)]
        scored = day > 0 and day - 1 + lead < setup.days     # made at the end of the day before
        if scored:
            ahead = _lead_forecast([states[key] for key in played], daily, lead, stride,
                                   forecaster, calendar)
            target = np.asarray(truth_mm[last + lead], np.float64)
        for k, key in enumerate(played):
            name, state = key[0], states[key]
            mean, std = daily[k]
            if scored:
                forecast_error[key][day - 1] = np.sqrt(np.mean((ahead[k] - target) ** 2))
            schedule = schedules[key]
            age = day - schedule.last_flown
            picks = schedule.picks_today(day, mean, std, age)
            today_mean, today_std = mean[0], aged_spread(std, age)[0]
            if len(picks):
                measured = measure(name, day, picks)
                today_mean = krige_update(today_mean[None], today_std[None], measured,
                                          setup.length_m, setup.tau_days, setup.cell_m,
                                          setup.level_share)[0]
                schedule.observed(innovation(measured, mean[0], today_std))
                schedule.used += 1
                schedule.last_flown = day
                flown[key][day] = len(picks)
            state.append(today_mean[None], today_std[None])
            state.keep_last(span)
            nowcast_error[key][day] = np.sqrt(np.mean((today_mean - truth) ** 2))
    return {name: SeasonTrace(*(np.stack([series[(name, phase)] for phase in variants(name)])
                                for series in (nowcast_error, forecast_error, flown)))
            for name in names}
