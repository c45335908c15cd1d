"""Deployment objectives, chosen by name with `get_objective` (`pasture.registry`).

`paper`: the paper's f(S) = sum_s a(s) mean_{s' in S, s' != s} d(s, s') - w1 sum_s (t_s - t1),
with d = w2 log max(|xy - xy'|, floor) + w3 |t - t'| (metres, days), a(s) the predicted variance
at s (in units of `variance_scale_mm` squared) divided by the cost weight of s's robot, and the
mean over no other pick taken as 0. It is neither monotone (the waiting penalty, log distances
under 1 m are negative) nor submodular (the mean dilutes as S grows), so the greedy has no
guarantee on it and lazy evaluation would be wrong: gains are exact, kept by running sums.

`variance_reduction`: f(S) = sum_{t, p} v_t(p) (1 - prod_{s in S} (1 - rho_s(t, p))), the
predicted variance removed, where a measurement s by robot r removes the share
rho_s(t, p) = q_r k(|p - x_s|) exp(-|t - t_s| / tau) of what is left at p on day t (k: a
Gaussian footprint of `footprint_m`; q_r = s^2 / (s^2 + sigma_r^2) the Kalman gain of a
measurement of noise sigma_r on a field of reference spread s); optionally each day's variance
is weighted towards the horizon's end (`emphasis_days`). As a weighted coverage function it is
monotone and
submodular, so the greedy keeps at least 1 / (1 + p) of the optimum under a p-system; the
budget here is one with p = per_day (the day limit is not a matroid: with 1 day, two picks on
day 1 and one on day 2 are both maximal), so 1 / (1 + per_day) is what it guarantees, and lazy
evaluation is exact.

`mutual_information` (`pasture.planning.mutual_information`): Krause, Singh and Guestrin's
I(A; V \\ A) under a fitted GP kernel's prior, submodular, planned by the lazy greedy.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy import ndimage
from threadpoolctl import ThreadpoolController

from pasture.planning.problem import Feasibility, Instance, Plan, quietest_first, replay


class GainState(Protocol):
    """What the greedy keeps per plan being built: every candidate's exact gain, updated pick
    by pick (running sums or patches, never a recomputation of f). A state may also have
    `choose(feasibility, open_days) -> Choice | None`, the pick `dense_choice` would make
    found without a pass over every candidate; the greedy then uses it."""

    def gains(self, feasibility: Feasibility) -> tuple[np.ndarray, np.ndarray]:
        """(days, rows, cols) gains of every candidate with the best free robot of its day,
        and where that robot is taken from the back of the day's robot order."""

    def gains_of(self, days: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                 noise_mm: np.ndarray) -> np.ndarray:
        """Exact current gains of the listed candidates, each with the given robot noise
        (what the lazy greedy refreshes; only submodular objectives need it)."""

    def add(self, day: int, row: int, col: int, robot: int) -> None:
        """Add the pick; afterwards `gains` and `value` include it."""

    def value(self) -> float:
        """f of the picks added so far."""


@dataclass(frozen=True)
class Choice:
    """The greedy's next pick and its gain."""

    flat: int            # index into (days, rows, cols)
    gain: float
    from_back: bool      # the pick's robot is its day's last in order


#: Gains this close to the best (relative, at least absolute) tie with it. Far above the 1e-14
#: by which another CPU's summation order (or a kernel fit's last bits) moves a gain, so such
#: noise never changes a plan; far below any gain difference that matters.
TIE_TOLERANCE = 1e-9


def tie_threshold(best: float) -> float:
    """Gains at or above this tie with `best`; the tie goes to the larger variance."""
    return best - TIE_TOLERANCE * max(1.0, abs(best))


def break_tie(tied: np.ndarray, variance: np.ndarray) -> int:
    """The one of the tied candidates (flat indices) the greedy picks: the larger variance
    (variances within `tie_threshold` of the largest count as equal, as gains do), then the
    first index."""
    tied = np.asarray(tied, np.int64)
    spread = np.asarray(variance).ravel()[tied]
    return int(tied[spread >= tie_threshold(float(spread.max()))].min())


def dense_choice(state: GainState, feasibility: Feasibility, open_days: np.ndarray,
                 variance: np.ndarray) -> Choice | None:
    """The greedy's pick from every candidate's gain on the open days: the largest; ties
    (`tie_threshold`) go to the larger variance, then to the first index."""
    gain, from_back = state.gains(feasibility)
    gain[~open_days] = -np.inf
    flat = int(np.argmax(gain))
    best = float(gain.flat[flat])
    if not np.isfinite(best):
        return None
    flat = break_tie(np.flatnonzero(gain >= tie_threshold(best)), variance)
    return Choice(flat, best, bool(from_back.flat[flat]))


class BlockGrid:
    """Square blocks over a (rows, cols) field: per-block maxima bound a block's gains, so the
    argmax over millions of candidates visits the few blocks that can hold it."""

    def __init__(self, rows: int, cols: int, size: int) -> None:
        self.rows, self.cols, self.size = rows, cols, size

    def reduce(self, maps: np.ndarray, ufunc: np.ufunc = np.maximum) -> np.ndarray:
        """(..., rows, cols) to (..., block rows, block cols) by `ufunc` over each block; the
        maps are the field or a block-aligned window of it (`cells_of`)."""
        by_rows = ufunc.reduceat(maps, np.arange(0, maps.shape[-2], self.size), axis=-2)
        return ufunc.reduceat(by_rows, np.arange(0, maps.shape[-1], self.size), axis=-1)

    def cells(self, block_row: int, block_col: int) -> tuple[slice, slice]:
        r, c = block_row * self.size, block_col * self.size
        return slice(r, min(r + self.size, self.rows)), slice(c, min(c + self.size, self.cols))

    def covering(self, rows: slice, cols: slice) -> tuple[slice, slice]:
        """The blocks a window of cells touches."""
        return (slice(rows.start // self.size, (rows.stop - 1) // self.size + 1),
                slice(cols.start // self.size, (cols.stop - 1) // self.size + 1))

    def cells_of(self, blocks: tuple[slice, slice]) -> tuple[slice, slice]:
        return (slice(blocks[0].start * self.size, min(blocks[0].stop * self.size, self.rows)),
                slice(blocks[1].start * self.size, min(blocks[1].stop * self.size, self.cols)))


def choose_by_blocks(bounds: np.ndarray, exact, grid: BlockGrid,
                     variance: np.ndarray) -> Choice | None:
    """The dense greedy's pick from block bounds (days, block rows, block cols), each at least
    the largest gain in its block (-inf: a closed day): blocks are evaluated exactly
    (`exact(day, rows, cols)` -> gains and from-back flags of those cells) in decreasing order
    of bound until no bound reaches the tie threshold of the best gain found, so the pick,
    its gain and its tie-break (the larger variance, then the first index) are the dense
    argmax's."""
    order = np.argsort(-bounds, axis=None, kind="stable")
    flat_bounds = bounds.ravel()
    best = -np.inf
    evaluated = []
    for index in order:
        bound = flat_bounds[index]
        if bound == -np.inf or (np.isfinite(best) and bound < tie_threshold(best)):
            break
        day, block_row, block_col = np.unravel_index(index, bounds.shape)
        rows, cols = grid.cells(int(block_row), int(block_col))
        gains, from_back = exact(int(day), rows, cols)
        evaluated.append((int(day), rows, cols, gains, from_back))
        best = max(best, float(gains.max()))
    if not np.isfinite(best):
        return None
    threshold = tie_threshold(best)
    _, rows_total, cols_total = variance.shape
    flats, backs = [], []
    for day, rows, cols, gains, from_back in evaluated:
        tied_r, tied_c = np.nonzero(gains >= threshold)
        flats.append((day * rows_total + rows.start + tied_r) * cols_total + cols.start + tied_c)
        backs.append(from_back[tied_r, tied_c])
    flat, back = np.concatenate(flats), np.concatenate(backs)
    chosen = break_tie(flat, variance)     # the dense rule
    return Choice(chosen, best, bool(back[np.flatnonzero(flat == chosen)[0]]))


class Objective(Protocol):
    """A set function over picks that a policy maximises or takes its robot order from."""

    name: str
    submodular: bool   # lazy evaluation is exact only then

    def value(self, instance: Instance, plan: Plan) -> float: ...

    def robot_order(self, instance: Instance) -> np.ndarray:
        """Robots in the order a day hands them out (e.g. cheapest first)."""

    def state(self, instance: Instance) -> GainState: ...


@dataclass(frozen=True)
class PaperObjective:
    w1: float
    w2: float
    w3: float
    distance_floor_m: float
    variance_scale_mm: float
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


BLOCK_CELLS = 32     # side of the blocks whose bounds steer the argmax (speed, not results)


class PaperGains:
    """Running sums for exact marginal gains of every candidate (t, row, col): with S of size
    k, P = sum_s a_s D_s (D_s = sum of d from s to the others), A(v) = sum_s a_s d(s, v) and
    B(v) = sum_s d(s, v), f(S + v) = (P + A(v) + a_v B(v)) / k - w1 (W + t_v).

    d is a spatial part plus a temporal one, so A and B are each an (M, N) field shared by
    every day plus a constant per day: a pick updates two maps, not 2 T of them. The argmax
    (`choose`) bounds each block of cells per day by its extremes of variance, A and B and
    evaluates only the blocks that can hold the best gain or tie with it."""

    def __init__(self, objective: PaperObjective, instance: Instance) -> None:
        self.objective, self.instance = objective, instance
        days, rows, cols = instance.shape
        self.scaled = np.asarray(instance.variance_mm2, np.float64) / objective.variance_scale_mm**2
        self.spatial_A = np.zeros((rows, cols))
        self.spatial_B = np.zeros((rows, cols))
        self.daily_A = np.zeros(days)
        self.daily_B = np.zeros(days)
        self.P = 0.0
        self.W = 0.0
        self.k = 0
        dr, dc = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        gap = np.hypot(dr, dc) * instance.cell_m
        self.log_gap = objective.w2 * np.log(np.maximum(gap, objective.distance_floor_m))
        self.day_index = np.arange(days)
        self.time_gap = objective.w3 * np.abs(self.day_index[:, None] - self.day_index[None, :])
        self._robots: tuple[np.ndarray, np.ndarray] | None = None
        self._weights: tuple[np.ndarray, np.ndarray] | None = None
        self.grid = BlockGrid(rows, cols, BLOCK_CELLS)
        self._scaled_range: tuple[np.ndarray, np.ndarray] | None = None

    def value(self) -> float:
        first = self.P / (self.k - 1) if self.k >= 2 else 0.0
        return first - self.objective.w1 * self.W

    def _sums(self, day, rows, cols) -> tuple[np.ndarray, np.ndarray]:
        """A and B of the cells (rows, cols) on `day` (a day index or (days, 1, 1))."""
        return (self.spatial_A[rows, cols] + self.daily_A[day],
                self.spatial_B[rows, cols] + self.daily_B[day])

    def _day_robot_costs(self, feasibility: Feasibility) -> tuple[np.ndarray, np.ndarray]:
        cost = self.instance.robots.cost
        front = np.array([cost[feasibility.next_robot(t)] for t in self.day_index])
        back = np.array([cost[feasibility.next_robot(t, from_back=True)] for t in self.day_index])
        return front, back

    def _day_weights(self, feasibility: Feasibility) -> tuple[np.ndarray, np.ndarray]:
        """a = scaled variance / cost of each day's cheapest and dearest free robot, updated
        only on the days whose robots changed."""
        front, back = self._day_robot_costs(feasibility)
        if self._weights is None:
            self._weights = (self.scaled / front[:, None, None], self.scaled / back[:, None, None])
        else:
            for t in np.flatnonzero((front != self._robots[0]) | (back != self._robots[1])):
                self._weights[0][t] = self.scaled[t] / front[t]
                self._weights[1][t] = self.scaled[t] / back[t]
        self._robots = (front, back)
        return self._weights

    def _offset(self) -> np.ndarray:
        """What each day adds to (A + a B) / k: P / k, less the waiting and f(S)."""
        waiting = self.objective.w1 * (self.W + self.day_index)
        return self.P / self.k - waiting - self.value()

    def gains(self, feasibility: Feasibility) -> tuple[np.ndarray, np.ndarray]:
        """Exact gains of every candidate with the best free robot of its day, and whether that
        robot comes from the back of the day's order (the gain is linear in 1 / cost, so the
        best robot is the cheapest where B >= 0 and the dearest where B < 0)."""
        if self.k == 0:  # f({v}) = -w1 t_v: no other pick to average distances over
            waiting = self.objective.w1 * (self.W + self.day_index)
            gains = np.broadcast_to(-waiting[:, None, None], self.scaled.shape).copy()
            return gains, np.zeros(self.scaled.shape, dtype=bool)
        cheapest, dearest = self._day_weights(feasibility)
        every = (self.day_index[:, None, None], slice(None), slice(None))
        return self._combine(cheapest, dearest, *self._sums(*every),
                             self._offset()[:, None, None])

    def _combine(self, cheapest: np.ndarray, dearest: np.ndarray, A: np.ndarray, B: np.ndarray,
                 offset: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Gains from the candidates' a with the cheapest and the dearest free robot, their A
        and B and their day's offset, and where the dearest robot gives more."""
        by_cheapest = cheapest * B
        by_dearest = dearest * B
        gains = np.maximum(by_cheapest, by_dearest)
        gains += A
        gains *= 1.0 / self.k
        gains += offset
        return gains, by_dearest > by_cheapest

    def choose(self, feasibility: Feasibility, open_days: np.ndarray) -> Choice | None:
        """The dense argmax's pick (see `choose_by_blocks`). A block's gains are at most
        (max over the two robots of s B bounded by the block's extremes of s and B, plus
        max A) / k + the day's offset; a relative slack covers rounding."""
        variance = np.asarray(self.instance.variance_mm2)
        if self.k == 0:
            return dense_choice(self, feasibility, open_days, variance)
        if self._scaled_range is None:
            self._scaled_range = (self.grid.reduce(self.scaled, np.minimum),
                                  self.grid.reduce(self.scaled, np.maximum))
        front, back = self._day_robot_costs(feasibility)
        offset = self._offset()
        low_s, high_s = self._scaled_range
        most_A = self.grid.reduce(self.spatial_A)[None] + self.daily_A[:, None, None]
        most_B = self.grid.reduce(self.spatial_B)[None] + self.daily_B[:, None, None]
        product = np.where(most_B >= 0, high_s * most_B, low_s * most_B)
        robot_term = np.maximum(product / front[:, None, None], product / back[:, None, None])
        raw = robot_term + most_A
        bounds = raw / self.k + offset[:, None, None]
        slack = 1e-9 * (np.abs(robot_term) + np.abs(most_A)) / self.k + 1e-9 * np.abs(
            offset)[:, None, None] + 1e-300
        bounds += slack
        bounds[~open_days] = -np.inf

        def exact(day: int, rows: slice, cols: slice) -> tuple[np.ndarray, np.ndarray]:
            scaled = self.scaled[day, rows, cols]
            return self._combine(scaled / front[day], scaled / back[day],
                                 *self._sums(day, rows, cols), offset[day])

        return choose_by_blocks(bounds, exact, self.grid, variance)

    def add(self, day: int, row: int, col: int, robot: int) -> None:
        a = self.scaled[day, row, col] / self.instance.robots.cost[robot]
        A, B = self._sums(day, row, col)
        self.P += A + a * B
        rows, cols = self.instance.shape[1:]
        spatial = self.log_gap[np.abs(np.arange(rows) - row)][:, np.abs(np.arange(cols) - col)]
        self.spatial_A += a * spatial
        self.spatial_B += spatial
        self.daily_A += a * self.time_gap[day]
        self.daily_B += self.time_gap[day]
        self.W += day
        self.k += 1


@dataclass(frozen=True)
class VarianceReduction:
    footprint_m: float
    tau_days: float
    reference_mm: float
    emphasis_days: float | None
    truncate: float = 3.0           # footprint kernel cut at this many footprint_m
    name: str = "variance_reduction"
    submodular: bool = True

    def quality(self, noise_mm: np.ndarray | float) -> np.ndarray | float:
        """q_r = s^2 / (s^2 + sigma_r^2): the Kalman gain of the robot's measurement of a
        field with the reference prediction spread s (`reference_mm`)."""
        return self.reference_mm**2 / (self.reference_mm**2 + np.square(noise_mm))

    def kernel_1d(self, cell_m: float) -> np.ndarray:
        half = max(0, int(np.ceil(self.truncate * self.footprint_m / cell_m)))
        offsets = np.arange(-half, half + 1) * cell_m
        return np.exp(-offsets**2 / (2 * self.footprint_m**2))

    def time_kernel(self, days: int) -> np.ndarray:
        t = np.arange(days)
        return np.exp(-np.abs(t[:, None] - t[None, :]) / self.tau_days)

    def day_weights(self, days: int) -> np.ndarray:
        """Weight of each horizon day's variance: 1, or with `emphasis_days` e-folding back
        from the last day (what a forecast made after the horizon starts from)."""
        if self.emphasis_days is None:
            return np.ones(days)
        return np.exp((np.arange(days) - (days - 1)) / self.emphasis_days)

    def value(self, instance: Instance, plan: Plan) -> float:
        return replay(self.state(instance), plan).value()

    def robot_order(self, instance: Instance) -> np.ndarray:
        return quietest_first(instance)

    def state(self, instance: Instance) -> VarianceGains:
        return VarianceGains(self, instance)


class VarianceGains:
    """The remaining share R_t(p) of each variance, and G(t, x), the variance a perfect
    (q = 1) measurement at (t, x) would remove now: G = sum_t' K_t(t, t') (k * v R)_t'(x).
    A pick multiplies R by (1 - rho) inside its footprint window on every day, and G changes
    only within two footprint radii of it, so each pick updates a patch (the Gaussian
    footprint is separable); a candidate's gain is q of its day's next robot times G."""

    def __init__(self, objective: VarianceReduction, instance: Instance) -> None:
        self.objective, self.instance = objective, instance
        days = instance.shape[0]
        self.variance = (np.asarray(instance.variance_mm2, np.float64)
                         * objective.day_weights(days)[:, None, None])
        self.remaining = np.ones_like(self.variance)
        self.kernel_1d = objective.kernel_1d(instance.cell_m)
        self.kernel = np.outer(self.kernel_1d, self.kernel_1d)
        self.half = len(self.kernel_1d) // 2
        self.time_kernel = objective.time_kernel(instance.shape[0])
        self.potential = self._mix(self._spread(self.variance))
        self.grid = BlockGrid(*instance.shape[1:], BLOCK_CELLS)
        self._block_max: np.ndarray | None = None   # per day and block, once `choose` runs

    def _spread(self, maps: np.ndarray, columns: slice = slice(None)) -> np.ndarray:
        """Correlate every day's map with the footprint (zero beyond the field). `columns`:
        the only ones where `maps` may be non-zero; the first pass runs on them alone (the
        others stay exact zeros), the same numbers in less time."""
        if columns == slice(None):
            out = ndimage.correlate1d(maps, self.kernel_1d, axis=1, mode="constant")
        else:
            out = np.zeros_like(maps)
            out[..., columns] = ndimage.correlate1d(maps[..., columns], self.kernel_1d, axis=1,
                                                    mode="constant")
        return ndimage.correlate1d(out, self.kernel_1d, axis=2, mode="constant")

    def _mix(self, maps: np.ndarray) -> np.ndarray:
        return np.tensordot(self.time_kernel, maps, axes=(1, 0))

    def value(self) -> float:
        return float(np.sum(self.variance * (1.0 - self.remaining)))

    def _window(self, row: int, col: int, half: int):
        rows, cols = self.instance.shape[1:]
        return slice(max(0, row - half), min(rows, row + half + 1)), \
            slice(max(0, col - half), min(cols, col + half + 1))

    def _rho(self, day: int, row: int, col: int, quality: float):
        window = self._window(row, col, self.half)
        h = self.half
        kernel = self.kernel[window[0].start - row + h:window[0].stop - row + h,
                             window[1].start - col + h:window[1].stop - col + h]
        return window, quality * self.time_kernel[day][:, None, None] * kernel[None]

    def gains_of(self, days: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                 noise_mm: np.ndarray) -> np.ndarray:
        return np.array([self.gain(*(int(v) for v in pick[:3]), float(pick[3]))
                         for pick in zip(days, rows, cols, noise_mm, strict=True)])

    def gain(self, day: int, row: int, col: int, noise_mm: float) -> float:
        window, rho = self._rho(day, row, col, float(self.objective.quality(noise_mm)))
        region = (slice(None), *window)
        return float(np.sum(self.variance[region] * self.remaining[region] * rho))

    def gains(self, feasibility: Feasibility) -> tuple[np.ndarray, np.ndarray]:
        noise = self.instance.robots.noise_mm
        days = self.instance.shape[0]
        quality = self.objective.quality(
            np.array([noise[feasibility.next_robot(t)] for t in range(days)]))
        return quality[:, None, None] * self.potential, np.zeros(self.potential.shape, bool)

    def add(self, day: int, row: int, col: int, robot: int) -> None:
        quality = float(self.objective.quality(self.instance.robots.noise_mm[robot]))
        window, rho = self._rho(day, row, col, quality)
        region = (slice(None), *window)
        change = np.zeros_like(self.variance[(slice(None), *self._window(row, col,
                                                                          2 * self.half))])
        patch = self._window(row, col, 2 * self.half)
        removed = self.variance[region] * self.remaining[region] * rho
        self.remaining[region] *= 1.0 - rho
        inner = (slice(None), slice(window[0].start - patch[0].start,
                                    window[0].stop - patch[0].start),
                 slice(window[1].start - patch[1].start, window[1].stop - patch[1].start))
        change[inner] = -removed
        spread = self._spread(change, inner[2])
        with _one_blas_thread():
            self.potential[(slice(None), *patch)] += self._mix(spread)
        if self._block_max is not None:
            blocks = self.grid.covering(*patch)
            self._block_max[(slice(None), *blocks)] = self.grid.reduce(
                self.potential[(slice(None), *self.grid.cells_of(blocks))])

    def choose(self, feasibility: Feasibility, open_days: np.ndarray) -> Choice | None:
        """The dense argmax's pick (see `choose_by_blocks`): a gain is q of its day's next
        robot times G, so q times each block's largest G is the block's largest gain
        exactly; the block maxima are kept up to date over each pick's patch."""
        if self._block_max is None:
            self._block_max = self.grid.reduce(self.potential)
        noise = self.instance.robots.noise_mm
        quality = self.objective.quality(
            np.array([noise[feasibility.next_robot(t)] for t in range(self.instance.shape[0])]))
        bounds = quality[:, None, None] * self._block_max
        bounds[~open_days] = -np.inf
        no_robot_from_back = np.zeros((self.grid.size, self.grid.size), bool)

        def exact(day: int, rows: slice, cols: slice) -> tuple[np.ndarray, np.ndarray]:
            gains = quality[day] * self.potential[day, rows, cols]
            return gains, no_robot_from_back[:gains.shape[0], :gains.shape[1]]

        return choose_by_blocks(bounds, exact, self.grid, np.asarray(self.instance.variance_mm2))


@functools.cache
def _blas_controller() -> ThreadpoolController:
    return ThreadpoolController()


def _one_blas_thread():
    """A patch's day mixing is a product of a few thousand flops: BLAS threads cost more than
    they give there (x3 on 2 busy cores), and one thread gives the same bits."""
    return _blas_controller().limit(limits=1, user_api="blas")

