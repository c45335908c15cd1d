"""The paper's Algorithm 1 with exact marginal gains, lazy evaluation where the objective is
submodular, and a brute force that gives the optimum of tiny instances."""

from __future__ import annotations

import collections
import itertools
from dataclasses import dataclass

import numpy as np

from pasture.planning.objectives import Objective, break_tie, dense_choice, tie_threshold
from pasture.planning.problem import Feasibility, Instance, Plan, PlanningError


@dataclass(frozen=True)
class GreedyResult:
    plan: Plan
    gains: np.ndarray       # the marginal gain of each pick when it was made


def greedy(instance: Instance, objective: Objective, lazy: bool = False,
           fill_budget: bool = True) -> GreedyResult:
    """Pick the feasible element of largest exact marginal gain until the budget is spent
    (`fill_budget`, Algorithm 1) or no pick gains anything. Ties go to the larger variance.
    By default every candidate's exact gain is kept up to date (vectorised); `lazy`
    re-evaluates only the best stale bound instead, which is exact only for a submodular
    objective, so asking for it on another is an error."""
    if lazy and not objective.submodular:
        raise PlanningError(f"lazy evaluation needs a submodular objective; {objective.name!r} "
                            "is not")
    feasibility = Feasibility(instance, objective.robot_order(instance))
    state = objective.state(instance)
    picks, gains = [], []
    if lazy:
        _lazy_picks(instance, objective, state, feasibility, picks, gains, fill_budget)
    else:
        variance = np.asarray(instance.variance_mm2)
        choose = getattr(state, "choose", None)
        while True:
            open_days = feasibility.open_days()
            if not open_days.any():
                break
            if choose is not None:
                choice = choose(feasibility, open_days)
            else:
                choice = dense_choice(state, feasibility, open_days, variance)
            if choice is None or (not fill_budget and choice.gain <= 0):
                break
            day, row, col = np.unravel_index(choice.flat, instance.shape)
            robot = feasibility.take(int(day), choice.from_back)
            state.add(int(day), int(row), int(col), robot)
            picks.append((int(day), int(row), int(col), robot))
            gains.append(choice.gain)
    return GreedyResult(Plan.of(picks), np.array(gains))


LAZY_BATCH = 2048


def _lazy_picks(instance: Instance, objective: Objective, state, feasibility: Feasibility, picks: list,
                gains: list, fill_budget: bool) -> None:
    """Lazy greedy: a stale gain bounds the current one from above (submodularity, and a
    day's next robot is never better than the one the bound was computed with). The
    `LAZY_BATCH` best stale bounds are refreshed at once (`state.gains_of`, vectorised) until
    no stale bound reaches the tie threshold of the best exact gain; the pick is then the dense
    greedy's: the best exact gain, ties (`tie_threshold`) to the larger variance, then to the
    first index. A candidate is a cell and day with its day's next robot, so a picked one
    keeps its refreshed gain as the bound for the next robot. Bounds are one array, so each
    round is a few vectorised passes over the candidates."""
    initial, _ = state.gains(feasibility)
    shape = initial.shape
    bounds = initial.ravel().astype(np.float64)
    exact = np.ones(bounds.shape, dtype=bool)      # refreshed since the last pick
    variance = np.asarray(instance.variance_mm2, np.float64).ravel()
    day_of = np.repeat(np.arange(shape[0]), shape[1] * shape[2])
    noise = instance.robots.noise_mm
    while True:
        open_days = feasibility.open_days()
        if not open_days.any():
            break
        bounds[~open_days[day_of]] = -np.inf     # closed days never reopen
        known = np.where(exact, bounds, -np.inf)
        best = float(known.max())
        stale = np.where(exact, -np.inf, bounds)
        if not np.isfinite(best) or float(stale.max()) >= tie_threshold(best):
            size = min(LAZY_BATCH, int(np.count_nonzero(stale > -np.inf)))
            if size == 0:
                break
            batch = np.argpartition(-stale, size - 1)[:size]
            days, rows, cols = np.unravel_index(batch, shape)
            next_robot = np.array([feasibility.next_robot(t) for t in range(shape[0])],
                                  np.int64)
            bounds[batch] = np.asarray(state.gains_of(days, rows, cols, noise[next_robot[days]]),
                                       np.float64)
            exact[batch] = True
            continue
        ties = np.flatnonzero(known >= tie_threshold(best))
        flat = break_tie(ties, variance)
        gain = float(bounds[flat])
        if not fill_budget and gain <= 0:
            break
        day, row, col = (int(index) for index in np.unravel_index(flat, shape))
        robot = feasibility.next_robot(day)
        feasibility.add(day, robot)
        state.add(day, row, col, robot)
        picks.append((day, row, col, robot))
        gains.append(gain)
        exact[:] = False


def brute_force(instance: Instance, objective: Objective) -> tuple[Plan, float]:
    """The best feasible plan by enumeration over the explicit ground set (days x cells x
    robots): for instances of a few dozen elements only. A robot with room for several picks a
    day may measure one cell twice that day (as two robots may), so elements may repeat up to
    its picks a day."""
    days, rows, cols = instance.shape
    elements = list(itertools.product(range(days), range(rows), range(cols),
                                      range(len(instance.robots))))
    if len(elements) > 40:
        raise PlanningError(f"brute force over {len(elements)} elements is too large")
    budget, capacity = instance.budget, instance.robots.capacity
    most = budget.per_day * budget.days
    best_plan, best_value = Plan.of([]), objective.value(instance, Plan.of([]))
    for size in range(1, most + 1):
        for subset in itertools.combinations_with_replacement(elements, size):
            day = np.array([e[0] for e in subset])
            per_day = np.bincount(day, minlength=days)
            if per_day.max() > budget.per_day or (per_day > 0).sum() > budget.days:
                continue
            tours = collections.Counter((e[0], e[3]) for e in subset)
            if any(count > capacity[robot] for (_, robot), count in tours.items()):
                continue
            plan = Plan.of(list(subset))
            value = objective.value(instance, plan)
            if value > best_value:
                best_plan, best_value = plan, value
    return best_plan, best_value
