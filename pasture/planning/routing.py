"""A robot's picks of one day as a flyable tour: from its launch point to every pick, hovering
at each to measure, and back, within its battery (flight-time) limit.

A router (`get_router`) orders a set of points into the shortest closed tour from the launch
point:
- `pyvrp` (the default): PyVRP's iterated local search for a fixed number of iterations from a
  fixed seed, so the same picks give the same tour. Chosen over OR-Tools on `bench/routing.py`:
  both found the brute-force optimum of every 8-pick tour tried, PyVRP in a fifth of the time
  or less (a day of 64 picks for 8 robots: 0.03-0.06 s against 0.26-0.30 s), and on single
  tours of 16 to 64 picks it was 6 to 9 times faster and as short or shorter on 14 of 15;
- `ortools`: OR-Tools' routing solver (cheapest-arc start, then guided local search for a fixed
  number of solutions);
- `nearest_neighbour`: always fly to the closest unvisited pick. No solver needed, and never
  shorter than the optimum: the fallback where a solver fails, if one is asked for (each tour
  it flies says so and why);
- `exact`: every order tried (up to `EXACT_MAX_PICKS` picks), the reference the others are
  tested against.

`route_day` keeps the tour within the battery: while it is too long it drops the pick with the
lowest gain and routes again, and it reports what it dropped.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np


#: Largest tour the `exact` router enumerates (8! = 40320 orders).
EXACT_MAX_PICKS = 8
#: Solutions OR-Tools' guided local search visits before it stops (a count, not a time limit,
#: so the result does not depend on the machine's speed).
ORTOOLS_SOLUTIONS = 40
#: Iterations of PyVRP's search (a count, for the same reason).
PYVRP_ITERATIONS = 200

Router = Callable[[np.ndarray, np.ndarray], list[int]]


class RoutingError(RuntimeError):
    """A solver that is not installed or found no tour: what a fallback router takes over."""


@dataclass(frozen=True)
class Airframe:
    """One robot's flight: cruise speed, hover per measurement, battery and launch point."""

    speed_m_s: float
    hover_s: float
    battery_s: float
    launch_m: tuple[float, float]     # field metres (x along rows, y along columns)

    def __post_init__(self) -> None:
        if self.speed_m_s <= 0 or self.hover_s < 0 or self.battery_s <= 0:
            raise ValueError(f"an airframe needs speed > 0, hover >= 0 and battery > 0; got "
                             f"{self.speed_m_s}, {self.hover_s}, {self.battery_s}")

    def duration_s(self, length_m: float, measurements: int) -> float:
        return length_m / self.speed_m_s + measurements * self.hover_s


@dataclass(frozen=True)
class Tour:
    """A robot's flight: `order` indexes the day's picks given to `route_day`."""

    order: tuple[int, ...]
    length_m: float
    duration_s: float
    dropped: tuple[int, ...]          # picks left out to fit the battery, first dropped first
    fallback: str | None = None       # why the fallback router flew it (None: the router did)


def tour_length(points_m: np.ndarray, launch_m: np.ndarray, order: Sequence[int]) -> float:
    """Length (m) of launch -> points in `order` -> launch."""
    path = np.vstack([launch_m, np.asarray(points_m, np.float64)[list(order)], launch_m])
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def nearest_neighbour(points_m: np.ndarray, launch_m: np.ndarray) -> list[int]:
    """Closest unvisited pick next, from the launch point (ties: the lower index)."""
    left = list(range(len(points_m)))
    here, order = np.asarray(launch_m, np.float64), []
    while left:
        distances = np.linalg.norm(points_m[left] - here, axis=1)
        chosen = left.pop(int(np.argmin(distances)))
        order.append(chosen)
        here = points_m[chosen]
    return order


def exact(points_m: np.ndarray, launch_m: np.ndarray) -> list[int]:
    """The shortest order by enumeration (first of equals in lexicographic order)."""
    if len(points_m) > EXACT_MAX_PICKS:
        raise ValueError(f"the exact router tries every order of at most {EXACT_MAX_PICKS} "
                         f"picks, got {len(points_m)}")
    return list(min(itertools.permutations(range(len(points_m))),
                    key=lambda order: tour_length(points_m, launch_m, order)))


def millimetre_distances(points_m: np.ndarray, launch_m: np.ndarray) -> np.ndarray:
    """Whole millimetres between the launch (node 0) and the picks (nodes 1..P): the solvers
    take integer costs."""
    nodes = np.vstack([launch_m, points_m])
    return np.rint(np.linalg.norm(nodes[:, None] - nodes[None], axis=2) * 1000.0
                   ).astype(np.int64)


def ortools(points_m: np.ndarray, launch_m: np.ndarray) -> list[int]:
    """OR-Tools' routing solver on millimetre-rounded distances, one vehicle from the launch."""
    try:
        from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    except ImportError:
        raise RoutingError("the ortools router needs the `ortools` package (pip install "
                           "ortools)") from None
    if len(points_m) < 2:
        return list(range(len(points_m)))
    distance = millimetre_distances(points_m, launch_m)
    manager = pywrapcp.RoutingIndexManager(len(distance), 1, 0)
    model = pywrapcp.RoutingModel(manager)

    def cost(from_index: int, to_index: int) -> int:
        return int(distance[manager.IndexToNode(from_index), manager.IndexToNode(to_index)])

    model.SetArcCostEvaluatorOfAllVehicles(model.RegisterTransitCallback(cost))
    search = pywrapcp.DefaultRoutingSearchParameters()
    search.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    search.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
    search.solution_limit = ORTOOLS_SOLUTIONS
    solution = model.SolveWithParameters(search)
    if solution is None:
        raise RoutingError(f"OR-Tools found no tour of {len(points_m)} picks")
    order, index = [], model.Start(0)
    while not model.IsEnd(index):
        node = manager.IndexToNode(index)
        if node:
            order.append(node - 1)
        index = solution.Value(model.NextVar(index))
    return order


def pyvrp(points_m: np.ndarray, launch_m: np.ndarray) -> list[int]:
    """PyVRP's iterated local search on millimetre-rounded distances, one vehicle from the
    launch, for `PYVRP_ITERATIONS` iterations from seed 0."""
    try:
        from pyvrp import Model
        from pyvrp.stop import MaxIterations
    except ImportError:
        raise RoutingError("the pyvrp router needs the `pyvrp` package (pip install "
                           "pyvrp)") from None
    if len(points_m) < 2:
        return list(range(len(points_m)))
    distance = millimetre_distances(points_m, launch_m)
    model = Model()
    nodes = np.vstack([launch_m, points_m])
    locations = [model.add_location(x=float(x), y=float(y)) for x, y in nodes]
    model.add_depot(locations[0])
    for location in locations[1:]:
        model.add_client(location)
    model.add_vehicle_type(num_available=1)
    for i, start in enumerate(locations):
        for j, end in enumerate(locations):
            if i != j:
                model.add_edge(start, end, distance=int(distance[i, j]))
    result = model.solve(stop=MaxIterations(PYVRP_ITERATIONS), seed=0, display=False)
    if not result.is_feasible():
        raise RoutingError(f"PyVRP found no feasible tour of {len(points_m)} picks")
    return [visit.idx for visit in result.best.routes()[0].schedule() if visit.is_client()]


def route_day(points_m: np.ndarray, gains: np.ndarray, airframe: Airframe,
              router: Router, fallback: Router | None = None) -> Tour:
    """The tour of one robot's picks (`points_m` (P, 2), their `gains` (P,)) within its
    battery: picks are dropped lowest gain first (of equal gains, the later pick) until the
    routed tour fits. Where the router fails (`RoutingError`), `fallback` routes the tour and
    the tour says why; without one the error stands."""
    points_m = np.asarray(points_m, np.float64).reshape(-1, 2)
    gains = np.asarray(gains, np.float64)
    if len(gains) != len(points_m):
        raise ValueError(f"{len(points_m)} picks but {len(gains)} gains")
    launch = np.asarray(airframe.launch_m, np.float64)
    kept = list(range(len(points_m)))
    dropped: list[int] = []
    reason = None
    while True:
        try:
            local = router(points_m[kept], launch)
        except RoutingError as error:
            if fallback is None:
                raise
            router, reason = fallback, str(error)
            local = router(points_m[kept], launch)
        order = tuple(kept[k] for k in local)
        length = tour_length(points_m, launch, order)
        duration = airframe.duration_s(length, len(order))
        if duration <= airframe.battery_s or not kept:
            return Tour(order, length, duration, tuple(dropped), reason)
        weakest = min(kept, key=lambda pick: (gains[pick], -pick))
        kept.remove(weakest)
        dropped.append(weakest)


@dataclass(frozen=True)
class DayTour:
    """One robot's tour on one date: `picks` index the plan's rows in flight order."""

    date: str
    robot: int
    picks: tuple[int, ...]
    dropped: tuple[int, ...]
    length_m: float
    duration_s: float
    fallback: str | None = None


def plan_tours(dates: np.ndarray, robots: np.ndarray, points_m: np.ndarray,
               airframes: Callable[[int], Airframe], router: Router,
               fallback: Router | None = None) -> list[DayTour]:
    """Every robot's tour on every date of a plan whose rows (picks, in the order the policy
    chose them) have a date, a robot and a point in plot metres. A policy chooses its best
    picks first, so a pick's gain is taken from its place in the plan: a battery that cannot
    fly them all drops the last chosen."""
    dates, robots = np.asarray(dates), np.asarray(robots, np.int64)
    points_m = np.asarray(points_m, np.float64).reshape(-1, 2)
    tours = []
    for date, robot in sorted({(str(d), int(r)) for d, r in zip(dates, robots, strict=True)}):
        rows = np.flatnonzero((dates.astype(str) == date) & (robots == robot))
        tour = route_day(points_m[rows], -rows.astype(np.float64), airframes(robot), router,
                         fallback)
        tours.append(DayTour(date, robot, tuple(int(rows[k]) for k in tour.order),
                             tuple(int(rows[k]) for k in tour.dropped), tour.length_m,
                             tour.duration_s, tour.fallback))
    return tours


def flown_picks(count: int, tours: Sequence[DayTour]) -> np.ndarray:
    """Whether each of a plan's `count` rows is flown: in a tour, not dropped for a battery."""
    flown = np.zeros(count, bool)
    for tour in tours:
        flown[list(tour.picks)] = True
    return flown
