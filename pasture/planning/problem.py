"""A deployment instance, a plan, and the feasibility oracle shared by every policy.

The ground set is V = locations x robots x days of the horizon: element (t, row, col, r) is
"robot r measures cell (row, col) on day t". Constraints: at most `per_day` picks on a day, picks
on at most `days` distinct days, and each robot measures at most its `picks_per_day` a day (one
tour: 1 for the paper's team, where every robot measures once). The team can always take a
day's `per_day` picks, so the robot rule decides who measures, never how many.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class PlanningError(ValueError):
    """An instance or a plan that cannot be planned or is infeasible."""


@dataclass(frozen=True)
class Robots:
    """A heterogeneous team: per robot a sensing noise (mm, standard deviation), a cost
    weight (the paper's random per-robot weights; 1 is an average robot) and how many picks it
    measures on one day's tour (None: one each, the paper's team)."""

    noise_mm: np.ndarray
    cost: np.ndarray
    picks_per_day: np.ndarray | None = None

    def __post_init__(self) -> None:
        noise, cost = np.asarray(self.noise_mm, float), np.asarray(self.cost, float)
        if noise.ndim != 1 or noise.shape != cost.shape or len(noise) == 0:
            raise PlanningError(f"robots: noise_mm and cost must be equal-length 1-D arrays, "
                                f"got {noise.shape} and {cost.shape}")
        if not (np.isfinite(noise).all() and (noise >= 0).all()):
            raise PlanningError("robots: noise_mm must be finite and >= 0")
        if not (np.isfinite(cost).all() and (cost > 0).all()):
            raise PlanningError("robots: cost weights must be finite and > 0")
        if self.picks_per_day is not None:
            capacity = np.asarray(self.picks_per_day)
            if capacity.shape != noise.shape:
                raise PlanningError(f"robots: picks_per_day must give one count per robot, got "
                                    f"{capacity.shape} for {len(noise)} robots")
            if not (np.issubdtype(capacity.dtype, np.integer) and (capacity >= 1).all()):
                raise PlanningError("robots: picks_per_day must be whole numbers >= 1")

    def __len__(self) -> int:
        return len(self.noise_mm)

    @property
    def capacity(self) -> np.ndarray:
        """Picks each robot may measure on one day."""
        if self.picks_per_day is None:
            return np.ones(len(self), np.int64)
        return np.asarray(self.picks_per_day, np.int64)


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
        if self.robots.capacity.sum() < self.budget.per_day:
            raise PlanningError(f"budget: {self.budget.per_day} picks a day need at least as "
                                f"many robots (or picks per robot), the team of "
                                f"{len(self.robots)} measures {self.robots.capacity.sum()}")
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

    def subset(self, keep: np.ndarray) -> Plan:
        """The picks where `keep` (one bool a pick) holds, in their order."""
        keep = np.asarray(keep, bool)
        return Plan(self.day[keep], self.row[keep], self.col[keep], self.robot[keep])


@dataclass
class Feasibility:
    """The constraint oracle, built up pick by pick. Robots are handed out per day in
    `robot_order` (an objective's preference), from the front or, where an objective prefers
    it, from the back, so a day's free robots stay a contiguous run of that order; a robot
    with room for more picks that day stays next in line until it is full."""

    instance: Instance
    robot_order: np.ndarray
    counts: np.ndarray = field(init=False)
    front: np.ndarray = field(init=False)
    back: np.ndarray = field(init=False)
    taken: dict[tuple[int, int], int] = field(init=False)
    capacity: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        days = self.instance.shape[0]
        self.counts = np.zeros(days, dtype=np.int64)
        self.front = np.zeros(days, dtype=np.int64)
        self.back = np.full(days, len(self.robot_order) - 1, dtype=np.int64)
        self.taken = {}
        self.capacity = self.instance.robots.capacity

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
        return bool(self.open_days()[day]) and not self._full(day, robot)

    def _full(self, day: int, robot: int) -> bool:
        return self.taken.get((day, robot), 0) >= self.capacity[robot]

    def next_robot(self, day: int, from_back: bool = False) -> int:
        """The day's next free robot in order (from the back: the last). A day with no free
        robot is full, so what this returns for it is never flown."""
        position = self.back[day] if from_back else self.front[day]
        return int(self.robot_order[min(max(position, 0), len(self.robot_order) - 1)])

    def add(self, day: int, robot: int) -> None:
        if not self.can_add(day, robot):
            raise PlanningError(f"pick on day {day} by robot {robot} breaks the budget or the "
                                f"robot's {self.capacity[robot]} picks a day")
        self.counts[day] += 1
        self.taken[day, robot] = self.taken.get((day, robot), 0) + 1
        order = self.robot_order
        while self.front[day] <= self.back[day] and self._full(day, int(order[self.front[day]])):
            self.front[day] += 1
        while self.back[day] >= self.front[day] and self._full(day, int(order[self.back[day]])):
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


def shared_picks(per_day: int, robots: int) -> int:
    """Picks a day each of `robots` must measure at most for the team to take `per_day`."""
    return -(-per_day // robots)


def quietest_first(instance: Instance) -> np.ndarray:
    """Robots by measurement noise, lowest first: the order of the information objectives,
    whose gain grows with a robot's quality."""
    return np.argsort(instance.robots.noise_mm, kind="stable")


def check_plan(plan: Plan, instance: Instance) -> None:
    """Raise `PlanningError` unless every pick is inside the instance and the plan keeps every
    constraint (per-day budget, deployment days, each robot's picks a day)."""
    days, rows, cols = instance.shape
    for name, values, limit in (("day", plan.day, days), ("row", plan.row, rows),
                                ("col", plan.col, cols), ("robot", plan.robot,
                                                          len(instance.robots))):
        if len(values) and (values.min() < 0 or values.max() >= limit):
            raise PlanningError(f"plan: a {name} index is outside 0..{limit - 1}")
    oracle = Feasibility(instance, np.arange(len(instance.robots)))
    for day, robot in zip(plan.day, plan.robot, strict=True):
        oracle.add(int(day), int(robot))
