"""Planning one deployment: a policy, chosen by name, on the horizon's forecast under a budget.
The one story told by `pasture plan`, the monitoring flow's plan step and the season's adaptive
schedule; each computes the forecast its own way and hands over its mean and spread."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pasture.planning.objectives import Objective
from pasture.planning.problem import Budget, Instance, Plan, Robots
from pasture.registry import get_policy


@dataclass(frozen=True)
class Deployment:
    """A plan with what it was planned on: routing its tours values them on both."""

    instance: Instance
    objective: Objective
    plan: Plan


def plan_deployment(mean_mm: np.ndarray, std_mm: np.ndarray, robots: Robots, budget: Budget,
                    cell_m: float, policy: str, objectives: Mapping[str, Objective],
                    rng: np.random.Generator) -> Deployment:
    """The plan of the policy registered as `policy` for the forecast's mean and spread (mm;
    days, rows, cols) with the objective it plans with (from `objectives`, by name). Raises
    `PlanningError` where the forecast, team and budget make no instance."""
    instance = Instance(mean_mm, std_mm**2, robots, budget, cell_m)
    chosen = get_policy(policy)
    objective = objectives[chosen.objective]
    return Deployment(instance, objective, chosen.plan(instance, objective, rng))
