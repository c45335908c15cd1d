"""The monitoring domain: daily forecasts from strided frames, fusing a flight's map, the
season's pacing, when to fly (against brute force) and the closed-loop season on a known
field."""

from __future__ import annotations

import itertools

import numpy as np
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
from pasture.monitoring.season import (
    SeasonSetup,
    aged_spread,
    flight_days,
    innovation,
    play_season,
    variants,
)
from pasture.registry import get_objective
from pasture.planning.problem import Plan, Robots
from pasture.forecasting.assimilation import Measurements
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
    assert horizon_budget(20, 15, 150, urgency=10.0) == 4      # clipped to twice the pace
    assert horizon_budget(20, 15, 150, urgency=0.01) == 1


def summed_variance(days: tuple[int, ...], waiting: np.ndarray, by_lead: np.ndarray) -> float:
    total, last = 0.0, None
    for j in range(len(waiting)):
        if j in days:
            last = j
        total += waiting[j] if last is None else (0.0 if j == last else by_lead[j - last - 1])
    return total


@pytest.mark.parametrize("seed", range(6))
def test_flight_days_are_the_brute_force_optimum(seed):
    rng = np.random.default_rng(seed)
    horizon = 9
    by_lead = np.cumsum(rng.uniform(0.1, 2.0, horizon))
    waiting = by_lead[np.minimum(np.arange(horizon) + rng.integers(1, 5), horizon - 1)]
    for flights in (1, 2, 3):
        chosen = flight_days(waiting, by_lead, flights)
        best = min(summed_variance(days, waiting, by_lead)
                   for k in range(flights + 1)
                   for days in itertools.combinations(range(horizon), k))
        assert len(chosen) <= flights
        assert summed_variance(tuple(chosen), waiting, by_lead) == pytest.approx(best)


def test_old_information_flies_today_and_fresh_information_waits():
    by_lead = np.arange(1.0, 16.0)
    assert 0 in flight_days(aged_spread(np.sqrt(by_lead), 12) ** 2, by_lead, 2)
    assert 0 not in flight_days(aged_spread(np.sqrt(by_lead), 1) ** 2, by_lead, 2)


def test_innovation_is_one_when_the_prior_misses_by_its_spread():
    rng = np.random.default_rng(0)
    prior, std = np.zeros((50, 50)), np.full((50, 50), 3.0)
    rows, cols = rng.integers(0, 50, 2000), rng.integers(0, 50, 2000)
    values = rng.normal(0, 5.0, 2000)                  # spread 3, noise 4: sqrt(9 + 16)
    measured = Measurements(np.zeros(2000, int), rows, cols, values, np.full(2000, 4.0))
    assert innovation(measured, prior, std) == pytest.approx(1.0, abs=0.05)


def test_every_fixed_phase_is_played():
    assert variants("every_7_days") == list(range(7)) and variants("adaptive") == [0]


def toy_season(names: list[str], days: int = 42, seed: int = 0, frames_beyond: int = 3):
    """A field that grows 2 mm a day with a cut to 60 mm on day 20 of the season, forecast by
    persistence whose spread grows with the lead."""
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
                        1.0, 3.0, 3.0, "intermittent_submodular",
                        {"variance_reduction": get_objective("variance_reduction")(
                            footprint_m=2.0, tau_days=3.0, reference_mm=10.0,
                            emphasis_days=None)},
                        level_share=0.9, forecast_lead=5)
    rng = np.random.default_rng(seed)

    def measure(name: str, day: int, picks: Plan) -> Measurements:
        return simulate_measurements(picks, truth[span + day][None], setup.robots, 0, rng)

    traces = play_season(truth, np.arange(len(truth) + 10) % 365 + 1, span, stride,
                         persistence, names, setup, measure, 1.0, seed)
    return traces, setup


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
