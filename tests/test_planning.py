"""Deployment planning: exact marginal gains, the greedy's guarantee against brute force,
feasibility of every policy, the forecast update, and clear errors for bad instances."""

from __future__ import annotations

from dataclasses import replace

import itertools

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from pasture.planning.greedy import brute_force, greedy
from pasture.planning.objectives import PaperObjective, VarianceReduction
from pasture.planning.policies import evenly_spaced_days, lattice
from pasture.registry import POLICIES, get_policy
from pasture.planning.problem import (
    Budget,
    Feasibility,
    Instance,
    Plan,
    PlanningError,
    Robots,
    check_plan,
)
from pasture.forecasting.assimilation import Kriging, Measurements, krige_update
from pasture.planning.update import simulate_measurements


def paper_objective(**changes) -> PaperObjective:
    """The paper's objective with its former defaults (w1 5, w2 0.1, w3 1, floor 0.1 m,
    variances in cm^2), and `changes`."""
    values = {"w1": 5.0, "w2": 0.1, "w3": 1.0, "distance_floor_m": 0.1,
              "variance_scale_mm": 10.0}
    return PaperObjective(**(values | changes))


def variance_reduction(**changes) -> VarianceReduction:
    """Variance reduction with the former defaults (footprint 0.3 m, tau 2 days, reference
    spread 10 mm, no emphasis), and `changes`."""
    values = {"footprint_m": 0.3, "tau_days": 2.0, "reference_mm": 10.0, "emphasis_days": None}
    return VarianceReduction(**(values | changes))


def instance(days=4, rows=5, cols=6, per_day=2, deployment_days=2, robots=None, seed=0,
             cell_m=0.1, picks_per_day=None) -> Instance:
    rng = np.random.default_rng(seed)
    variance = rng.uniform(10, 400, (days, rows, cols))
    count = robots or per_day * deployment_days
    capacity = None if picks_per_day is None else np.full(count, picks_per_day)
    team = Robots(rng.uniform(1, 8, count), rng.uniform(0.5, 1.5, count), capacity)
    return Instance(rng.uniform(50, 200, (days, rows, cols)), variance, team,
                    Budget(per_day, deployment_days), cell_m)


def explicit_elements(problem: Instance):
    days, rows, cols = problem.shape
    return itertools.product(range(days), range(rows), range(cols), range(len(problem.robots)))


def feasible_after(problem: Instance, picks: list, element) -> bool:
    try:
        check_plan(Plan.of([*picks, element]), problem)
    except PlanningError:
        return False
    return True


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_paper_greedy_gains_are_true_marginal_gains_and_the_best_over_the_ground_set(seed):
    """Each recorded gain is f(S + v) - f(S) evaluated directly, and no feasible element of the
    explicit ground set (days x cells x robots) gains more."""
    problem = instance(days=3, rows=3, cols=4, per_day=2, deployment_days=2, robots=5, seed=seed,
                       cell_m=0.3)
    objective = paper_objective(w1=0.5, distance_floor_m=0.1, variance_scale_mm=10.0)
    result = greedy(problem, objective)
    picks: list = []
    for k, gain in enumerate(result.gains):
        before = objective.value(problem, Plan.of(picks))
        best_true = max(objective.value(problem, Plan.of([*picks, e])) - before
                        for e in explicit_elements(problem) if feasible_after(problem, picks, e))
        pick = tuple(int(v[k]) for v in (result.plan.day, result.plan.row, result.plan.col,
                                         result.plan.robot))
        true_gain = objective.value(problem, Plan.of([*picks, pick])) - before
        assert gain == pytest.approx(true_gain, rel=1e-9, abs=1e-9)
        assert true_gain == pytest.approx(best_true, rel=1e-9, abs=1e-9)
        picks.append(pick)
    assert len(picks) == 4  # Algorithm 1 spends the budget


def test_paper_parts_add_up_and_co_located_picks_are_finite():
    problem = instance(days=3, rows=2, cols=2, per_day=2, deployment_days=2)
    objective = paper_objective(w1=5.0)
    plan = Plan.of([(0, 1, 1, 0), (0, 1, 1, 1), (2, 0, 0, 2)])   # two picks on one cell
    parts = objective.parts(problem, plan)
    assert np.isfinite(parts["uncertainty"])
    assert parts["waiting"] == 5.0 * (0 + 0 + 2)
    assert objective.value(problem, plan) == pytest.approx(parts["uncertainty"] - 10.0)
    # a single pick: nothing to average distances over
    assert objective.value(problem, Plan.of([(1, 0, 0, 0)])) == -5.0


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000), emphasis=st.sampled_from([None, 2.0]),
       footprint=st.sampled_from([0.1, 0.2, 0.4]))
@example(seed=0, emphasis=2.0, footprint=0.4)  # the same cell twice on a day, by two robots
def test_variance_reduction_lazy_and_full_greedy_agree_and_gains_never_rise(seed, emphasis,
                                                                            footprint):
    problem = instance(days=5, rows=12, cols=10, per_day=4, deployment_days=3, robots=14,
                       seed=seed)
    objective = variance_reduction(footprint_m=footprint, tau_days=1.5, emphasis_days=emphasis)
    lazy = greedy(problem, objective, lazy=True)
    full = greedy(problem, objective, lazy=False)
    np.testing.assert_allclose(lazy.gains, full.gains, rtol=1e-9)
    assert objective.value(problem, lazy.plan) == pytest.approx(lazy.gains.sum(), rel=1e-9)
    assert (np.diff(lazy.gains) <= 1e-9 * lazy.gains[0]).all()
    check_plan(lazy.plan, problem)


def test_variance_maps_that_differ_in_their_last_bits_plan_the_same_cells():
    """Maps another CPU forecasts differ by ~1e-14 relative; on a flat map every cell ties,
    and the tie rule (within `TIE_TOLERANCE`: the larger variance, then the first index) keeps
    the plan, lazy or not."""
    rng = np.random.default_rng(21)
    flat = instance(days=5, rows=12, cols=10, per_day=4, deployment_days=3, seed=21)
    flat = replace(flat, variance_mm2=np.full(flat.shape, 100.0))
    nudged = replace(flat, variance_mm2=flat.variance_mm2
                     * (1 + 1e-12 * rng.choice([-1, 1], flat.shape)))
    objective = variance_reduction(footprint_m=0.2, tau_days=1.5)
    plans = [greedy(problem, objective, lazy=lazy).plan for problem in (flat, nudged)
             for lazy in (True, False)]
    cells = [list(zip(p.day.tolist(), p.row.tolist(), p.col.tolist())) for p in plans]
    assert all(other == cells[0] for other in cells[1:])


def test_lazy_evaluation_is_refused_for_the_paper_objective():
    with pytest.raises(PlanningError, match="needs a submodular objective"):
        greedy(instance(), paper_objective(), lazy=True)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), per_day=st.integers(1, 2), days=st.integers(1, 2))
def test_variance_reduction_greedy_keeps_its_bound_against_brute_force(seed, per_day, days):
    problem = instance(days=2, rows=2, cols=2, per_day=per_day, deployment_days=days,
                       robots=max(2, per_day), seed=seed, cell_m=0.2)
    objective = variance_reduction(footprint_m=0.2, tau_days=1.0)
    value = objective.value(problem, greedy(problem, objective).plan)
    _, optimum = brute_force(problem, objective)
    assert value <= optimum + 1e-9
    assert value >= optimum / (1 + per_day) - 1e-9


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10_000))
@example(seed=289)     # the greedy measures a cell twice with one robot: the optimum may too
def test_robots_measuring_several_picks_a_day_keep_the_greedy_bound(seed):
    problem = instance(days=2, rows=2, cols=2, per_day=3, deployment_days=1, robots=2, seed=seed,
                       cell_m=0.2, picks_per_day=2)
    objective = variance_reduction(footprint_m=0.2, tau_days=1.0)
    plan = greedy(problem, objective).plan
    check_plan(plan, problem)
    assert len(plan) == 3 and sorted(np.bincount(plan.robot).tolist()) == [1, 2]
    _, optimum = brute_force(problem, objective)
    value = objective.value(problem, plan)
    assert optimum / 4 - 1e-9 <= value <= optimum + 1e-9


def test_a_robot_stays_next_in_line_until_its_day_is_full():
    problem = instance(days=3, per_day=5, deployment_days=2, robots=3, picks_per_day=2)
    oracle = Feasibility(problem, np.array([1, 2, 0]))
    assert [oracle.take(0) for _ in range(4)] == [1, 1, 2, 2]
    assert oracle.take(0, from_back=True) == 0 and not oracle.open_days()[0]
    assert oracle.take(2, from_back=True) == 0           # a new day: every robot free again
    with pytest.raises(PlanningError, match="robot 1 breaks the budget or the robot's 2 picks"):
        check_plan(Plan.of([(0, 0, 0, 1), (0, 1, 0, 1), (0, 2, 0, 1)]), problem)
    check_plan(Plan.of([(0, 0, 0, 1), (0, 1, 0, 1), (0, 2, 0, 2)]), problem)
    with pytest.raises(PlanningError, match="team of 2 measures 4"):
        instance(per_day=5, robots=2, picks_per_day=2)
    with pytest.raises(PlanningError, match="whole numbers >= 1"):
        Robots(np.ones(2), np.ones(2), np.array([1, 0]))


def test_variance_reduction_is_monotone_and_submodular_on_random_sets():
    problem = instance(days=3, rows=4, cols=4, per_day=3, deployment_days=3, robots=9, seed=5,
                       cell_m=0.2)
    objective = variance_reduction(footprint_m=0.3, tau_days=1.0)
    rng = np.random.default_rng(0)
    elements = list(explicit_elements(problem))
    for _ in range(30):
        chosen = [elements[i] for i in rng.choice(len(elements), 5, replace=False)]
        small, large, extra = chosen[:2], chosen[:4], chosen[4]
        f = lambda picks: objective.value(problem, Plan.of(picks))  # noqa: E731
        assert f(large) >= f(small) - 1e-9
        assert f([*small, extra]) - f(small) >= f([*large, extra]) - f(large) - 1e-9


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), per_day=st.integers(1, 9), days=st.integers(1, 5),
       horizon=st.integers(5, 8),
       policy=st.sampled_from(sorted(p for p in POLICIES       # MI: test_mutual_information
                                     if get_policy(p).objective != "mutual_information")),
       objective=st.sampled_from(["paper", "variance_reduction"]))
def test_no_policy_ever_breaks_a_constraint(seed, per_day, days, horizon, policy, objective):
    problem = instance(days=horizon, rows=7, cols=6, per_day=per_day, deployment_days=days,
                       robots=per_day * days, seed=seed)
    chosen = (paper_objective() if objective == "paper"
              else variance_reduction(footprint_m=0.2))
    plan = get_policy(policy).plan(problem, chosen, np.random.default_rng(seed))
    check_plan(plan, problem)
    assert 0 < len(plan) <= per_day * days
    assert len(set(plan.day.tolist())) <= days
    assert len({(d, r) for d, r in zip(plan.day, plan.robot, strict=True)}) == len(plan)


def test_heuristic_flies_evenly_spaced_days_on_a_square_lattice():
    problem = instance(days=15, rows=100, cols=100, per_day=9, deployment_days=5, robots=45)
    plan = get_policy("heuristic").plan(problem, paper_objective(), np.random.default_rng(0))
    assert sorted(set(plan.day.tolist())) == [0, 4, 7, 10, 14]
    first = plan.day == 0
    assert sorted(set(plan.row[first].tolist())) == [16, 50, 83]
    assert sorted(set(plan.col[first].tolist())) == [16, 50, 83]
    assert evenly_spaced_days(15, 1).tolist() == [0]
    assert len(lattice(100, 100, 64)) == 64


def test_the_oracle_hands_out_robots_in_order_and_refuses_broken_plans():
    problem = instance(days=4, per_day=2, deployment_days=2, robots=4)
    oracle = Feasibility(problem, np.array([2, 0, 3, 1]))
    assert oracle.take(1) == 2 and oracle.take(1, from_back=True) == 1
    assert not oracle.open_days()[1]              # day full
    assert oracle.take(3) == 2                    # robots are per day
    assert oracle.open_days().tolist() == [False, False, False, True]  # two days used
    with pytest.raises(PlanningError, match="robot 0"):
        check_plan(Plan.of([(0, 0, 0, 0), (0, 1, 1, 0)]), problem)
    with pytest.raises(PlanningError, match="budget"):
        check_plan(Plan.of([(0, 0, 0, 0), (1, 0, 0, 0), (2, 0, 0, 0)]), problem)
    with pytest.raises(PlanningError, match="row index"):
        check_plan(Plan.of([(0, 9, 0, 0)]), problem)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"budget": (0, 2)}, "must both be at least 1"),
        ({"budget": (2, 0)}, "must both be at least 1"),
        ({"budget": (2, 9)}, "9 deployment days but the horizon has only 4"),
        ({"variance": "nan"}, "variance maps: 1 values are NaN or infinite"),
        ({"variance": "negative"}, "variance maps: 1 values are negative"),
        ({"variance": "shape"}, "differ in shape"),
        ({"mean": "nan"}, r"mean maps: 1 values are NaN or infinite \(first at day, row, col "
                          r"\(2, 0, 1\)\)"),
        ({"mean": "inf"}, "mean maps: 1 values are NaN or infinite"),
        ({"robots": 1}, "need at least as many robots"),
    ],
)
def test_bad_instances_are_clear_errors(change, message):
    rng = np.random.default_rng(0)
    variance = rng.uniform(1, 5, (4, 3, 3))
    mean = rng.uniform(1, 5, (4, 3, 3))
    per_day, days = change.get("budget", (2, 2))
    robots = change.get("robots", 4)
    if change.get("variance") == "nan":
        variance[1, 1, 1] = np.nan
    if change.get("variance") == "negative":
        variance[0, 2, 1] = -1.0
    if change.get("variance") == "shape":
        mean = mean[:, :2]
    if "mean" in change:
        mean[2, 0, 1] = float(change["mean"])
    with pytest.raises(PlanningError, match=message):
        Instance(mean, variance, Robots(np.ones(robots), np.ones(robots)),
                 Budget(per_day, days), 0.1)


def test_kriging_pulls_the_forecast_to_a_measurement_and_leaves_far_cells_alone():
    mean = np.full((3, 30, 30), 100.0)
    std = np.full((3, 30, 30), 10.0)
    exact = Measurements(np.array([1]), np.array([5]), np.array([5]), np.array([130.0]),
                         np.array([0.0]))
    corrected = krige_update(mean, std, exact, Kriging(0.5, 1.0), cell_m=0.1)
    assert corrected[1, 5, 5] == pytest.approx(130.0, abs=1e-3)
    assert corrected[1, 25, 25] == pytest.approx(100.0, abs=1e-4)  # 2.8 m away: exp(-16)
    assert 100.0 < corrected[2, 5, 5] < corrected[1, 5, 5]       # decays over days
    assert corrected[1, 6, 5] == pytest.approx(100 + 30 * np.exp(-0.01 / 0.5), rel=1e-6)
    noisy = Measurements(exact.day, exact.row, exact.col, exact.value_mm, np.array([10.0]))
    halfway = krige_update(mean, std, noisy, Kriging(0.5, 1.0), cell_m=0.1)
    assert halfway[1, 5, 5] == pytest.approx(115.0, abs=1e-3)    # equal prior and noise
    none = Measurements(*(np.zeros(0, dtype=int) for _ in range(3)), np.zeros(0), np.zeros(0))
    np.testing.assert_array_equal(krige_update(mean, std, none, Kriging(0.5, 1.0), 0.1), mean)
    level = krige_update(mean, std, exact, Kriging(0.5, 1.0, level_share=0.25), cell_m=0.1)
    assert level[1, 5, 5] == pytest.approx(130.0, abs=1e-3)
    assert level[1, 25, 25] == pytest.approx(100.0 + 0.25 * 30.0, abs=1e-4)  # the level alone


def test_simulated_measurements_read_the_footprint_mean_with_robot_noise():
    truth = np.zeros((2, 9, 9))
    truth[0, 4, 4] = 90.0
    robots = Robots(np.array([0.0, 5.0]), np.ones(2))
    plan = Plan.of([(0, 4, 4, 0), (0, 4, 4, 1)])
    measured = simulate_measurements(plan, truth, robots, 1, np.random.default_rng(0))
    assert measured.value_mm[0] == pytest.approx(10.0)           # 90 over a 3 x 3 window
    many = Plan.of([(1, 2, 2, 1)] * 4000)
    values = simulate_measurements(many, truth, robots, 0, np.random.default_rng(1)).value_mm
    assert np.std(values) == pytest.approx(5.0, rel=0.05)


class _DenseOnly:
    """An objective's gain state without `choose`: the greedy then takes the argmax over
    every candidate, the reference the block search must reproduce."""

    def __init__(self, state) -> None:
        self._state = state

    def gains(self, feasibility):
        return self._state.gains(feasibility)

    def add(self, *pick) -> None:
        self._state.add(*pick)

    def value(self) -> float:
        return self._state.value()


class _Dense:
    def __init__(self, objective) -> None:
        self._objective = objective
        self.name, self.submodular = objective.name, objective.submodular

    def robot_order(self, problem):
        return self._objective.robot_order(problem)

    def state(self, problem):
        return _DenseOnly(self._objective.state(problem))


def _blocky_instance(seed: int, uniform: bool) -> Instance:
    """Fields larger than a block (32 cells), ragged at the edges, some with every variance
    alike (ties everywhere, broken by index), and per-day budgets large enough that robots
    of every cost fly."""
    rng = np.random.default_rng(seed)
    days, rows, cols = int(rng.integers(2, 6)), int(rng.integers(33, 80)), int(rng.integers(20, 70))
    variance = (np.full((days, rows, cols), 30.0) if uniform
                else rng.uniform(10, 400, (days, rows, cols)))
    per_day, deployment_days = int(rng.integers(1, 12)), int(rng.integers(1, days + 1))
    count = per_day * deployment_days
    team = Robots(rng.uniform(1, 8, count), rng.choice([0.5, 1.0, 1.5], count))
    return Instance(np.zeros_like(variance), variance, team, Budget(per_day, deployment_days),
                    float(rng.choice([0.05, 0.1, 1.0])))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("uniform", [False, True])
@pytest.mark.parametrize("objective", [paper_objective(), paper_objective(w1=0.0, w2=1.0),
                                       variance_reduction(footprint_m=0.5, emphasis_days=3.0)],
                         ids=["paper", "paper_near", "variance_reduction"])
def test_the_block_search_makes_the_dense_greedys_picks(seed, uniform, objective):
    """The block bounds only prune: same picks, robots and gains as the full argmax, with and
    without filling the budget."""
    problem = _blocky_instance(seed, uniform)
    for fill in (True, False):
        fast = greedy(problem, objective, fill_budget=fill)
        dense = greedy(problem, _Dense(objective), fill_budget=fill)
        for name in ("day", "row", "col", "robot"):
            np.testing.assert_array_equal(getattr(fast.plan, name), getattr(dense.plan, name))
        np.testing.assert_array_equal(fast.gains, dense.gains)


@pytest.mark.parametrize("seed", range(3))
def test_the_paper_running_sums_give_the_objective_of_the_plan(seed):
    """A and B are kept as a map plus a constant per day; replaying a plan gives f of it."""
    problem = _blocky_instance(seed, uniform=False)
    objective = paper_objective()
    plan = greedy(problem, objective).plan
    state = objective.state(problem)
    for pick in zip(plan.day, plan.row, plan.col, plan.robot, strict=True):
        state.add(*(int(v) for v in pick))
    assert state.value() == pytest.approx(objective.value(problem, plan), rel=1e-9, abs=1e-9)
