"""The closed-loop season: a simulated drone team monitors a known field day by day, and
deployment schedules (`get_schedule`) are compared on what the farmer would have known.

Every schedule starts from the same surveyed days before the season (the forecaster's alpha
inputs) and then, each day: the forecaster's prior for the day comes from that schedule's own
nowcast so far; if the schedule flies, its picks are measured (`Measure`: the true field with
robot noise, or a simulated LiDAR flight) and krige the day's map (`assimilation.krige_update`);
the day's nowcast and the forecast 7 days on are scored against the true field. The forecasts
of all schedules run as one batch per day.

The spread a day's prior carries grows with the age of the information (`aged_spread`): the
forecaster's lead profile read from the last measured day, not from yesterday's nowcast.

Schedules: `adaptive` flies a periodic backbone paced to its budget and the flights its
triggers call (`registry.TRIGGERS`: the day after a surprising flight, the day after a
recorded cut, the day the crop ensemble's forecast growth since the last flight passes a
bound), each day's picks from a deployment policy on the day's spread map; `heuristic`
flies the paper's heuristic at the same total budget (days evenly over the season, lattice
cells); `every_<n>_days` flies the lattice every n days, played in each of its n phases (which
day of the first n it starts on) and scored as their mean, since a fixed schedule's start day
is arbitrary. A `Variant` plays a schedule under another name: adaptive with other triggers,
or the hindsight oracle's given days (`hindsight`).

The spread the decisions read (the innovation's bound, the policy's map) is calibrated on
validation seasons (`spread_factor`: the innovations as large as it says); the kriging keeps
the forecaster's own, larger spread (it weighs the measurements more, as ensemble assimilation
inflates its prior covariance).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from pasture.monitoring.nowcast import (
    BatchForecaster,
    Nowcast,
    Stride,
    daily_forecast,
    forecast_ahead,
)
from pasture.planning.objectives import Objective
from pasture.planning.policies import evenly_spaced_days, lattice
from pasture.planning.deployment import plan_deployment
from pasture.registry import get_schedule
from pasture.planning.problem import Budget, Plan, Robots
from pasture.forecasting.assimilation import Kriging, Measurements, krige_update
from pasture.forecasting.crop_ensemble import FrameEnsemble

Measure = Callable[[str, int, Plan], Measurements]
"""(schedule, season day index, the day's picks with day 0) -> their measurements."""


@dataclass(frozen=True)
class GrowthOutlook:
    """The crop ensemble's forecast change of the field-mean height from each day of the
    season to the days after it, what the growth trigger reads: row b + 1 from season day b
    (row 0: from the survey's last day), column k to k + 1 days later."""

    change_mm: np.ndarray          # (season days + 1, the ensemble's leads)

    @classmethod
    def of(cls, ensemble: FrameEnsemble, first: int, days: int) -> GrowthOutlook:
        """The outlook of a season of `days` days from frame `first` of the ensemble's frames
        (the survey's last day is frame first - 1)."""
        rows = slice(first - 1, first + days)
        return cls(ensemble.mean_mm[rows] - ensemble.origin_mm[rows, None])

    def since(self, last_flown: int, day: int) -> float:
        """The change the ensemble forecast, on the last flight's day, to `day` (beyond its
        leads: infinite, so a trigger on it calls)."""
        lead = day - last_flown
        if lead > self.change_mm.shape[1]:
            return np.inf
        return float(self.change_mm[last_flown + 1, lead - 1])


@dataclass(frozen=True)
class SeasonSetup:
    days: int                     # season length
    per_day: int                  # picks on a deployment day
    total_days: int               # deployment days of the budgeted schedules
    robots: Robots
    cell_m: float
    kriging: Kriging              # of the measurements into the day's map (plan.update)
    policy: str                   # adaptive's deployment policy
    objectives: Mapping[str, Objective]   # by name: the policy plans with its own
    forecast_lead: int = 7
    spread_factor: float = 1.0    # the aged spread's calibration for decisions (the kriging
                                  # keeps the forecaster's: `spread_factor`)
    triggers: frozenset[str] = frozenset()   # adaptive's extra flights (`registry.TRIGGERS`)
    management_days: frozenset[int] = frozenset()   # season days of a cut or a grazing
    growth: GrowthOutlook | None = None   # the crop ensemble's outlook (the growth trigger)
    growth_trigger_mm: float = np.inf     # the growth since the last flight that calls one

    @property
    def innovation_bound(self) -> float:
        """The 95% bound of a calibrated flight's squared innovation ratio: the mean of
        `per_day` squared normalised residuals, chi-square over its degrees of freedom."""
        return float(chi2.ppf(0.95, self.per_day) / self.per_day)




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
    given_days: frozenset[int] = frozenset()    # GivenDays: the days it flies
    triggers: frozenset[str] | None = None      # Adaptive: its triggers (None: the setup's)

    def observed(self, ratio: float) -> None:
        self.surprise = ratio

    def picks_today(self, day: int, mean_mm: np.ndarray, std_mm: np.ndarray,
                    age: int) -> Plan:
        """The day's picks from the prior of this day and the days after it (`std_mm` by
        lead from yesterday; `age` days since the last measurement)."""
        raise NotImplementedError

    def lattice_picks(self) -> Plan:
        return lattice_plan(self.shape, self.setup.per_day)


def lattice_plan(shape: tuple[int, int], per_day: int) -> Plan:
    """A day's `per_day` picks on the field's lattice (day 0), what fixed schedules fly."""
    cells = lattice(*shape, per_day)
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


class GivenDays(Schedule):
    """Flies the lattice on the days it is given (the hindsight oracle's, `hindsight`): not
    a registered schedule, since no one knows them before the season."""

    def picks_today(self, day: int, mean_mm: np.ndarray, std_mm: np.ndarray,
                    age: int) -> Plan:
        return self.lattice_picks() if day in self.given_days else Plan.of([])


class Adaptive(Schedule):
    """A periodic backbone paced to the budget, with triggered flights: it flies when the
    information is as old as the season's days left over its flights left
    (`backbone_interval`), or when one of its triggers calls (`triggered`), the day's picks of a
    deployment policy on the day's calibrated spread map."""

    follow_up = False             # today's flight is a surprising flight's follow-up

    def picks_today(self, day: int, mean_mm: np.ndarray, std_mm: np.ndarray,
                    age: int) -> Plan:
        setup = self.setup
        due = age + 0.5 >= self.backbone_interval(day)
        triggered = self.triggered(day)
        if self.used >= setup.total_days or not (triggered or due):
            return Plan.of([])
        self.follow_up = triggered and not due and self.surprised(day)
        aged = aged_spread(std_mm, age) * setup.spread_factor
        return plan_deployment(mean_mm[:1], aged[:1], setup.robots, Budget(setup.per_day, 1),
                               setup.cell_m, setup.policy, setup.objectives, self.rng).plan

    @property
    def active_triggers(self) -> frozenset[str]:
        return self.setup.triggers if self.triggers is None else self.triggers

    def backbone_interval(self, day: int) -> float:
        """Days between backbone flights from `day` on: the season's days left over the flights
        left, less those the recorded cuts ahead will call (kept for them)."""
        setup = self.setup
        reserved = (sum(1 for cut in setup.management_days if day <= cut + 1 < setup.days)
                    if "management" in self.active_triggers else 0)
        flights = setup.total_days - self.used - reserved
        return (setup.days - day) / flights if flights > 0 else np.inf

    def triggered(self, day: int) -> bool:
        """Whether one of its triggers calls a flight today (`registry.TRIGGERS`)."""
        return (self.surprised(day) or self.grown(day)
                or ("management" in self.active_triggers
                    and day - 1 in self.setup.management_days))

    def grown(self, day: int) -> bool:
        """The crop ensemble forecast, on the last flight's day, that the field would have
        grown by `growth_trigger_mm` by today (a flush, or rain after a drought)."""
        if "growth" not in self.active_triggers:
            return False
        if self.setup.growth is None:
            raise ValueError("the growth trigger reads the crop ensemble's outlook: the "
                             "season's setup has none")
        return self.setup.growth.since(self.last_flown, day) >= self.setup.growth_trigger_mm

    def surprised(self, day: int) -> bool:
        """Yesterday's flight passed its innovation bound, and was no follow-up itself (one
        follow-up a surprise: a chain would spend the budget on one event)."""
        return ("innovation" in self.active_triggers and self.last_flown == day - 1
                and not self.follow_up and self.surprise**2 > self.setup.innovation_bound)


def innovation(measured: Measurements, prior_mm: np.ndarray, prior_std_mm: np.ndarray) -> float:
    """How far the prior missed the measurements, relative to what it expected: RMS residual
    over the RMS of the prior's spread and the measurement noise at the picks (1: as
    expected; above 1: the forecaster is off more than it says)."""
    residual, prior_var, noise_var = innovation_terms(measured, prior_mm, prior_std_mm)
    return float(np.sqrt(residual / max(prior_var + noise_var, 1e-12)))


def innovation_terms(measured: Measurements, prior_mm: np.ndarray,
                     prior_std_mm: np.ndarray) -> tuple[float, float, float]:
    """At the picks: the mean squared residual of the prior, the prior's mean variance and
    the measurements' mean noise variance (mm^2)."""
    residual = measured.value_mm - prior_mm[measured.row, measured.col]
    return (float(np.mean(residual**2)),
            float(np.mean(prior_std_mm[measured.row, measured.col] ** 2)),
            float(np.mean(measured.noise_mm**2)))


def spread_factor(traces: Iterable[SeasonTrace]) -> float:
    """The factor on the aged spread that makes the flights' innovations as large as it says
    on average (the mean squared innovation ratio 1): over every flight of `traces`, the
    residuals' variance less the noise's, over the prior's (at least 0.05)."""
    residual = prior = noise = 0.0
    for trace in traces:
        flown = np.isfinite(trace.residual_mm2)
        residual += float(trace.residual_mm2[flown].sum())
        prior += float(trace.prior_var_mm2[flown].sum())
        noise += float(trace.noise_var_mm2[flown].sum())
    if prior <= 0:
        raise ValueError("no flight to calibrate the spread on")
    return float(max(np.sqrt(max(residual - noise, 0.0) / prior), 0.05))


def aged_spread(std_mm: np.ndarray, age: int) -> np.ndarray:
    """The forecast's daily spread (leads 1 .. H from yesterday) re-read by the information's
    age: `age` days after the last measurement, day j of the horizon carries the spread of
    lead age + j (the last lead beyond the horizon). The network's own spread cannot know how
    old its inputs' information is: its inputs are maps, measured or forecast alike."""
    leads = np.minimum(age + np.arange(len(std_mm)), len(std_mm)) - 1
    return std_mm[leads]


@dataclass(frozen=True)
class Variant:
    """A schedule played under a name of its own: a registered kind with other triggers (an
    adaptive schedule measured without some), or `GivenDays` with its days (the oracle)."""

    kind: str | type[Schedule]
    given_days: frozenset[int] = frozenset()
    triggers: frozenset[str] | None = None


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
    residual_mm2: np.ndarray           # (phases, days) a flight's `innovation_terms` (NaN:
    prior_var_mm2: np.ndarray          # no flight), with the forecaster's aged spread
    noise_var_mm2: np.ndarray          # (before `SeasonSetup.spread_factor`)

    def phase(self, index: int) -> SeasonTrace:
        return SeasonTrace(*(np.asarray(getattr(self, name))[index:index + 1]
                             for name in self.__dataclass_fields__))

    def days(self, chosen: np.ndarray) -> SeasonTrace:
        """The trace of the days `chosen` (a mask or indices over the season's days)."""
        return SeasonTrace(*(np.asarray(getattr(self, name))[:, chosen]
                             for name in self.__dataclass_fields__))

    def innovation_ratios(self, spread_factor: float = 1.0) -> np.ndarray:
        """Every flight's innovation ratio (`innovation`) with the aged spread times
        `spread_factor`, over the phases."""
        flown = np.isfinite(self.residual_mm2)
        return np.sqrt(self.residual_mm2[flown] / (spread_factor**2 * self.prior_var_mm2[flown]
                                                   + self.noise_var_mm2[flown]))

    def best_phase(self) -> int:
        """The phase with the least nowcast error (in hindsight; ties: the first)."""
        return int(np.argmin(np.mean(self.nowcast_rmse_mm**2, axis=1)))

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
                measure: Measure, survey_std_mm: float, seed: int,
                extra: Mapping[str, Variant] | None = None,
                ) -> dict[str, SeasonTrace]:
    """Play `names` over the season of `setup.days` days from frame `first` of the daily true
    field `truth_mm` (frames, M, N; `calendar` their 365-day calendar days). The days before
    `first` that the forecaster takes as inputs are surveyed for every schedule; `calendar`
    runs a lead and a horizon past the season's end (the last forecasts' calendar days).
    `extra` adds schedules by name (`Variant`), each played in one phase."""
    lead = setup.forecast_lead
    span = stride.delta * (stride.alpha - 1) + 1
    if first < span or first + setup.days > len(truth_mm):
        raise ValueError(f"the season (frames {first}..{first + setup.days - 1}) and its "
                         f"{span} surveyed days must lie within the {len(truth_mm)} frames")
    if len(calendar) < first + setup.days + lead + stride.horizon_days:
        raise ValueError("the calendar must run a forecast horizon past the season's end")
    rows, cols = truth_mm.shape[1:]
    survey = np.asarray(truth_mm[first - span:first], np.float64)
    extra = dict(extra or {})
    given = {name: Variant(name) for name in names} | extra
    kinds = {name: get_schedule(v.kind) if isinstance(v.kind, str) else v.kind
             for name, v in given.items()}
    played = [(name, phase) for name in kinds
              for phase in ([0] if name in extra else variants(name))]
    states = {key: Nowcast(first - span, survey.copy(), np.full(survey.shape, survey_std_mm))
              for key in played}
    schedules = {(name, phase): kinds[name](name, setup, np.random.default_rng([seed, k]),
                                            (rows, cols), phase=phase,
                                            given_days=given[name].given_days,
                                            triggers=given[name].triggers)
                 for k, (name, phase) in enumerate(played)}
    nowcast_error = {key: np.zeros(setup.days) for key in played}
    forecast_error = {key: np.full(setup.days, np.nan) for key in played}
    flown = {key: np.zeros(setup.days, np.int64) for key in played}
    terms = {key: np.full((setup.days, 3), np.nan) for key in played}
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
                                          setup.kriging, setup.cell_m)[0]
                terms[key][day] = innovation_terms(measured, mean[0], today_std)
                schedule.observed(innovation(measured, mean[0],
                                             today_std * setup.spread_factor))
                schedule.used += 1
                schedule.last_flown = day
                flown[key][day] = len(picks)
            state.append(today_mean[None], today_std[None])
            state.keep_last(span)
            nowcast_error[key][day] = np.sqrt(np.mean((today_mean - truth) ** 2))
    series = (nowcast_error, forecast_error, flown,
              *({key: values[:, k] for key, values in terms.items()} for k in range(3)))
    return {name: SeasonTrace(*(np.stack([by_key[key] for key in played if key[0] == name])
                                for by_key in series))
            for name in kinds}
