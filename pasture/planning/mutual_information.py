"""Mutual-information placement (Krause, Singh and Guestrin 2008) on the full space-time grid,
exactly, by the kernel's structure instead of a dense N x N covariance.

The ground set is every cell on every day of the horizon (N = T M N cells x days; with the
robots, the same feasibility oracle as every policy). The objective is F(A) = I(A; V \\ A) under
the GP prior of a fitted space-time kernel, and the gain of a location y is
H(y | A) - H(y | V \\ (A + y)) = 1/2 log(Var(y | A) / Var(y | rest)). F is submodular, so the
lazy greedy is exact. Both variances are exact:

- Var(y | A) = S_yy - S_yA S_AA^-1 S_Ay, with S_AA's Cholesky factor grown by one row a pick
  (entries of S come straight from the kernel's factors);
- Var(y | rest) = 1 / (Q_yy - Q_yA Q_AA^-1 Q_Ay), Q = S^-1 the precision (the Schur complement
  of A in Q is the precision of the rest's marginal). S = s Kt (x) Kx (x) Ky + noise I + U U^T
  (a separable full-rank term, white noise, exactly low-rank terms such as the paper's linear
  trend in time): Q's columns and diagonal come from the eigendecompositions of the three
  small factors (O(N (T + M + N)) a column) and Woodbury for U.

MI with a stationary kernel is a function of geometry alone: where the forecast is uncertain
does not enter (scaling a variable leaves its mutual information unchanged), so MI spreads picks
over space and time by the kernel's correlation lengths. With the `paper` kernel, time enters
only through a rank-1 trend, so every day looks alike to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular

from pasture.gp.kernels import SpaceTimeKernel, Term
from pasture.planning.problem import Feasibility, Instance, Plan, quietest_first, replay

LOW_RANK_LIMIT = 64


class StructureError(ValueError):
    """A kernel whose grid covariance has no exact structure the MI computation can use."""


def _kron_apply(factors: tuple[np.ndarray, np.ndarray, np.ndarray],
                values: np.ndarray) -> np.ndarray:
    """(Ft (x) Fx (x) Fy) @ values, values shaped (T, M, N) (or flat)."""
    ft, fx, fy = factors
    shape = (ft.shape[1], fx.shape[1], fy.shape[1])
    out = np.tensordot(ft, np.asarray(values).reshape(shape), axes=(1, 0))
    out = np.einsum("am,tmn->tan", fx, out, optimize=True)
    return np.tensordot(out, fy, axes=(2, 1))


@dataclass(frozen=True)
class TermMatrices:
    scale: float
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray


class GridCovariance:
    """The kernel's covariance over a grid of times ts (T), xs (M), ys (N), C-ordered
    (t, x, y), with its precision by structure."""

    def __init__(self, kernel: SpaceTimeKernel, theta: dict[str, float], ts: np.ndarray,
                 xs: np.ndarray, ys: np.ndarray) -> None:
        self.shape = (len(ts), len(xs), len(ys))
        self.size = int(np.prod(self.shape))
        self.noise = float(theta[kernel.noise])
        if self.noise <= 0:
            raise StructureError("MI needs a positive noise variance (the grid covariance is "
                                 "otherwise singular)")
        coordinates = (np.asarray(ts, float), np.asarray(xs, float), np.asarray(ys, float))
        self.terms = [self._matrices(term, theta, coordinates) for term in kernel.terms]
        full, low = [], []
        for term, matrices in zip(kernel.terms, self.terms, strict=True):
            factor = self._low_rank(term, theta, coordinates)
            (low if factor is not None else full).append((matrices, factor))
        if len(full) > 1:
            raise StructureError(f"kernel {kernel.name!r}: {len(full)} terms are full-rank on "
                                 "the grid; exact structured MI handles one")
        if full:
            main = full[0][0]
            self._eig = [np.linalg.eigh(m) for m in (main.t, main.x, main.y)]
            values = np.einsum("t,m,n->tmn", *(e[0] for e in self._eig)) * main.scale
        else:
            self._eig = [(np.zeros(n), np.eye(n)) for n in self.shape]
            values = np.zeros(self.shape)
        self._vectors = tuple(e[1] for e in self._eig)
        self._inverse_values = 1.0 / (np.maximum(values, 0.0) + self.noise)   # of Q0
        columns = [f for _, f in low]
        self._low = np.concatenate(columns, axis=1) if columns else np.zeros((self.size, 0))
        q0_low = np.stack([self._q0(u) for u in self._low.T], axis=1) if columns else \
            np.zeros((self.size, 0))
        middle = np.eye(self._low.shape[1]) + self._low.T @ q0_low
        self._q0_low = q0_low
        self._woodbury = np.linalg.inv(middle) if columns else np.zeros((0, 0))

    @staticmethod
    def _matrices(term: Term, theta, coordinates) -> TermMatrices:
        t, x, y = coordinates
        return TermMatrices(float(theta[term.scale]), term.t.numpy(t, t, theta),
                            term.x.numpy(x, x, theta), term.y.numpy(y, y, theta))

    def _low_rank(self, term: Term, theta, coordinates) -> np.ndarray | None:
        """Columns U of the term's grid covariance (U U^T) where every factor is exactly
        low-rank and the product rank is small."""
        factors = [f.low_rank(c, theta) for f, c in zip((term.t, term.x, term.y), coordinates,
                                                         strict=True)]
        if any(f is None for f in factors):
            return None
        rank = int(np.prod([f.shape[1] for f in factors]))
        if rank > LOW_RANK_LIMIT:
            return None
        columns = np.einsum("ta,mb,nc->tmnabc", *factors).reshape(self.size, rank)
        return np.sqrt(float(theta[term.scale])) * columns

    def _q0(self, vector: np.ndarray) -> np.ndarray:
        """(main term + noise)^-1 @ vector, through the factors' eigenvectors."""
        transposed = tuple(v.T for v in self._vectors)
        spectral = _kron_apply(transposed, vector) * self._inverse_values
        return _kron_apply(self._vectors, spectral).ravel()

    def unravel(self, flat: int) -> tuple[int, int, int]:
        return tuple(int(i) for i in np.unravel_index(flat, self.shape))

    def precision_column(self, flat: int) -> np.ndarray:
        """Q e_v, O(N (T + M + N))."""
        t, x, y = self.unravel(flat)
        et, ex, ey = self._vectors
        spectral = np.einsum("a,b,c->abc", et[t], ex[x], ey[y]) * self._inverse_values
        column = _kron_apply(self._vectors, spectral).ravel()
        if self._low.shape[1]:
            column -= self._q0_low @ (self._woodbury @ self._q0_low[flat])
        return column

    def precision_diagonal(self) -> np.ndarray:
        squared = tuple(v**2 for v in self._vectors)
        diagonal = _kron_apply(squared, self._inverse_values).ravel()
        if self._low.shape[1]:
            diagonal -= np.einsum("ia,ab,ib->i", self._q0_low, self._woodbury, self._q0_low)
        return diagonal

    def covariance_diagonal(self) -> np.ndarray:
        total = np.full(self.shape, self.noise)
        for m in self.terms:
            total += m.scale * np.einsum("t,m,n->tmn", np.diag(m.t), np.diag(m.x), np.diag(m.y))
        return total.ravel()

    def covariance_column(self, flat: int) -> np.ndarray:
        """S e_v, straight from the factors (O(N))."""
        t, x, y = self.unravel(flat)
        column = np.zeros(self.shape)
        for m in self.terms:
            column += m.scale * np.einsum("t,m,n->tmn", m.t[t], m.x[x], m.y[y])
        column = column.ravel()
        column[flat] += self.noise
        return column

    def dense(self) -> np.ndarray:
        """The full covariance (small grids only: the reference the structure is tested on)."""
        total = self.noise * np.eye(self.size)
        for m in self.terms:
            total += m.scale * np.kron(np.kron(m.t, m.x), m.y)
        return total


class _GrowingCholesky:
    """The lower Cholesky factor of a matrix grown by one row and column at a time."""

    def __init__(self, capacity: int) -> None:
        self.factor = np.zeros((capacity, capacity))
        self.size = 0

    def solve(self, vector: np.ndarray) -> np.ndarray:
        if self.size == 0:
            return np.zeros(0)
        return solve_triangular(self.factor[:self.size, :self.size], vector, lower=True,
                                check_finite=False)

    def append(self, cross: np.ndarray, diagonal: float) -> float:
        """Add a row with entries `cross` against the current ones; returns the new pivot."""
        if self.size == len(self.factor):
            grown = np.zeros((2 * self.size + 1, 2 * self.size + 1))
            grown[:self.size, :self.size] = self.factor[:self.size, :self.size]
            self.factor = grown
        row = self.solve(cross)
        pivot = diagonal - float(row @ row)
        if pivot <= 0:
            raise StructureError(f"a selected location's conditional variance is {pivot:.3g}: "
                                 "the covariance is numerically singular there")
        self.factor[self.size, :self.size] = row
        self.factor[self.size, self.size] = np.sqrt(pivot)
        self.size += 1
        return pivot

    def log_determinant(self) -> float:
        return 2.0 * float(np.sum(np.log(np.diag(self.factor)[:self.size])))


class MutualInformationGains:
    """The lazy greedy's state: the selected set, S_AA's and Q_AA's growing Cholesky factors,
    and S's and Q's columns at the selected locations (one row per pick, room for `capacity`
    picks: 2 x 8 N bytes a pick, 1.8 GB for 768 picks on 100 x 100 x 15)."""

    def __init__(self, covariance: GridCovariance, capacity: int = 64) -> None:
        self.covariance = covariance
        self.selected: list[int] = []
        self.chosen = np.zeros(covariance.size, dtype=bool)
        self.sigma = _GrowingCholesky(capacity)
        self.precision = _GrowingCholesky(capacity)
        self.columns = np.zeros((capacity, covariance.size))    # Q[a, :] for a in A
        self.cross = np.zeros((capacity, covariance.size))      # S[a, :] for a in A
        self.sigma_diagonal = covariance.covariance_diagonal()
        self.precision_diagonal = covariance.precision_diagonal()

    def _flats(self, days, rows, cols) -> np.ndarray:
        return np.ravel_multi_index((np.asarray(days), np.asarray(rows), np.asarray(cols)),
                                    self.covariance.shape)

    def gains_at(self, flats: np.ndarray) -> np.ndarray:
        """1/2 log(Var(y | A) / Var(y | rest)) at flat indices y (-inf once selected): two
        triangular solves with a right-hand side per location."""
        flats = np.asarray(flats, np.int64)
        k = len(self.selected)
        given_selected = self.sigma_diagonal[flats].copy()
        schur = self.precision_diagonal[flats].copy()              # 1 / Var(y | rest)
        if k:
            given_selected -= np.sum(self.sigma.solve(self.cross[:k, flats]) ** 2, axis=0)
            schur -= np.sum(self.precision.solve(self.columns[:k, flats]) ** 2, axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            gains = 0.5 * np.log(given_selected * schur)
        gains[self.chosen[flats]] = -np.inf
        return gains

    def gains_of(self, days, rows, cols, noise_mm) -> np.ndarray:
        return self.gains_at(self._flats(days, rows, cols))

    def gains(self, feasibility: Feasibility) -> tuple[np.ndarray, np.ndarray]:
        """Every location's gain (O(N k^2)): for the full greedy and tests."""
        gains = self.gains_at(np.arange(self.covariance.size)).reshape(self.covariance.shape)
        return gains, np.zeros(gains.shape, dtype=bool)

    def add(self, day: int, row: int, col: int, robot: int) -> None:
        flat = int(self._flats(day, row, col))
        if self.chosen[flat]:
            return      # a second robot on the same cell and day adds no information
        selected = np.asarray(self.selected, np.int64)
        k = len(selected)
        column = self.covariance.precision_column(flat)
        cross = self.covariance.covariance_column(flat)
        self.sigma.append(cross[selected], float(cross[flat]))
        self.precision.append(column[selected], float(column[flat]))
        if k == len(self.columns):
            self.columns = np.concatenate([self.columns, np.zeros_like(self.columns)])
            self.cross = np.concatenate([self.cross, np.zeros_like(self.cross)])
        self.columns[k] = column
        self.cross[k] = cross
        self.selected.append(flat)
        self.chosen[flat] = True

    def value(self) -> float:
        """I(A; V \\ A) = 1/2 (log det S_AA + log det Q_AA)."""
        return 0.5 * (self.sigma.log_determinant() + self.precision.log_determinant())


@dataclass(frozen=True)
class MutualInformation:
    """I(A; V \\ A) under the GP prior of `kernel` with hyperparameters `theta`, on the horizon
    grid: cell centres in metres, day d of the horizon at first_day_days + d day_step_days
    (the kernel's time origin: the forecast origin, for a kernel with a trend in time)."""

    kernel: SpaceTimeKernel
    theta: dict[str, float]
    day_step_days: float
    first_day_days: float = 0.0
    name: str = "mutual_information"
    submodular: bool = True

    def coordinates(self, instance: Instance) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        days, rows, cols = instance.shape
        return (self.first_day_days + np.arange(days) * self.day_step_days,
                (np.arange(rows) + 0.5) * instance.cell_m,
                (np.arange(cols) + 0.5) * instance.cell_m)

    def covariance(self, instance: Instance) -> GridCovariance:
        return GridCovariance(self.kernel, self.theta, *self.coordinates(instance))

    def state(self, instance: Instance) -> MutualInformationGains:
        budget = instance.budget
        return MutualInformationGains(self.covariance(instance), budget.per_day * budget.days)

    def value(self, instance: Instance, plan: Plan) -> float:
        return replay(self.state(instance), plan).value()

    def robot_order(self, instance: Instance) -> np.ndarray:
        return quietest_first(instance)
