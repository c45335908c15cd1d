"""Mutual-information placement: the structured precision and gains against dense algebra, the
greedy's laziness, the feasibility oracle, and the paper's reduced ground set."""

from __future__ import annotations

import numpy as np
import pytest

from pasture.gp.kernels import Stationary, SpaceTimeKernel, Term

from pasture.registry import get_kernel, get_policy
from pasture.planning.greedy import greedy
from pasture.planning.mutual_information import (
    GridCovariance,
    MutualInformation,
    MutualInformationGains,
    StructureError,
)
from pasture.planning.mi_check import dense_check, dense_gains
from pasture.planning.problem import Budget, Instance, Robots, check_plan

THETAS = {"paper": {"space_var": 2.0, "length_m": 0.7, "slope_var": 0.3,
                    "time_offset_days": -2.0, "noise_var": 0.2},
          "product": {"signal_var": 2.0, "length_m": 0.7, "time_scale_days": 3.0,
                      "noise_var": 0.2}}


def random_kernel(name: str, rng: np.random.Generator) -> tuple[SpaceTimeKernel, dict]:
    """The kernel with every hyperparameter scaled by a random factor in [0.5, 2]."""
    theta = {k: v * rng.uniform(0.5, 2.0) for k, v in THETAS[name].items()}
    options = {"temporal": str(rng.choice(["matern12", "matern32", "matern52"]))} \
        if name == "product" else {}
    return get_kernel(name, **options), theta


def random_grid(kernel, theta, rng) -> GridCovariance:
    return GridCovariance(kernel, theta, np.sort(rng.uniform(0, 6, 3)),
                          np.sort(rng.uniform(0, 3, 4)), np.sort(rng.uniform(0, 3, 5)))


@pytest.mark.parametrize("name", ["paper", "product"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_precision_from_the_factors_is_the_inverse_covariance(name, seed):
    rng = np.random.default_rng(seed)
    grid = random_grid(*random_kernel(name, rng), rng)
    precision = np.linalg.inv(grid.dense())
    np.testing.assert_allclose(grid.precision_diagonal(), np.diag(precision), rtol=1e-10)
    for flat in rng.choice(grid.size, 5, replace=False):
        np.testing.assert_allclose(grid.precision_column(int(flat)), precision[:, flat],
                                   rtol=1e-9, atol=1e-10 * np.abs(precision).max())
        np.testing.assert_allclose(grid.covariance_column(int(flat)), grid.dense()[:, flat],
                                   rtol=1e-12)


@pytest.mark.parametrize("name", ["paper", "product"])
@pytest.mark.parametrize("seed", [3, 4])
def test_structured_gains_equal_dense_conditioning_on_random_selected_sets(name, seed):
    rng = np.random.default_rng(seed)
    grid = random_grid(*random_kernel(name, rng), rng)
    dense = grid.dense()
    gains = MutualInformationGains(grid)
    selected: list[int] = []
    for _ in range(8):
        structured = gains.gains_at(np.arange(grid.size))
        reference = dense_gains(dense, selected)
        free = np.isfinite(reference)
        np.testing.assert_allclose(structured[free], reference[free], rtol=1e-8)
        assert np.all(np.isneginf(structured[~free]))
        flat = int(rng.choice(np.flatnonzero(free)))
        gains.add(*np.unravel_index(flat, grid.shape), robot=0)
        selected.append(flat)
    a = np.array(selected)
    rest = np.setdiff1d(np.arange(grid.size), a)
    given_rest = dense[np.ix_(a, a)] - dense[np.ix_(a, rest)] @ np.linalg.solve(
        dense[np.ix_(rest, rest)], dense[np.ix_(rest, a)])
    mutual = 0.5 * (np.linalg.slogdet(dense[np.ix_(a, a)])[1] - np.linalg.slogdet(given_rest)[1])
    assert gains.value() == pytest.approx(mutual, rel=1e-9)


def test_a_kernel_with_two_full_rank_terms_is_refused():
    space = Stationary("squared_exponential", "length_m")
    time = Stationary("matern32", "time_scale_days")
    two = SpaceTimeKernel("two", (Term("signal_var", space, space, time),
                                  Term("signal_var", space, space, time)), ())
    with pytest.raises(StructureError, match="2 terms are full-rank"):
        GridCovariance(two, THETAS["product"], np.arange(3.0), np.arange(4.0), np.arange(4.0))


class IrregularMI(MutualInformation):
    """MI on jittered coordinates: no two locations tie, so plans are unique."""

    def coordinates(self, instance):
        rng = np.random.default_rng(9)
        days, rows, cols = instance.shape
        return (np.arange(days) + rng.uniform(-0.2, 0.2, days),
                (np.arange(rows) + rng.uniform(-0.2, 0.2, rows)) * instance.cell_m,
                (np.arange(cols) + rng.uniform(-0.2, 0.2, cols)) * instance.cell_m)


def mi_instance(rng, per_day, days, shape=(4, 5, 6)) -> Instance:
    robots = Robots(rng.uniform(2, 8, per_day * days), rng.uniform(0.5, 1.5, per_day * days))
    return Instance(np.zeros(shape), np.ones(shape), robots, Budget(per_day, days), 0.5)


@pytest.mark.parametrize("name", ["paper", "product"])
def test_lazy_and_full_greedy_give_the_same_plan(name):
    rng = np.random.default_rng(10)
    kernel, theta = random_kernel(name, rng)
    objective = IrregularMI(kernel, theta, 1.0)
    instance = mi_instance(rng, per_day=4, days=3)
    lazy = greedy(instance, objective, lazy=True)
    full = greedy(instance, objective, lazy=False)
    assert list(zip(lazy.plan.day, lazy.plan.row, lazy.plan.col)) == \
        list(zip(full.plan.day, full.plan.row, full.plan.col))
    np.testing.assert_allclose(lazy.gains, full.gains, rtol=1e-9)
    assert np.all(np.diff(lazy.gains) <= 1e-12)               # submodular: gains never rise
    assert objective.value(instance, lazy.plan) == pytest.approx(lazy.gains.sum(), rel=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_mi_plans_keep_every_constraint(seed):
    rng = np.random.default_rng(seed)
    per_day, days = int(rng.integers(1, 7)), int(rng.integers(1, 4))
    instance = mi_instance(rng, per_day, days)
    objective = MutualInformation(*random_kernel(str(rng.choice(["paper", "product"])), rng), 1.0)
    plan = get_policy("mutual_information").plan(instance, objective, rng)
    check_plan(plan, instance)
    assert len(plan) == per_day * days
    assert len(set(zip(plan.day, plan.row, plan.col))) == len(plan)   # no cell twice a day
    assert len(set(plan.day.tolist())) <= days


def test_the_paper_kernel_cannot_tell_days_apart_without_its_trend():
    """With no linear term the paper's kernel is constant in time: every day of one cell has
    the same MI gain, so MI has no reason to pick one day over another."""
    kernel = get_kernel("paper")
    theta = THETAS["paper"] | {"slope_var": 1e-12}
    instance = mi_instance(np.random.default_rng(11), per_day=2, days=2)
    gains, _ = MutualInformation(kernel, theta, 1.0).state(instance).gains(None)
    np.testing.assert_allclose(gains, np.broadcast_to(gains[:1], gains.shape), rtol=1e-6)


def test_the_papers_reduced_ground_set_checks_against_the_dense_covariance():
    rng = np.random.default_rng(12)
    robots = Robots(rng.uniform(2, 8, 16), rng.uniform(0.5, 1.5, 16))
    reduced = Instance(np.zeros((15, 10, 10)), np.ones((15, 10, 10)), robots, Budget(4, 4), 1.0)
    objective = MutualInformation(get_kernel("product"), THETAS["product"] | {"length_m": 2.0},
                                  1.0, 1.0)
    error, picks = dense_check(objective, reduced, 4, rng)
    assert picks == 16
    assert error <= 1e-8


def plan_cells(plan) -> list[tuple[int, int, int, int]]:
    return list(zip(plan.day.tolist(), plan.row.tolist(), plan.col.tolist(), plan.robot.tolist()))


@pytest.mark.parametrize("name", ["paper", "product"])
def test_a_fit_that_differs_in_its_last_bits_plans_the_same_cells(name):
    """Another CPU's fit differs by ~1e-14 relative; a uniform prior on a stationary kernel
    ties many cells exactly, so only the tie rule (gains within `TIE_TOLERANCE` are equal:
    the larger variance, then the first index) keeps such a fit's plan the same. The lazy and
    the full greedy break ties alike."""
    rng = np.random.default_rng(13)
    robots = Robots(np.full(16, 4.0), np.ones(16))
    reduced = Instance(np.zeros((15, 10, 10)), np.ones((15, 10, 10)), robots, Budget(4, 4), 1.0)
    kernel, theta = get_kernel(name), THETAS[name] | {"length_m": 2.0}
    nudged = {key: value * (1 + 1e-12 * rng.choice([-1, 1])) for key, value in theta.items()}
    plans = [greedy(reduced, MutualInformation(kernel, values, 1.0, 1.0), lazy=lazy).plan
             for values in (theta, nudged) for lazy in (True, False)]
    assert all(plan_cells(plan) == plan_cells(plans[0]) for plan in plans[1:])
