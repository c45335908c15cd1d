"""Tours of a day's picks: optimal on small instances, within the battery, and explicit about
what they drop."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pasture.planning.routing import (
    EXACT_MAX_PICKS,
    Airframe,
    route_day,
    tour_length,
)
from pasture.registry import UnknownMethodError, get_router

LAUNCH = np.array([0.0, 0.0])


def test_a_square_is_flown_round_its_perimeter():
    square = np.array([[10.0, 0.0], [0.0, 10.0], [10.0, 10.0]])      # launch at a corner
    for name in ("pyvrp", "ortools", "exact", "nearest_neighbour"):
        order = get_router(name)(square, LAUNCH)
        assert sorted(order) == [0, 1, 2]
        assert tour_length(square, LAUNCH, order) == pytest.approx(40.0)


@pytest.mark.parametrize("router", ["pyvrp", "ortools"])
@pytest.mark.parametrize("seed", range(12))
def test_the_solvers_find_the_brute_force_optimum_on_small_instances(seed, router):
    rng = np.random.default_rng(seed)
    picks = rng.uniform(0.0, 100.0, (int(rng.integers(3, EXACT_MAX_PICKS + 1)), 2))
    launch = rng.uniform(0.0, 100.0, 2)
    best = tour_length(picks, launch, get_router("exact")(picks, launch))
    solved = get_router(router)(picks, launch)
    assert sorted(solved) == list(range(len(picks)))
    assert tour_length(picks, launch, solved) == pytest.approx(best, rel=1e-6)
    assert get_router(router)(picks, launch) == solved               # the same tour again


@pytest.mark.parametrize("router", ["pyvrp", "ortools"])
def test_a_single_pick_or_none_needs_no_solver(router):
    assert get_router(router)(np.array([[3.0, 4.0]]), LAUNCH) == [0]
    assert get_router(router)(np.empty((0, 2)), LAUNCH) == []


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 50), st.floats(0, 50)), min_size=1, max_size=7))
def test_a_nearest_neighbour_tour_is_never_shorter_than_the_optimum(points):
    picks = np.array(points)
    best = tour_length(picks, LAUNCH, get_router("exact")(picks, LAUNCH))
    greedy = tour_length(picks, LAUNCH, get_router("nearest_neighbour")(picks, LAUNCH))
    assert greedy >= best - 1e-9


def test_every_tour_fits_its_battery_dropping_the_lowest_gains_first():
    rng = np.random.default_rng(3)
    picks = rng.uniform(0.0, 100.0, (12, 2))
    gains = rng.uniform(1.0, 10.0, 12)
    router = get_router("ortools")
    full = route_day(picks, gains, Airframe(5.0, 10.0, 1e6, (0.0, 0.0)), router)
    assert full.dropped == () and sorted(full.order) == list(range(12))
    assert full.duration_s == pytest.approx(full.length_m / 5.0 + 12 * 10.0)
    for battery in (400.0, 250.0, 150.0, 60.0):
        tour = route_day(picks, gains, Airframe(5.0, 10.0, battery, (0.0, 0.0)), router)
        assert tour.duration_s <= battery
        assert sorted(tour.order + tour.dropped) == list(range(12))
        if tour.dropped:                          # every dropped gain <= every kept gain
            assert max(gains[list(tour.dropped)]) <= min(gains[list(tour.order)], default=np.inf)
            assert list(tour.dropped) == sorted(tour.dropped, key=lambda pick: gains[pick])
    # a slower airframe with the same battery flies no more picks
    fast = route_day(picks, gains, Airframe(8.0, 10.0, 250.0, (0.0, 0.0)), router)
    slow = route_day(picks, gains, Airframe(2.0, 10.0, 250.0, (0.0, 0.0)), router)
    assert len(slow.order) <= len(fast.order) and len(slow.dropped) > 0


def test_a_battery_too_small_for_any_pick_drops_them_all():
    tour = route_day(np.array([[50.0, 0.0]]), np.array([1.0]), Airframe(1.0, 0.0, 10.0,
                                                                          (0.0, 0.0)),
                     get_router("nearest_neighbour"))
    assert tour.order == () and tour.dropped == (0,) and tour.duration_s == 0.0


def test_bad_routing_inputs_are_named():
    with pytest.raises(UnknownMethodError, match="unknown router 'tsp'; known: pyvrp, ortools"):
        get_router("tsp")
    with pytest.raises(ValueError, match="at most 8 picks, got 9"):
        get_router("exact")(np.zeros((9, 2)), LAUNCH)
    with pytest.raises(ValueError, match="3 picks but 2 gains"):
        route_day(np.zeros((3, 2)), np.ones(2), Airframe(1.0, 0.0, 1.0, (0.0, 0.0)),
                  get_router("exact"))
    with pytest.raises(ValueError, match="speed > 0"):
        Airframe(0.0, 1.0, 10.0, (0.0, 0.0))


def test_a_failing_solver_hands_the_tour_to_the_fallback_and_says_why():
    from pasture.planning.routing import RoutingError, plan_tours

    def unavailable(points, launch):
        raise RoutingError("the solver is down")

    picks = np.array([[10.0, 0.0], [0.0, 10.0], [10.0, 10.0], [2.0, 3.0]])
    airframe = Airframe(5.0, 1.0, 1e6, (0.0, 0.0))
    with pytest.raises(RoutingError, match="the solver is down"):
        route_day(picks, np.ones(4), airframe, unavailable)
    tour = route_day(picks, np.ones(4), airframe, unavailable, get_router("nearest_neighbour"))
    assert tour.fallback == "the solver is down"
    assert list(tour.order) == get_router("nearest_neighbour")(picks, LAUNCH)
    assert route_day(picks, np.ones(4), airframe, get_router("pyvrp"),
                     get_router("nearest_neighbour")).fallback is None
    tours = plan_tours(np.array(["d1", "d1", "d2"]), np.array([0, 0, 1]), picks[:3],
                       lambda _robot: airframe, unavailable, get_router("nearest_neighbour"))
    assert [t.fallback for t in tours] == ["the solver is down"] * 2
