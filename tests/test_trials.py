"""The Monte Carlo trial engine and its analysis, on stub forecasters and known values."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import torch
from torch import nn

from pasture.planning.comparison import (
    captured_share,
    ceiling,
    days_saved,
    paired_tests,
    policy_summary,
)
from pasture.planning.objectives import PaperObjective
from pasture.registry import POLICIES, Registry, UnknownMethodError, get_policy
from pasture.planning.problem import Budget, Instance, Plan, Robots
from pasture.forecasting.assimilation import Kriging, Measurements, krige_update
from pasture.forecasting.interface import Assimilated, Forecast, Inputs
from pasture.planning.trials import (
    Trial,
    deployment_outcome,
    draw_trials,
    perfect_horizon_outcome,
    random_team,
    run_trial,
)
from pasture.prediction.layers import Dropout, Dropout2d, dropout_generator

DAYS, ROWS, COLS = 3, 4, 4
PAPER = PaperObjective(w1=5.0, w2=0.1, w3=1.0, distance_floor_m=0.1, variance_scale_mm=10.0)


class Persistence:
    """A stub forecaster: measurements kriged into the horizon (1 m, 3 days), then the last
    corrected frame for every step after it."""

    def forecast(self, inputs: Inputs, samples: int, seed: int) -> Forecast:
        raise AssertionError("a trial given its horizon does not forecast it again")

    def assimilate(self, inputs: Inputs, horizon: Forecast, measurements: Measurements,
                   leads: int, seed: int) -> Assimilated:
        corrected = krige_update(horizon.mean_mm, horizon.std_mm, measurements,
                                 Kriging(1.0, 3.0), inputs.cell_m)
        return Assimilated(corrected, np.repeat(corrected[-1:], leads, axis=0))


def flat_trial(noise_mm: float = 0.0, robots: int = ROWS * COLS) -> Trial:
    """Forecast 100 mm everywhere, truth 110 mm on the horizon and after it."""
    horizon = Forecast(np.full((DAYS, ROWS, COLS), 100.0), np.full((DAYS, ROWS, COLS), 5.0))
    instance = Instance(horizon.mean_mm, horizon.std_mm**2,
                        Robots(np.full(robots, noise_mm), np.ones(robots)),
                        Budget(per_day=ROWS * COLS, days=DAYS), cell_m=0.5)
    inputs = Inputs(np.full((DAYS, ROWS, COLS), 100.0), np.arange(1, 3 * DAYS + 1), 0.5)
    return Trial(instance, inputs, horizon, np.full((DAYS, ROWS, COLS), 110.0),
                 np.full((2, ROWS, COLS), 110.0), seed=0)


def every_cell_every_day() -> Plan:
    return Plan.of([(d, r, c, r * COLS + c) for d in range(DAYS) for r in range(ROWS)
                    for c in range(COLS)])


def test_without_measurements_the_forecast_keeps_its_error():
    outcome = deployment_outcome(flat_trial(), Plan.of([]), Persistence(), 0,
                                 np.random.default_rng(0))
    assert outcome.horizon_error_mm == pytest.approx(10.0)
    assert outcome.post_error_mm == pytest.approx(10.0)
    np.testing.assert_allclose(outcome.error_map_mm, 10.0)


def test_exact_measurements_everywhere_correct_the_horizon_and_what_follows():
    outcome = deployment_outcome(flat_trial(), every_cell_every_day(), Persistence(),
                                 0, np.random.default_rng(0))
    assert outcome.horizon_error_mm < 0.01
    assert outcome.post_error_mm < 0.01


def test_noisy_measurements_help_less_and_the_noise_stream_is_common():
    exact = deployment_outcome(flat_trial(), every_cell_every_day(), Persistence(), 0,
                               np.random.default_rng(0))
    noisy = [deployment_outcome(flat_trial(noise_mm=8.0), every_cell_every_day(), Persistence(),
                                0, np.random.default_rng(3)) for _ in range(2)]
    assert exact.horizon_error_mm < noisy[0].horizon_error_mm < 10.0
    assert noisy[0].post_error_mm == noisy[1].post_error_mm   # same stream, same outcome


class LastFrame:
    """A stub forecaster that repeats its last input map (a forecast from the true horizon
    then carries the horizon's last true frame)."""

    def forecast(self, inputs: Inputs, samples: int, seed: int) -> Forecast:
        assert samples == 0 and len(inputs.days_of_year) == 2 * DAYS
        return Forecast(np.repeat(inputs.maps_mm[-1:], inputs.alpha, axis=0), None)


def test_the_perfect_horizon_forecasts_from_the_true_horizon():
    trial = flat_trial()
    truth = trial.horizon_truth_mm.copy()
    truth[-1] += 3.0                     # the last true frame 113 mm against 110 after it
    trial = Trial(trial.instance, trial.inputs, trial.horizon, truth, trial.after_truth_mm, 0)
    outcome = perfect_horizon_outcome(trial, LastFrame())
    assert outcome.post_error_mm == pytest.approx(3.0)
    assert outcome.horizon_error_mm == 0.0 and len(outcome.plan) == 0


def test_run_trial_plans_within_the_budget_and_scores_the_plan():
    trial = flat_trial()
    outcome = run_trial(trial, Persistence(), get_policy("heuristic"), PAPER, 0,
                        np.random.default_rng(0), np.random.default_rng(1))
    assert len(outcome.plan) == 4 * 4 * 3   # the lattice of l_t = 16 on all 3 days
    assert outcome.post_error_mm < 10.0


def test_policies_name_the_objective_they_plan_with():
    assert get_policy("intermittent").objective == "paper"
    assert get_policy("intermittent_submodular").objective == "variance_reduction"
    assert get_policy("intermittent").plan is get_policy("intermittent_submodular").plan
    assert get_policy("mutual_information").objective == "mutual_information"
    assert [name for name in POLICIES if get_policy(name).maximises] == [
        "intermittent", "intermittent_submodular", "mutual_information"]


def test_trial_draws_are_reproducible_and_within_their_ranges():
    starts = np.arange(100, 140)
    draws = draw_trials(30, starts, (5, 12), [4, 9, 16], seed=21)
    assert draws == draw_trials(30, starts, (5, 12), [4, 9, 16], seed=21)
    assert {d.days for d in draws} <= set(range(5, 13)) and len({d.days for d in draws}) > 3
    assert {d.per_day for d in draws} <= {4, 9, 16}
    assert all(d.start in starts for d in draws)
    assert [d.seed for d in draws[:2]] == [21000, 21001]


def test_random_team_draws_noise_and_cost_in_their_ranges():
    team = random_team((2.0, 8.0), (0.5, 1.5), 200, np.random.default_rng(0))
    assert len(team) == 200
    assert 2.0 <= team.noise_mm.min() and team.noise_mm.max() <= 8.0
    assert 0.5 <= team.cost.min() and team.cost.max() <= 1.5


# --- analysis of the trial table ------------------------------------------------------------------
def trial_table(errors: dict[str, list[float]]) -> pd.DataFrame:
    rows = []
    for policy, values in errors.items():
        for trial, error in enumerate(values):
            planned = policy != "no_deployment"
            rows.append({"policy": policy, "trial": trial, "post_error_mm": error,
                         "horizon_error_mm": error / 2,
                         "utility": float(trial) if planned else None,
                         "uncertainty": 2.0 * trial if planned else None,
                         "waiting": float(trial) if planned else None,
                         "picks": 10 if planned else None, "days_used": 2 if planned else None})
    return pd.DataFrame(rows)


def test_policy_summary_known_values():
    summary = policy_summary(trial_table({"heuristic": [4.0, 6.0], "no_deployment": [9.0, 11.0]}))
    assert summary["heuristic"] == {
        "post_error_mm_mean": 5.0, "post_error_mm_std": 1.0, "horizon_error_mm_mean": 2.5,
        "utility_mean": 0.5, "utility_std": 0.5, "uncertainty_mean": 1.0, "waiting_mean": 0.5,
        "picks_mean": 10.0, "days_used_mean": 2.0}
    assert summary["no_deployment"] == {"post_error_mm_mean": 10.0, "post_error_mm_std": 1.0,
                                        "horizon_error_mm_mean": 5.0}


def test_ceiling_and_captured_share_known_values():
    table = trial_table({"no_deployment": [10.0, 14.0], "perfect_horizon": [4.0, 6.0],
                         "heuristic": [7.0, 10.0], "lawnmower": [10.0, 14.0]})
    assert ceiling(table) == {"no_deployment_mm": 12.0, "perfect_horizon_mm": 5.0}
    share = captured_share(table, "heuristic")
    assert share["captured_share"] == pytest.approx((12.0 - 8.5) / 7.0)
    low, high = share["captured_share_ci_95"]
    assert low <= share["captured_share"] <= high and share["trials"] == 2
    assert captured_share(table, "lawnmower")["captured_share"] == 0.0
    assert captured_share(table, "heuristic") == share           # the draws are seeded


def test_paired_tests_known_values():
    table = trial_table({"intermittent": [1.0, 2.0, 3.0, 4.0, 5.0],
                         "heuristic": [2.0, 4.0, 6.0, 8.0, 10.0],
                         "random": [1.0, 2.0, 3.0, 4.0, 5.0]})
    tests = paired_tests(table, ["intermittent", "heuristic", "random"])
    assert set(tests) == {"intermittent_vs_heuristic", "intermittent_vs_random"}
    # five negative differences: the exact two-sided signed-rank p is 2 / 2^5
    # differences -1..-5: sd sqrt(2.5), t(0.975, 4) = 2.776445, so -3 +- 1.963243
    assert tests["intermittent_vs_heuristic"] == {
        "mean_difference_mm": -3.0, "ci_95_mm": pytest.approx([-4.963243, -1.036757]),
        "wins": 5, "trials": 5, "p_value": pytest.approx(0.0625),
        # t(0.975, n - 1) sqrt(2.5) / sqrt(n): 0.5057 at n = 40, 0.4991 at n = 41
        "trials_for_half_mm": 41}
    assert tests["intermittent_vs_random"]["p_value"] == 1.0   # identical errors
    assert tests["intermittent_vs_random"]["wins"] == 0


def curve(errors: dict[str, list[float]], days=(2, 4, 6)) -> pd.DataFrame:
    return pd.DataFrame([{"policy": policy, "days": d, "post_error_mm": e}
                         for policy, values in errors.items()
                         for d, e in zip(days, values, strict=True)])


def test_days_saved_at_the_heuristics_error():
    # the heuristic reaches 6 mm with 6 days; ours is at least as good from 4 days on
    table = curve({"heuristic": [10.0, 8.0, 6.0], "intermittent": [7.0, 5.0, 4.0]})
    assert days_saved(table, "intermittent") == 2.0
    assert days_saved(curve({"heuristic": [10.0, 8.0, 6.0], "intermittent": [5.0, 5.0, 5.0]}),
                      "intermittent") == 4.0


def test_days_saved_is_none_when_never_as_good_or_not_run():
    table = curve({"heuristic": [10.0, 8.0, 6.0], "intermittent": [11.0, 9.0, 7.0]})
    assert days_saved(table, "intermittent") is None
    assert days_saved(table, "intermittent_submodular") is None


# --- registries and randomness passed in ---------------------------------------------------------
def test_a_registry_miss_names_the_family_and_the_known_methods():
    registry = Registry("deployment policy", {"a": "math:pi", "b": "math:e"})
    assert registry.get("b") == math.e and "a" in registry and registry.names() == ("a", "b")
    assert registry.modules() == {"math"}
    with pytest.raises(UnknownMethodError, match="unknown deployment policy 'c'; known: a, b"):
        registry.get("c")
    with pytest.raises(ValueError, match="deployment policy 'a': target 'pi' is not module:"):
        Registry("deployment policy", {"a": "pi"})
    with pytest.raises(LookupError, match="known: intermittent, intermittent_submodular"):
        get_policy("greedy")


@pytest.mark.parametrize(("ours", "torchs", "shape"), [
    (Dropout, nn.Dropout, (6, 9)), (Dropout2d, nn.Dropout2d, (4, 3, 7, 5))])
def test_dropout_from_a_generator_draws_the_masks_torch_would_after_seeding(ours, torchs, shape):
    """What keeps outputs identical to the earlier global seeding, and training resumable."""
    x = torch.randn(*shape)
    layer, reference = nn.Sequential(ours(0.4)).train(), torchs(0.4).train()
    torch.manual_seed(17)
    expected = [reference(x), reference(x)]
    with dropout_generator(layer, torch.Generator().manual_seed(17)):
        got = [layer(x), layer(x)]
    assert all(torch.equal(a, b) for a, b in zip(got, expected, strict=True))
    assert not torch.equal(got[0], got[1])
    assert layer[0].generator is None     # the generator is the block's only
