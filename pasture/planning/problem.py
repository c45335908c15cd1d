"""A deployment instance, a plan, and the feasibility oracle shared by every policy.

The ground set is V = locations x robots x days of the horizon: element (t, row, col, r) is
"robot r measures cell (row, col) on day t". Constraints: at most `per_day` picks on a day, picks
on at most `days` distinct days, and each robot flies at most once a day. There are at least
`per_day` robots, so the robot rule decides who flies, never how many.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class PlanningError(ValueError):
    """An instance or a plan that cannot be planned or is infeasible."""


@dataclass(frozen=True)
class Robots:
    """A heterogeneous team: per robot a sensing noise (mm, standard deviation) and a cost
    weight (the paper's random per-robot weights; 1 is an average robot)."""

    noise_mm: np.ndarray
    cost: np.ndarray

    def __post_init__(self) -> None:
        noise, cost = np.asarray(self.noise_mm, float), np.asarray(self.cost, float)
        if noise.ndim != 1 or noise.shape != cost.shape or len(noise) == 0:
            raise PlanningError(f"robots: noise_mm and cost must be equal-length 1-D arrays, "
                                f"got {noise.shape} and {cost.shape}")
        if not (np.isfinite(noise).all() and (noise >= 0).all()):
            raise PlanningError("robots: noise_mm must be finite and >= 0")
        if not (np.isfinite(cost).all() and (cost > 0).all()):
            raise PlanningError("robots: cost weights must be finite and > 0")

    def __len__(self) -> int:
        return len(self.noise_mm)


@dataclass(frozen=True)
class Budget:
    per_day: int        # l_t: picks on one day at most
    days: int           # l: deployment days at most

    def __post_init__(self) -> None:
        if self.per_day < 1 or self.days < 1:
            raise PlanningError(f"budget: per_day ({self.per_day}) and days ({self.days}) must "
                                "both be at least 1")


@dataclass(frozen=True)
class Instance:
    """What a policy plans from: the predicted mean and variance (mm, mm^2) over the horizon's
    days (T, M, N), the team, the budget and the cell size (m)."""

    mean_mm: np.ndarray
    variance_mm2: np.ndarray
    robots: Robots
    budget: Budget
    cell_m: float

    def __post_init__(self) -> None:
        variance = np.asarray(self.variance_mm2)
        if variance.ndim != 3 or variance.size == 0:
            raise PlanningError(f"variance maps: expected (days, rows, cols), got {variance.shape}")
        if np.shape(self.mean_mm) != variance.shape:
            raise PlanningError(f"mean maps {np.shape(self.mean_mm)} and variance maps "
                                f"{variance.shape} differ in shape")
        bad = ~np.isfinite(variance)
        if bad.any():
            raise PlanningError(f"variance maps: {int(bad.sum())} values are NaN or infinite")
        bad_mean = ~np.isfinite(np.asarray(self.mean_mm))
        if bad_mean.any():
            raise PlanningError(f"mean maps: {int(bad_mean.sum())} values are NaN or infinite "
                                f"(first at day, row, col "
                                f"{tuple(int(i) for i in np.argwhere(bad_mean)[0])})")
        if (variance < 0).any():
            raise PlanningError(f"variance maps: {int((variance < 0).sum())} values are "
                                f"negative (min {variance.min():g})")
        if self.budget.days > variance.shape[0]:
            raise PlanningError(f"budget: {self.budget.days} deployment days but the horizon "
                                f"has only {variance.shape[0]}")
        if len(self.robots) < self.budget.per_day:
            raise PlanningError(f"budget: {self.budget.per_day} picks a day need at least as "
                                f"many robots, the team has {len(self.robots)}")
        if self.cell_m <= 0:
            raise PlanningError(f"cell size must be positive, got {self.cell_m}")

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(np.shape(self.variance_mm2))


@dataclass(frozen=True)
class Plan:
    """Picks in the order chosen: day index in the horizon, cell row, cell column, robot."""

    day: np.ndarray
    row: np.ndarray
    col: np.ndarray
    robot: np.ndarray

    def __len__(self) -> int:
        return len(self.day)

    @classmethod
    def of(cls, picks: list[tuple[int, int, int, int]]) -> Plan:
        array = np.asarray(picks, dtype=np.int64).reshape(-1, 4)
        return cls(*(array[:, k].copy() for k in range(4)))


@dataclass
class Feasibility:
    """The constraint oracle, built up pick by pick. Robots are handed out per day in
    `robot_order` (an objective's preference), from the front or, where an objective prefers
    it, from the back, so a day's free robots stay a contiguous run of that order."""

    instance: Instance
    robot_order: np.ndarray
    counts: np.ndarray = field(init=False)
    front: np.ndarray = field(init=False)
    back: np.ndarray = field(init=False)
    used: set = field(init=False)

    def __post_init__(self) -> None:
        days = self.instance.shape[0]
        self.counts = np.zeros(days, dtype=np.int64)
        self.front = np.zeros(days, dtype=np.int64)
        self.back = np.full(days, len(self.robot_order) - 1, dtype=np.int64)
        self.used = set()

    @property
    def days_used(self) -> int:
        return int((self.counts > 0).sum())

    def open_days(self) -> np.ndarray:
        """Whether one more pick may go on each day."""
        budget = self.instance.budget
        open_ = self.counts < budget.per_day
        if self.days_used >= budget.days:
            open_ &= self.counts > 0
        return open_

    def can_add(self, day: int, robot: int) -> bool:
        return bool(self.open_days()[day]) and (day, robot) not in self.used

    def next_robot(self, day: int, from_back: bool = False) -> int:
        """The day's next free robot in order (from the back: the last). A day with no free
        robot is full, so what this returns for it is never flown."""
        position = self.back[day] if from_back else self.front[day]
        return int(self.robot_order[min(max(position, 0), len(self.robot_order) - 1)])

    def add(self, day: int, robot: int) -> None:
        if not self.can_add(day, robot):
            raise PlanningError(f"pick on day {day} by robot {robot} breaks the budget or the "
                                "once-a-day rule")
        self.counts[day] += 1
        self.used.add((day, robot))
        order = self.robot_order
        while self.front[day] <= self.back[day] and (day, int(order[self.front[day]])) in self.used:
            self.front[day] += 1
        while self.back[day] >= self.front[day] and (day, int(order[self.back[day]])) in self.used:
            self.back[day] -= 1

    def take(self, day: int, from_back: bool = False) -> int:
        """Add a pick on `day` by its next robot; returns the robot."""
        robot = self.next_robot(day, from_back)
        self.add(day, robot)
        return robot


def replay(state, plan: Plan):
    """Add every pick of `plan`, in order, to an objective's gain state (`add`); returns the
    state, so `replay(objective.state(instance), plan).value()` is the plan's value."""
    for pick in zip(plan.day, plan.row, plan.col, plan.robot, strict=True):
        state.add(*(int(v) for v in pick))
    return state


def quietest_first(instance: Instance) -> np.ndarray:
    """Robots by measurement noise, lowest first: the order of the information objectives,
    whose gain grows with a robot's quality."""
    return np.argsort(instance.robots.noise_mm, kind="stable")


def check_plan(plan: Plan, instance: Instance) -> None:
    """Raise `PlanningError` unless every pick is inside the instance and the plan keeps every
    constraint (per-day budget, deployment days, robot once a day)."""
    days, rows, cols = instance.shape
    for name, values, limit in (("day", plan.day, days), ("row", plan.row, rows),
                                ("col", plan.col, cols), ("robot", plan.robot,
                                                          len(instance.robots))):
        if len(values) and (values.min() < 0 or values.max() >= limit):
            raise PlanningError(f"plan: a {name} index is outside 0..{limit - 1}")
    oracle = Feasibility(instance, np.arange(len(instance.robots)))
    for day, robot in zip(plan.day, plan.robot, strict=True):
        oracle.add(int(day), int(robot))
