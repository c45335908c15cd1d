"""Deployment policies by name (`pasture.registry.get_policy`): each maps an instance, an
objective (for its preferred robot order, and for the intermittent ones the set function they
maximise) and a random generator to a feasible plan. Robots are handed out through the same
oracle for all. A registered policy names the objective it plans with, so
`intermittent_submodular` is the same greedy as `intermittent` on `variance_reduction`, and
`mutual_information` the lazy greedy on the GP prior's mutual information."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pasture.planning.greedy import greedy
from pasture.planning.objectives import Objective
from pasture.planning.problem import Feasibility, Instance, Plan
from pasture.registry import POLICY_OBJECTIVES


def evenly_spaced_days(horizon: int, days: int) -> np.ndarray:
    """`days` distinct day indices spread evenly from the first to the last day."""
    if days == 1:
        return np.array([0])
    return np.unique(np.round(np.linspace(0, horizon - 1, days)).astype(np.int64))


def lattice(rows: int, cols: int, count: int) -> np.ndarray:
    """Cell centres of the floor(sqrt(count)) x floor(sqrt(count)) lattice over the field,
    (k, 2) rows and columns: the paper's fixed pattern for l_t = 4, 9, ..., 64."""
    side = max(1, int(np.floor(np.sqrt(count))))
    r = ((np.arange(side) + 0.5) * rows / side).astype(np.int64)
    c = ((np.arange(side) + 0.5) * cols / side).astype(np.int64)
    return np.stack(np.meshgrid(r, c, indexing="ij"), axis=-1).reshape(-1, 2)


def _assign(instance: Instance, objective: Objective, picks: list[tuple[int, int, int]]) -> Plan:
    feasibility = Feasibility(instance, objective.robot_order(instance))
    return Plan.of([(d, r, c, feasibility.take(d)) for d, r, c in picks])


def intermittent(instance: Instance, objective: Objective, rng: np.random.Generator) -> Plan:
    return greedy(instance, objective).plan


def lazy_intermittent(instance: Instance, objective: Objective,
                      rng: np.random.Generator) -> Plan:
    """The same greedy with lazy evaluation: exact for a submodular objective, and the only
    way an objective whose gains are costly to refresh everywhere (MI) plans a full grid."""
    return greedy(instance, objective, lazy=True).plan


def heuristic(instance: Instance, objective: Objective, rng: np.random.Generator) -> Plan:
    """Fixed interval days and a fixed lattice of locations, as a person would monitor."""
    horizon, rows, cols = instance.shape
    budget = instance.budget
    cells = lattice(rows, cols, budget.per_day)
    return _assign(instance, objective, [(int(d), int(r), int(c))
                                         for d in evenly_spaced_days(horizon, budget.days)
                                         for r, c in cells])


def random_policy(instance: Instance, objective: Objective, rng: np.random.Generator) -> Plan:
    """Random distinct days, random distinct cells on each."""
    horizon, rows, cols = instance.shape
    budget = instance.budget
    days = np.sort(rng.choice(horizon, size=budget.days, replace=False))
    picks = []
    for day in days:
        for flat in rng.choice(rows * cols, size=min(budget.per_day, rows * cols),
                               replace=False):
            picks.append((int(day), int(flat // cols), int(flat % cols)))
    return _assign(instance, objective, picks)


def lawnmower(instance: Instance, objective: Objective, rng: np.random.Generator) -> Plan:
    """One boustrophedon sweep over a lattice of all the budget's picks, continued from day to
    day: fixed-interval days, each taking the next `per_day` points of the sweep."""
    horizon, rows, cols = instance.shape
    budget = instance.budget
    days = evenly_spaced_days(horizon, budget.days)
    total = budget.per_day * len(days)
    side_r = max(1, int(np.ceil(np.sqrt(total * rows / cols))))
    side_c = max(1, int(np.ceil(total / side_r)))
    r = ((np.arange(side_r) + 0.5) * rows / side_r).astype(np.int64)
    c = ((np.arange(side_c) + 0.5) * cols / side_c).astype(np.int64)
    sweep = [(int(ri), int(ci)) for k, ri in enumerate(r) for ci in (c if k % 2 == 0 else c[::-1])]
    picks = [(int(days[i // budget.per_day]), *sweep[i]) for i in range(total)]
    return _assign(instance, objective, picks)


PlanFunction = Callable[[Instance, Objective, np.random.Generator], Plan]


@dataclass(frozen=True)
class Policy:
    """A planning function and the objective (by name) it plans with: it maximises that
    objective, or only takes its robot order from it."""

    plan: PlanFunction
    objective: str
    maximises: bool = False


INTERMITTENT = Policy(intermittent, POLICY_OBJECTIVES["intermittent"], maximises=True)
INTERMITTENT_SUBMODULAR = Policy(intermittent, POLICY_OBJECTIVES["intermittent_submodular"],
                                 maximises=True)
MUTUAL_INFORMATION = Policy(lazy_intermittent, POLICY_OBJECTIVES["mutual_information"],
                            maximises=True)
HEURISTIC = Policy(heuristic, POLICY_OBJECTIVES["heuristic"])
RANDOM = Policy(random_policy, POLICY_OBJECTIVES["random"])
LAWNMOWER = Policy(lawnmower, POLICY_OBJECTIVES["lawnmower"])
