"""Routing speed and quality: a day of 64 picks for 8 robots (8 picks each, on a 100 m x 100 m
paddock, launch at a corner), routed by OR-Tools and, as the baselines in the same process, by
nearest neighbour and by PyVRP (the default router); the tour lengths against the brute-force
optimum (`exact`, 8 picks).

Prints the seconds per day for each router and each one's mean and worst gap to the optimum
over `--days` random days; its last line is one JSON object of these figures.
Run: `python bench/routing.py [--days 10]`.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from pasture.planning.routing import Airframe, route_day, tour_length

from pasture.registry import get_router

ROBOTS, PICKS_PER_ROBOT, SIDE_M = 8, 8, 100.0
LONG_TOUR_PICKS, LONG_TOURS = (16, 32, 64), 5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--days", type=int, default=10, help="random days routed")
    arguments = parser.parse_args()
    rng = np.random.default_rng(0)
    airframe = Airframe(speed_m_s=5.0, hover_s=10.0, battery_s=1e6, launch_m=(0.0, 0.0))
    launch = np.asarray(airframe.launch_m)
    routers = {name: get_router(name) for name in ("ortools", "nearest_neighbour", "pyvrp")}
    seconds: dict[str, list[float]] = {name: [] for name in routers}
    gaps: dict[str, list[float]] = {name: [] for name in routers}
    for _ in range(arguments.days):
        day = rng.uniform(0.0, SIDE_M, (ROBOTS, PICKS_PER_ROBOT, 2))
        gains = np.ones(PICKS_PER_ROBOT)
        optimum = [tour_length(picks, launch, get_router("exact")(picks, launch))
                   for picks in day]
        for name, router in routers.items():
            started = time.perf_counter()
            tours = [route_day(picks, gains, airframe, router) for picks in day]
            seconds[name].append(time.perf_counter() - started)
            gaps[name].extend(tour.length_m / best - 1.0 for tour, best in zip(tours, optimum,
                                                                               strict=True))
    figures = {name: {"seconds_per_day": round(float(np.median(seconds[name])), 4),
                      "mean_gap": round(float(np.mean(gaps[name])), 5),
                      "worst_gap": round(float(np.max(gaps[name])), 5)} for name in seconds}
    for name, entry in figures.items():
        print(f"{name}: {entry['seconds_per_day']:.3f} s a day of {ROBOTS * PICKS_PER_ROBOT} "
              f"picks for {ROBOTS} robots; gap to the optimum mean {entry['mean_gap']:.2%}, "
              f"worst {entry['worst_gap']:.2%}")
    for baseline in ("nearest_neighbour", "pyvrp"):
        ratio = figures["ortools"]["seconds_per_day"] / figures[baseline]["seconds_per_day"]
        print(f"ortools takes x{ratio:.2f} the {baseline} time")
    figures["long_tours"] = long_tours(routers, launch)
    print(json.dumps(figures | {"days": arguments.days}))


def long_tours(routers: dict, launch: np.ndarray) -> dict[str, dict[str, float]]:
    """The two solvers on single tours too long to solve exactly (`LONG_TOURS` random tours of
    each size): seconds a tour and how often PyVRP's is as short as OR-Tools' or shorter."""
    figures = {}
    for size in LONG_TOUR_PICKS:
        seconds = {"ortools": 0.0, "pyvrp": 0.0}
        lengths: dict[str, list[float]] = {"ortools": [], "pyvrp": []}
        for seed in range(LONG_TOURS):
            picks = np.random.default_rng(seed).uniform(0.0, SIDE_M, (size, 2))
            for name in seconds:
                started = time.perf_counter()
                order = routers[name](picks, launch)
                seconds[name] += (time.perf_counter() - started) / LONG_TOURS
                lengths[name].append(tour_length(picks, launch, order))
        as_short = int(np.sum(np.array(lengths["pyvrp"]) <= np.array(lengths["ortools"]) + 1e-6))
        figures[str(size)] = {"ortools_s": round(seconds["ortools"], 4),
                              "pyvrp_s": round(seconds["pyvrp"], 4),
                              "pyvrp_as_short": as_short}
        print(f"a tour of {size} picks: ortools {seconds['ortools']:.3f} s, pyvrp "
              f"{seconds['pyvrp']:.3f} s (x{seconds['ortools'] / seconds['pyvrp']:.1f}); pyvrp "
              f"as short or shorter on {as_short} of {LONG_TOURS}")
    return figures


if __name__ == "__main__":
    main()
