"""Deployment objectives, chosen by name from `OBJECTIVES`.

`paper`: the paper's f(S) = sum_s a(s) mean_{s' in S, s' != s} d(s, s') - w1 sum_s (t_s - t1),
with d = w2 log max(|xy - xy'|, floor) + w3 |t - t'| (metres, days), a(s) the predicted variance
at s (in units of `variance_scale_mm` squared) divided by the cost weight of s's robot, and the
mean over no other pick taken as 0. It is neither monotone (the waiting penalty, log distances
under 1 m are negative) nor submodular (the mean dilutes as S grows), so the greedy has no
guarantee on it and lazy evaluation would be wrong: gains are exact, kept by running sums.

`variance_reduction`: f(S) = sum_{t, p} v_t(p) (1 - prod_{s in S} (1 - rho_s(t, p))), the
predicted variance removed, where a measurement s by robot r removes the share
rho_s(t, p) = k(|p - x_s|) exp(-|t - t_s| / tau) v_t(p) / (v_t(p) + sigma_r^2) of what is left
at p on day t (k: a Gaussian footprint of `footprint_m`; the last factor the scalar Kalman
gain of a measurement of noise sigma_r). As a weighted coverage function it is monotone and
submodular, so the greedy keeps at least 1 / (1 + p) of the optimum under a p-system; the
budget here is one with p = per_day (the day limit is not a matroid: with 1 day, two picks on
day 1 and one on day 2 are both maximal), so 1 / (1 + per_day) is what it guarantees, and lazy
evaluation is exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from pasture.planning.problem import Feasibility, Instance, Plan


@dataclass(frozen=True)
class PaperObjective:
    w1: float = 5.0
    w2: float = 0.1
    w3: float = 1.0
    distance_floor_m: float = 0.1
    variance_scale_mm: float = 10.0
    name: str = "paper"
    submodular: bool = False

    def weights(self, instance: Instance, day: np.ndarray, row: np.ndarray, col: np.ndarray,
                robot: np.ndarray) -> np.ndarray:
        variance = np.asarray(instance.variance_mm2)[day, row, col]
        return variance / self.variance_scale_mm**2 / instance.robots.cost[robot]

    def distances(self, instance: Instance, plan: Plan) -> np.ndarray:
        xy = np.column_stack([plan.row, plan.col]) * instance.cell_m
        gap = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        return (self.w2 * np.log(np.maximum(gap, self.distance_floor_m))
                + self.w3 * np.abs(plan.day[:, None] - plan.day[None, :]))

    def parts(self, instance: Instance, plan: Plan) -> dict[str, float]:
        """The collected uncertainty (first sum) and the waiting penalty; value = first - second."""
        k = len(plan)
        waiting = self.w1 * float(np.sum(plan.day))
        if k < 2:
            return {"uncertainty": 0.0, "waiting": waiting}
        d = self.distances(instance, plan)
        np.fill_diagonal(d, 0.0)
        a = self.weights(instance, plan.day, plan.row, plan.col, plan.robot)
        return {"uncertainty": float(a @ d.sum(axis=1) / (k - 1)), "waiting": waiting}

    def value(self, instance: Instance, plan: Plan) -> float:
        parts = self.parts(instance, plan)
        return parts["uncertainty"] - parts["waiting"]

    def robot_order(self, instance: Instance) -> np.ndarray:
        return np.argsort(instance.robots.cost, kind="stable")

    def state(self, instance: Instance) -> PaperGains:
        return PaperGains(self, instance)


class PaperGains:
    """Running sums for exact marginal gains of every candidate (t, row, col): with S of size
    k, P = sum_s a_s D_s (D_s = sum of d from s to the others), A(v) = sum_s a_s d(s, v) and
    B(v) = sum_s d(s, v), f(S + v) = (P + A(v) + a_v B(v)) / k - w1 (W + t_v). Each pick costs
    one pass over the candidates."""

    def __init__(self, objective: PaperObjective, instance: Instance) -> None:
        self.objective, self.instance = objective, instance
        days, rows, cols = instance.shape
        self.scaled = np.asarray(instance.variance_mm2, np.float64) / objective.variance_scale_mm**2
        self.A = np.zeros((days, rows, cols))
        self.B = np.zeros((days, rows, cols))
        self.P = 0.0
        self.W = 0.0
        self.k = 0
        dr, dc = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        gap = np.hypot(dr, dc) * instance.cell_m
        self.log_gap = objective.w2 * np.log(np.maximum(gap, objective.distance_floor_m))
        self.day_index = np.arange(days)

    def value(self) -> float:
        first = self.P / (self.k - 1) if self.k >= 2 else 0.0
        return first - self.objective.w1 * self.W

    def _distance_to(self, day: int, row: int, col: int) -> np.ndarray:
        rows, cols = self.instance.shape[1:]
        spatial = self.log_gap[np.abs(np.arange(rows) - row)][:, np.abs(np.arange(cols) - col)]
        return spatial[None] + self.objective.w3 * np.abs(self.day_index - day)[:, None, None]

    def gains(self, feasibility: Feasibility) -> tuple[np.ndarray, np.ndarray]:
        """Exact gains of every candidate with the best free robot of its day, and whether that
        robot comes from the back of the day's order (the gain is linear in 1 / cost, so the
        best robot is the cheapest where B >= 0 and the dearest where B < 0)."""
        cost = self.instance.robots.cost
        front = np.array([cost[feasibility.next_robot(t)] for t in self.day_index])
        back = np.array([cost[feasibility.next_robot(t, from_back=True)] for t in self.day_index])
        waiting = self.objective.w1 * (self.W + self.day_index)[:, None, None]
        if self.k == 0:  # f({v}) = -w1 t_v: no other pick to average distances over
            gains = np.broadcast_to(-waiting, self.A.shape).copy()
            return gains, np.zeros(self.A.shape, dtype=bool)
        use_back = self.B < 0
        a = self.scaled / np.where(use_back, back[:, None, None], front[:, None, None])
        gains = (self.P + self.A + a * self.B) / self.k - waiting - self.value()
        return gains, use_back

    def add(self, day: int, row: int, col: int, robot: int) -> None:
        a = self.scaled[day, row, col] / self.instance.robots.cost[robot]
        self.P += self.A[day, row, col] + a * self.B[day, row, col]
        d = self._distance_to(day, row, col)
        self.A += a * d
        self.B += d
        self.W += day
        self.k += 1


@dataclass(frozen=True)
class VarianceReduction:
    footprint_m: float = 0.3
    tau_days: float = 2.0
    truncate: float = 3.0
    name: str = "variance_reduction"
    submodular: bool = True

    def kernel(self, cell_m: float) -> np.ndarray:
        half = max(0, int(np.ceil(self.truncate * self.footprint_m / cell_m)))
        offsets = np.arange(-half, half + 1) * cell_m
        return np.exp(-(offsets[:, None] ** 2 + offsets[None, :] ** 2)
                      / (2 * self.footprint_m**2))

    def time_kernel(self, days: int) -> np.ndarray:
        t = np.arange(days)
        return np.exp(-np.abs(t[:, None] - t[None, :]) / self.tau_days)

    def value(self, instance: Instance, plan: Plan) -> float:
        state = self.state(instance)
        for pick in zip(plan.day, plan.row, plan.col, plan.robot, strict=True):
            state.add(*(int(v) for v in pick))
        return state.value()

    def robot_order(self, instance: Instance) -> np.ndarray:
        return np.argsort(instance.robots.noise_mm, kind="stable")

    def state(self, instance: Instance) -> VarianceGains:
        return VarianceGains(self, instance)


class VarianceGains:
    """The remaining share R_t(p) of each variance; a pick multiplies it by (1 - rho) inside
    its footprint window on every day."""

    def __init__(self, objective: VarianceReduction, instance: Instance) -> None:
        self.objective, self.instance = objective, instance
        self.variance = np.asarray(instance.variance_mm2, np.float64)
        self.remaining = np.ones_like(self.variance)
        self.kernel = objective.kernel(instance.cell_m)
        self.half = self.kernel.shape[0] // 2
        self.time_kernel = objective.time_kernel(instance.shape[0])

    def value(self) -> float:
        return float(np.sum(self.variance * (1.0 - self.remaining)))

    def _gain_share(self, variance: np.ndarray, noise_mm: float) -> np.ndarray:
        denominator = variance + noise_mm**2
        return np.divide(variance, denominator, out=np.zeros_like(variance),
                         where=denominator > 0)

    def _window(self, row: int, col: int):
        rows, cols = self.instance.shape[1:]
        h = self.half
        r0, r1, c0, c1 = max(0, row - h), min(rows, row + h + 1), max(0, col - h), min(cols,
                                                                                      col + h + 1)
        kernel = self.kernel[r0 - row + h:r1 - row + h, c0 - col + h:c1 - col + h]
        return (slice(r0, r1), slice(c0, c1)), kernel

    def share(self, day: int, row: int, col: int, noise_mm: float):
        """The window and rho (T, window) of a measurement."""
        window, kernel = self._window(row, col)
        variance = self.variance[(slice(None), *window)]
        rho = (self.time_kernel[day][:, None, None] * kernel[None]
               * self._gain_share(variance, noise_mm))
        return window, rho

    def gain(self, day: int, row: int, col: int, noise_mm: float) -> float:
        window, rho = self.share(day, row, col, noise_mm)
        region = (slice(None), *window)
        return float(np.sum(self.variance[region] * self.remaining[region] * rho))

    def gains(self, feasibility: Feasibility) -> tuple[np.ndarray, np.ndarray]:
        """Exact gains of every candidate with its day's best free robot: per robot noise, a
        correlation of v R v / (v + sigma^2) with the footprint, mixed over days."""
        noise = self.instance.robots.noise_mm
        days = self.instance.shape[0]
        per_day = np.array([noise[feasibility.next_robot(t)] for t in range(days)])
        gains = np.zeros_like(self.variance)
        for level in np.unique(per_day):
            weighted = (self.variance * self.remaining
                        * self._gain_share(self.variance, float(level)))
            spread = np.stack([ndimage.correlate(weighted[t], self.kernel, mode="constant")
                               for t in range(days)])
            mixed = np.tensordot(self.time_kernel, spread, axes=(1, 0))
            chosen = per_day == level
            gains[chosen] = mixed[chosen]
        return gains, np.zeros(gains.shape, dtype=bool)

    def add(self, day: int, row: int, col: int, robot: int) -> None:
        window, rho = self.share(day, row, col, float(self.instance.robots.noise_mm[robot]))
        self.remaining[(slice(None), *window)] *= 1.0 - rho


OBJECTIVES = {"paper": PaperObjective, "variance_reduction": VarianceReduction}
