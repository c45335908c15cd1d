"""The monitoring domain: daily forecasts from strided frames, fusing a flight's map, the
season's pacing, when to fly (against brute force) and the closed-loop season on a known
field."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest

from pasture.monitoring.nowcast import (
    Nowcast,
    Stride,
    assimilate_map,
    daily_forecast,
    forecast_ahead,
    fuse_map,
    horizon_budget,
)
from pasture.monitoring.comparison import calibration_report, season_comparison, season_rows
from pasture.monitoring.hindsight import hindsight_days, hindsight_errors
from pasture.monitoring.season import (
    GivenDays,
    GrowthOutlook,
    SeasonSetup,
    SeasonTrace,
    Variant,
    innovation,
    lattice_plan,
    play_season,
    spread_factor,
    variants,
)
from pasture.registry import get_objective
from pasture.planning.problem import Plan, Robots
from pasture.forecasting.assimilation import Kriging, Measurements
from pasture.forecasting.crop_ensemble import FrameEnsemble
from pasture.planning.update import simulate_measurements


def test_strided_frames_become_daily_maps_linearly_between_frames():
    last = np.full((2, 2), 10.0)
    frames = np.stack([np.full((2, 2), 20.0), np.full((2, 2), 40.0)])
    mean, std = daily_forecast(last, last * 0, frames, frames / 10, delta=4)
    assert mean[:, 0, 0].tolist() == [12.5, 15.0, 17.5, 20.0, 25.0, 30.0, 35.0, 40.0]
    assert std[3, 0, 0] == 2.0 and std[7, 0, 0] == 4.0
    same, _ = daily_forecast(last, last, frames, frames, delta=1)
    np.testing.assert_array_equal(same, frames)


def test_forecasting_past_the_horizon_continues_from_its_own_maps():
    stride = Stride(alpha=2, delta=1)
    calls = []

    def plus_one(inputs, days):                     # each frame 1 mm above the last input
        calls.append(days.copy())
        last = inputs[:, -1:]
        return last + np.arange(1, 3)[None, :, None, None], np.ones_like(inputs)

    nowcast = Nowcast(100, np.zeros((2, 1, 1)), np.zeros((2, 1, 1)))
    other = Nowcast(100, np.full((2, 1, 1), 10.0), np.zeros((2, 1, 1)))
    [(mean, std), (other_mean, _)] = forecast_ahead([nowcast, other], 5, stride, plus_one,
                                                    lambda d: d % 365 + 1)
    assert mean[:, 0, 0].tolist() == [1, 2, 3, 4, 5] and len(calls) == 3   # one batch each
    assert other_mean[:, 0, 0].tolist() == [11, 12, 13, 14, 15]
    assert calls[0][0].tolist() == [101, 102, 103, 104]   # inputs' and frames' calendar days
    assert nowcast.last_day == 101                       # the nowcast itself is unchanged


def test_a_first_flight_holds_for_the_input_days_before_it():
    stride = Stride(alpha=3, delta=2)
    first = Nowcast.from_first_map(1000, np.full((2, 2), 50.0), np.full((2, 2), 5.0), stride)
    assert first.first_day == 996 and first.last_day == 1000
    assert first.inputs(stride).shape == (3, 2, 2) and (first.inputs(stride) == 50).all()


def test_a_flight_adds_its_days_to_the_nowcast():
    stride = Stride(alpha=2, delta=1)

    def level(inputs, days):                        # forecasts hold the last map, spread 10
        mean = np.repeat(inputs[:, -1:], 2, axis=1)
        return mean, np.full_like(mean, 10.0)

    calendar = lambda d: d % 365 + 1                # noqa: E731
    first_day, mean, std, sources = assimilate_map(None, 50, np.full((1, 1), 80.0), 10.0,
                                                   stride, level, calendar)
    assert (first_day, mean[:, 0, 0].tolist(), std[-1, 0, 0]) == (49, [80.0, 80.0], 10.0)
    assert sources == ["before the first flight", "flight"]
    nowcast = Nowcast(first_day, mean, std)
    first_day, mean, std, sources = assimilate_map(nowcast, 53, np.full((1, 1), 100.0), 10.0,
                                                   stride, level, calendar)
    assert first_day == 51 and sources == ["forecast", "forecast", "flight"]
    assert mean[:, 0, 0].tolist() == [80.0, 80.0, 90.0]         # equal spreads: halfway
    same_day = assimilate_map(Nowcast(49, mean, std), 51, np.full((1, 1), 60.0), 10.0, stride,
                              level, calendar)
    assert same_day[0] == 51 and same_day[3] == ["flight"]
    with pytest.raises(ValueError, match="before the nowcast's last day"):
        assimilate_map(Nowcast(49, mean, std), 50, np.full((1, 1), 60.0), 10.0, stride, level,
                       calendar)


def test_fusing_a_map_weighs_it_by_the_spreads_and_keeps_the_prior_where_it_has_no_cells():
    prior, prior_std = np.full((1, 2), 100.0), np.full((1, 2), 10.0)
    observed = np.array([[80.0, np.nan]])
    mean, std = fuse_map(prior, prior_std, observed, noise_mm=10.0)
    assert mean.tolist() == [[90.0, 100.0]]
    np.testing.assert_allclose(std, [[np.sqrt(50.0), 10.0]])


def test_the_budget_is_paced_to_last_the_season():
    assert horizon_budget(20, 15, 150) == 2
    assert horizon_budget(20, 15, 15) == 15          # the season's last horizon: spend it
    assert horizon_budget(1, 15, 150) == 1           # at least one while any is left
    assert horizon_budget(0, 15, 150) == 0


def test_innovation_is_one_when_the_prior_misses_by_its_spread():
    rng = np.random.default_rng(0)
    prior, std = np.zeros((50, 50)), np.full((50, 50), 3.0)
    rows, cols = rng.integers(0, 50, 2000), rng.integers(0, 50, 2000)
    values = rng.normal(0, 5.0, 2000)                  # spread 3, noise 4: sqrt(9 + 16)
    measured = Measurements(np.zeros(2000, int), rows, cols, values, np.full(2000, 4.0))
    assert innovation(measured, prior, std) == pytest.approx(1.0, abs=0.05)


def test_every_fixed_phase_is_played():
    assert variants("every_7_days") == list(range(7)) and variants("adaptive") == [0]


def toy_season(names: list[str], days: int = 42, seed: int = 0, frames_beyond: int = 3,
               oracle: bool = False, **settings):
    """A field that grows 2 mm a day with a cut to 60 mm on day 20 of the season, forecast by
    persistence whose spread grows with the lead; with `oracle`, the hindsight oracle's days
    (flights at most 7 days apart) are played too and its error table is returned."""
    rows = cols = 8
    span = 3
    level = 60 + 2.0 * np.arange(span + days + frames_beyond)
    level[span + 20:] -= level[span + 20] - 60
    truth = np.broadcast_to(level[:, None, None], (len(level), rows, cols)).copy()
    stride = Stride(alpha=3, delta=1)

    def persistence(inputs, calendar):
        mean = np.repeat(inputs[:, -1:], 3, axis=1)
        return mean, np.broadcast_to(np.array([4.0, 8.0, 12.0])[None, :, None, None],
                                     mean.shape).copy()

    per_day = 4
    setup = SeasonSetup(days, per_day, days // 7, Robots(np.full(per_day, 1.0),
                                                         np.ones(per_day)),
                        1.0, Kriging(3.0, 3.0, 0.9), "intermittent_submodular",
                        {"variance_reduction": get_objective("variance_reduction")(
                            footprint_m=2.0, tau_days=3.0, reference_mm=10.0,
                            emphasis_days=None)},
                        forecast_lead=5, **settings)
    rng = np.random.default_rng(seed)

    def measure(name: str, day: int, picks: Plan) -> Measurements:
        return simulate_measurements(picks, truth[span + day][None], setup.robots, 0, rng)

    calendar = np.arange(len(truth) + 10) % 365 + 1
    if not oracle:
        return play_season(truth, calendar, span, stride, persistence, names, setup, measure,
                           1.0, seed), setup
    errors = hindsight_errors(truth, calendar, span, stride, persistence,
                              lambda inputs, days: persistence(inputs, days)[0], days,
                              lattice_plan((rows, cols), per_day),
                              lambda day, picks: measure("oracle", day, picks),
                              setup.kriging, setup.cell_m, 1.0, max_gap=7)
    given = {"oracle": Variant(GivenDays, frozenset(hindsight_days(errors, setup.total_days)))}
    return play_season(truth, calendar, span, stride, persistence, names, setup, measure, 1.0,
                       seed, given), setup, errors


def test_the_closed_loop_season_flies_within_its_budget_and_measuring_pays():
    traces, setup = toy_season(["adaptive", "every_7_days", "every_14_days", "heuristic"])
    for name, trace in traces.items():
        summary = trace.summary()
        assert summary["deployment_days"] <= setup.total_days, name
        assert trace.nowcast_rmse_mm.shape[1] == setup.days
    every_7 = traces["every_7_days"]
    assert every_7.nowcast_rmse_mm.shape[0] == 7
    assert ((every_7.flown > 0).sum(axis=1) == 6).all()
    assert np.diff(np.flatnonzero(every_7.flown[0])).tolist() == [7] * 5
    assert traces["adaptive"].summary()["deployment_days"] == setup.total_days
    # persistence misses the growth: more flights, smaller errors
    assert (traces["every_7_days"].summary()["nowcast_rmse_mm"]
            < traces["every_14_days"].summary()["nowcast_rmse_mm"])
    assert np.isnan(every_7.forecast_rmse_mm[:, -5:]).all()       # past the season's end
    assert np.isfinite(every_7.forecast_rmse_mm[:, :-5]).all()


def test_a_season_that_does_not_fit_the_maps_is_refused():
    with pytest.raises(ValueError, match="surveyed days"):
        toy_season(["adaptive"], frames_beyond=-5)


# --- the hindsight oracle and the paired season comparison ------------------------------------
def brute_force_days(errors: np.ndarray, budget: int) -> tuple[float, list[int]]:
    """Every set of at most `budget` flight days, scored by the table (NaN: not allowed)."""
    days = errors.shape[1]
    best = (np.inf, [])
    for k in range(budget + 1):
        for flights in itertools.combinations(range(days), k):
            last = [max([f for f in flights if f <= d], default=-1) for d in range(days)]
            total = sum(errors[f + 1, d] for d, f in enumerate(last))
            if np.isfinite(total) and total < best[0] - 1e-12:
                best = (total, list(flights))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_the_oracle_days_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    days, gap = 9, 4
    errors = np.full((days + 1, days), np.nan)
    for b in range(days + 1):               # errors grow with the days since the last flight
        for d in range(max(b - 1, 0), min(b - 1 + gap, days - 1) + 1):
            errors[b, d] = (d - (b - 1)) * rng.uniform(0.5, 2.0) + rng.uniform(0, 0.5)
    total, expected = brute_force_days(errors, 3)
    chosen = hindsight_days(errors, 3)
    assert chosen == expected
    last = [max([f for f in chosen if f <= d], default=-1) for d in range(days)]
    assert sum(errors[f + 1, d] for d, f in enumerate(last)) == pytest.approx(total)


def test_the_oracle_refuses_a_budget_that_cannot_cover_the_season():
    errors = np.full((11, 10), np.nan)
    for b in range(11):
        errors[b, max(b - 1, 0):min(b + 2, 10)] = 1.0        # reach: 2 days after a flight
    with pytest.raises(ValueError, match="no 2 flights cover the season's 10 days"):
        hindsight_days(errors, 2)


def test_the_oracle_flies_after_the_cut_and_beats_every_fixed_phase():
    """The toy field grows 2 mm a day and is cut on day 20: persistence misses the growth
    and the cut, so the days chosen in hindsight beat every phase of flying every 7 days at
    the same budget."""
    traces, setup, errors = toy_season(["every_7_days"], oracle=True)
    assert errors[21, 20] < 1.0 < errors[20, 20]         # a flight on the cut day fixes it
    assert np.isnan(errors[1, 1 + 7])                     # past the table's reach
    oracle, every_7 = traces["oracle"], traces["every_7_days"]
    assert oracle.summary()["deployment_days"] == setup.total_days
    assert oracle.flown[0, 20] > 0
    phases = np.sqrt(np.mean(every_7.nowcast_rmse_mm**2, axis=1))
    assert oracle.summary()["nowcast_rmse_mm"] < phases.min()
    assert every_7.best_phase() == int(np.argmin(phases))


def test_seasons_are_compared_in_pairs_of_months_with_their_intervals():
    """Pooled figures come from the whole seasons' rows, the paired test from the months'."""
    rows = []
    for year, reference, adaptive in [(2018, 8.0, 7.0), (2019, 6.0, 5.5), (2020, 7.0, 6.9)]:
        for period, shift in (("season", 1.0), (f"{year}-05", 0.0)):
            for name, error in [("every_7_days", reference), ("adaptive", adaptive)]:
                rows.append({"schedule": name, "period": period, "site": "a", "year": year,
                             "seed": 1, "nowcast_rmse_mm": error + shift,
                             "forecast7_rmse_mm": error + 1, "deployment_days": 21.0,
                             "measurements": 336.0})
    metrics = season_comparison(pd.DataFrame(rows))
    assert metrics["adaptive"]["nowcast_rmse_mm"] == pytest.approx((8.0 + 6.5 + 7.9) / 3)
    assert metrics["by_year"]["2019"]["adaptive"]["nowcast_rmse_mm"] == 6.5
    paired = metrics["paired_vs_every_7_days"]["adaptive"]
    differences = np.array([-1.0, -0.5, -0.1])
    half = 4.302653 * differences.std(ddof=1) / np.sqrt(3)    # t(0.975, 2)
    assert paired["mean_difference_mm"] == pytest.approx(-0.5333333)
    assert paired["ci95"] == pytest.approx([-0.5333333 - half, -0.5333333 + half], rel=1e-5)
    assert paired["n"] == 3 and paired["wins"] == 3
    # s = 0.4509: t(0.975, n - 1) s / sqrt(n) is 0.560 at n = 5, 0.473 at n = 6
    assert paired["months_for_half_mm"] == 6
    assert "every_7_days" not in metrics["paired_vs_every_7_days"]
    assert metrics["seasons"] == 3 and metrics["months"] == 3
    assert metrics["years"] == [2018, 2019, 2020]


def test_a_season_is_also_cut_into_its_calendar_months():
    traces, setup = toy_season(["adaptive", "every_7_days"])
    dates = [str(d.date()) for d in pd.date_range("2020-05-15", periods=setup.days)]
    rows = pd.DataFrame(season_rows(traces, "a", 2020, 1, dates))
    assert set(rows["period"]) == {"season", "2020-05", "2020-06"}
    assert set(rows["schedule"]) == {"adaptive", "every_7_days", "best_phase"}
    for name, by_schedule in rows.groupby("schedule"):
        season = by_schedule[by_schedule["period"] == "season"].iloc[0]
        months = by_schedule[by_schedule["period"] != "season"]
        assert months["deployment_days"].sum() == pytest.approx(season["deployment_days"])
        # the season's RMSE lies between its months' (17 May days, 25 June days)
        assert months["nowcast_rmse_mm"].min() <= season["nowcast_rmse_mm"] \
            <= months["nowcast_rmse_mm"].max(), name


def test_the_spread_factor_makes_the_innovations_as_large_as_the_spread_says():
    nan = np.nan
    trace = SeasonTrace(np.zeros((1, 3)), np.zeros((1, 3)), np.array([[16, 0, 16]]),
                        residual_mm2=np.array([[41.0, nan, 21.0]]),
                        prior_var_mm2=np.array([[100.0, nan, 100.0]]),
                        noise_var_mm2=np.array([[16.0, nan, 16.0]]))
    factor = spread_factor([trace])            # (62 - 32) / 200: the spread over-stated 2.6x
    assert factor == pytest.approx(np.sqrt(30 / 200))
    ratios = trace.innovation_ratios(factor)
    assert np.mean(ratios**2) == pytest.approx(1.0, abs=0.02)
    assert trace.innovation_ratios().max() < 0.6      # uncalibrated: far below 1
    report = calibration_report([trace], factor)
    assert report["validation_seasons"] == 1 and report["spread_factor"] == factor
    assert report["innovation_ratio_median"] == pytest.approx(np.median(ratios))
    assert report["innovation_ratio_median_uncalibrated"] == pytest.approx(
        np.median([np.sqrt(41 / 116), np.sqrt(21 / 116)]))


def test_the_management_trigger_flies_the_day_after_each_cut():
    """A cut recorded on day 5: adaptive flies day 6 whatever its pacing says (paced alone, it
    flies the odd days of the toy season)."""
    paced, _ = toy_season(["adaptive"], management_days=frozenset({5}))
    triggered, _ = toy_season(["adaptive"], triggers=frozenset({"management"}),
                              management_days=frozenset({5}))
    assert paced["adaptive"].flown[0, 6] == 0 and triggered["adaptive"].flown[0, 6] > 0
    assert triggered["adaptive"].summary()["deployment_days"] == 42 // 7


def test_the_growth_trigger_flies_when_the_ensemble_says_the_field_grew_enough():
    """The ensemble forecasts 2 mm a day from every origin: with a 5 mm bound adaptive flies
    every third day (6 mm since its last flight) until its 6 flights are spent; paced alone
    it flies about weekly."""
    days = 42
    outlook = GrowthOutlook(np.tile(2.0 * np.arange(1, 11), (days + 1, 1)))
    assert outlook.since(-1, 2) == 6.0 and outlook.since(4, 7) == 6.0
    assert outlook.since(0, 10) == 20.0 and outlook.since(0, 11) == np.inf  # beyond 10 leads
    grown, _ = toy_season(["adaptive"], triggers=frozenset({"growth"}), growth=outlook,
                          growth_trigger_mm=5.0)
    assert np.flatnonzero(grown["adaptive"].flown[0]).tolist() == [2, 5, 8, 11, 14, 17]
    paced, _ = toy_season(["adaptive"], growth=outlook, growth_trigger_mm=5.0)
    assert np.diff(np.flatnonzero(paced["adaptive"].flown[0])).min() >= 6
    with pytest.raises(ValueError, match="growth trigger reads the crop ensemble"):
        toy_season(["adaptive"], triggers=frozenset({"growth"}))


def test_the_growth_outlook_is_the_ensembles_change_from_each_season_day():
    mean = np.arange(12.0)[:, None] + np.array([1.0, 3.0])[None]     # frames x 2 leads
    ensemble = FrameEnsemble(mean, np.ones_like(mean), np.arange(12.0) - 1.0)
    outlook = GrowthOutlook.of(ensemble, first=5, days=4)
    assert outlook.change_mm.shape == (5, 2)                 # the survey's last day and 4 more
    np.testing.assert_array_equal(outlook.change_mm, np.tile([2.0, 4.0], (5, 1)))


def test_a_surprising_flight_is_followed_up_the_next_day_once():
    """Persistence misses the growth by far more than a tiny calibrated spread says, so
    every backbone flight's innovation passes its bound and the next day is flown too (once:
    a follow-up calls none); without the trigger the flights are paced apart."""
    triggered, _ = toy_season(["adaptive"], triggers=frozenset({"innovation"}),
                              spread_factor=0.05)
    paced, _ = toy_season(["adaptive"], spread_factor=0.05)
    days = np.flatnonzero(triggered["adaptive"].flown[0])
    assert len(days) == 42 // 7
    assert np.diff(days).tolist()[::2] == [1, 1, 1]          # three pairs of days
    assert np.diff(np.flatnonzero(paced["adaptive"].flown[0])).min() > 1
