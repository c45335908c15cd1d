"""Exact Gaussian-process regression on a space-time kernel: hyperparameters by maximising the
exact log marginal likelihood, and posterior means and variances over whole grids.

Nothing is approximated: the training covariance is factorised in full (Cholesky), and grid
predictions use the kernel's separable terms only to order the same exact sums. A grid of
P cells and T days is predicted at O(P n^2) for n training points, not O(P T n^2): training
points sit on few distinct days, so per term the cross-covariance is a spatial block times a
time weight per day, and the quadratic forms k*^T K^-1 k* are assembled from per-day blocks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from scipy.optimize import minimize

from pasture.gp import MIN_POINTS
from pasture.gp.kernels import Constant, DataScale, SpaceTimeKernel, Theta, as_tensors

JITTERS = (0.0, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6)   # relative to the mean diagonal


class GPError(ValueError):
    """Training data or a covariance the GP cannot use; says what and how much."""


@dataclass(frozen=True)
class Points:
    """Observations at (x, y) metres and t days: `value_mm` is the residual from the prior
    mean; `noise_var` the observation noise variance per point (None: the kernel's noise)."""

    x_m: np.ndarray
    y_m: np.ndarray
    t_days: np.ndarray
    value_mm: np.ndarray
    noise_var: np.ndarray | None = None

    def __post_init__(self) -> None:
        arrays = [np.asarray(a, np.float64) for a in (self.x_m, self.y_m, self.t_days,
                                                      self.value_mm)]
        if len({a.shape for a in arrays}) != 1 or arrays[0].ndim != 1:
            raise GPError("points: x, y, t and values must be 1-D arrays of one length, got "
                          f"{[a.shape for a in arrays]}")
        for name, a in zip(("x", "y", "t", "value"), arrays, strict=True):
            bad = ~np.isfinite(a)
            if bad.any():
                raise GPError(f"points: {int(bad.sum())} of {len(a)} {name} values are NaN "
                              f"or infinite (first at point {int(np.argmax(bad))})")
        if self.noise_var is not None and (np.shape(self.noise_var) != arrays[0].shape
                                           or not (np.asarray(self.noise_var) >= 0).all()):
            raise GPError("points: noise_var must be one value >= 0 per point")

    def __len__(self) -> int:
        return len(self.value_mm)

    @property
    def inputs(self) -> np.ndarray:
        return np.column_stack([self.x_m, self.y_m, self.t_days]).astype(np.float64)

    def noise(self, theta: Theta, kernel: SpaceTimeKernel) -> np.ndarray:
        if self.noise_var is None:
            return np.full(len(self), float(theta[kernel.noise]))
        return np.asarray(self.noise_var, np.float64)

    @staticmethod
    def concatenate(parts: Sequence[Points], theta: Theta, kernel: SpaceTimeKernel) -> Points:
        return Points(*(np.concatenate([getattr(p, f) for p in parts])
                        for f in ("x_m", "y_m", "t_days", "value_mm")),
                      noise_var=np.concatenate([p.noise(theta, kernel) for p in parts]))


def _cholesky(matrix: torch.Tensor, what: str) -> tuple[torch.Tensor, float]:
    """Cholesky factor and the jitter added (relative to the mean diagonal); refuses a matrix
    that is not positive definite even with 1e-6 of its mean diagonal added."""
    scale = float(torch.mean(torch.diagonal(matrix)).detach())
    eye = torch.eye(len(matrix), dtype=matrix.dtype)
    for jitter in JITTERS:
        factor, info = torch.linalg.cholesky_ex(matrix + jitter * scale * eye)
        if int(info) == 0:
            return factor, jitter
    raise GPError(f"{what}: the {len(matrix)} x {len(matrix)} covariance is numerically singular "
                  f"even with {JITTERS[-1]:g} of its mean diagonal ({scale:.3g}) added as jitter")


@dataclass(frozen=True)
class FitReport:
    """What the marginal-likelihood optimisation found, and whether it converged."""

    theta: dict[str, float]
    log_marginal_likelihood: float       # summed over the datasets, at theta
    converged: bool
    iterations: int
    message: str
    at_bounds: tuple[str, ...]           # hyperparameters that ended on their search bound
    max_jitter: float                    # the largest jitter any Cholesky needed

    def to_json(self) -> dict[str, object]:
        return {"theta": self.theta, "log_marginal_likelihood": self.log_marginal_likelihood,
                "converged": self.converged, "iterations": self.iterations,
                "message": self.message, "at_bounds": list(self.at_bounds),
                "max_jitter": self.max_jitter}


def data_scale(datasets: Sequence[Points]) -> DataScale:
    values = np.concatenate([d.value_mm for d in datasets])
    times = np.concatenate([d.t_days for d in datasets])
    xs = np.concatenate([np.concatenate([d.x_m, d.y_m]) for d in datasets])
    return DataScale(float(max(np.var(values), 1e-6)), float(np.ptp(times)),
                     float(max(np.ptp(xs), 1e-3)))


def log_marginal_likelihood(kernel: SpaceTimeKernel, theta: Theta, points: Points) -> float:
    """log p(y | theta) of one dataset, exactly."""
    with torch.no_grad():
        return _lml(kernel, as_tensors(theta), points)[1]


def _lml(kernel: SpaceTimeKernel, theta: dict[str, torch.Tensor], points: Points,
         ) -> tuple[torch.Tensor, float, torch.Tensor, float]:
    """The covariance K(theta) (on theta's graph), log p(y | theta), the gradient of that with
    respect to K, 0.5 (a a^T - K^-1) with a = K^-1 y, and the jitter its Cholesky needed.

    The gradient goes through K by that closed form rather than back through the Cholesky
    factorisation: autograd's Cholesky backward costs about three times the forward."""
    x = torch.as_tensor(points.inputs)
    y = torch.as_tensor(np.asarray(points.value_mm, np.float64))
    noise = (theta[kernel.noise] * torch.ones(len(points), dtype=torch.float64)
             if points.noise_var is None else torch.as_tensor(points.noise_var))
    covariance = kernel.covariance(x, x, theta) + torch.diag(noise)
    with torch.no_grad():
        factor, jitter = _cholesky(covariance, "marginal likelihood")
        alpha = torch.cholesky_solve(y[:, None], factor)[:, 0]
        value = float(-0.5 * y @ alpha - torch.sum(torch.log(torch.diagonal(factor)))
                      - 0.5 * len(points) * np.log(2 * np.pi))
        weight = 0.5 * (torch.outer(alpha, alpha) - torch.cholesky_inverse(factor))
    return covariance, value, weight, jitter


def fit_hyperparameters(kernel: SpaceTimeKernel, datasets: Sequence[Points],
                        max_iterations: int = 200) -> FitReport:
    """Hyperparameters maximising the summed exact log marginal likelihood of `datasets`
    (independent draws of the same field process), by L-BFGS-B with exact gradients (autograd)
    within each hyperparameter's bounds. Non-convergence is reported, not raised."""
    if not datasets or min(len(d) for d in datasets) < MIN_POINTS:
        sizes = [len(d) for d in datasets]
        raise GPError(f"hyperparameter fit: every dataset needs at least {MIN_POINTS} points, "
                      f"got sizes {sizes}")
    scale = data_scale(datasets)
    specs = kernel.hyperparameters
    initial = kernel.initial(scale)
    bounds = []
    start = []
    for h in specs:
        low, high = h.bounds(scale)
        value = float(np.clip(initial[h.name], low, high))
        bounds.append((np.log(low), np.log(high)) if h.log else (low, high))
        start.append(np.log(value) if h.log else value)
    count = sum(len(d) for d in datasets)
    jitters = [0.0]

    def unpack(z: np.ndarray | torch.Tensor) -> dict:
        return {h.name: (torch.exp(z[i]) if h.log else z[i]) for i, h in enumerate(specs)}

    def objective(z: np.ndarray) -> tuple[float, np.ndarray]:
        tensor = torch.tensor(z, dtype=torch.float64, requires_grad=True)
        theta = unpack(tensor)
        total, surrogate = 0.0, torch.zeros((), dtype=torch.float64)
        for points in datasets:
            covariance, value, weight, jitter = _lml(kernel, theta, points)
            jitters.append(jitter)
            total += value
            surrogate = surrogate + torch.sum(covariance * weight)  # its gradient: the lml's
        (-surrogate / count).backward()
        return -total / count, tensor.grad.numpy().copy()

    result = minimize(objective, np.array(start), jac=True, method="L-BFGS-B", bounds=bounds,
                      options={"maxiter": max_iterations})
    theta = {h.name: float(np.exp(result.x[i]) if h.log else result.x[i])
             for i, h in enumerate(specs)}
    at_bounds = tuple(h.name for i, h in enumerate(specs)
                      if min(abs(result.x[i] - bounds[i][0]),
                             abs(result.x[i] - bounds[i][1])) < 1e-6)
    return FitReport(theta, float(-result.fun * count), bool(result.success), int(result.nit),
                     str(result.message), at_bounds, float(max(jitters)))


@dataclass
class Posterior:
    """The GP conditioned on `points` (exact): means and variances anywhere, grids fast."""

    kernel: SpaceTimeKernel
    theta: dict[str, float]
    points: Points
    jitter: float = field(init=False)

    def __post_init__(self) -> None:
        if len(self.points) < 1:
            raise GPError("posterior: no points to condition on")
        order = np.argsort(self.points.t_days, kind="stable")   # group points by day
        p = self.points
        noise = p.noise(self.theta, self.kernel)[order]
        self.points = Points(p.x_m[order], p.y_m[order], p.t_days[order], p.value_mm[order])
        self._theta_t = as_tensors(self.theta)
        x = torch.as_tensor(self.points.inputs)
        covariance = (self.kernel.covariance(x, x, self._theta_t)
                      + torch.diag(torch.as_tensor(noise)))
        self._factor, self.jitter = _cholesky(covariance, "posterior")
        y = torch.as_tensor(np.asarray(self.points.value_mm, np.float64))
        self._alpha = torch.cholesky_solve(y[:, None], self._factor)[:, 0]
        self._days, self._day_of = np.unique(self.points.t_days, return_inverse=True)

    def predict(self, inputs: np.ndarray, variance: bool = True,
                ) -> tuple[np.ndarray, np.ndarray | None]:
        """Latent mean and variance at arbitrary points (n, 3): the dense reference."""
        x = torch.as_tensor(self.points.inputs)
        cross = self.kernel.covariance(torch.as_tensor(np.asarray(inputs, np.float64)), x,
                                       self._theta_t)
        mean = (cross @ self._alpha).numpy()
        if not variance:
            return mean, None
        solved = torch.linalg.solve_triangular(self._factor, cross.T, upper=False)
        prior = self.kernel.prior_variance(np.asarray(inputs)[:, 2], self.theta)
        return mean, np.maximum(prior - torch.sum(solved**2, dim=0).numpy(), 0.0)

    def predict_grid(self, xs_m: np.ndarray, ys_m: np.ndarray, ts_days: np.ndarray,
                     variance: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Latent mean and variance (T, M, N) on the grid xs (M) x ys (N) at times ts (T)."""
        xs, ys, ts = (torch.as_tensor(np.asarray(a, np.float64)) for a in (xs_m, ys_m, ts_days))
        p, theta = self.points, self._theta_t
        px, py = torch.as_tensor(p.x_m), torch.as_tensor(p.y_m)
        days = torch.as_tensor(self._days)
        cells = len(xs) * len(ys)
        spatial, weights = [], []   # per term: (M*N, n) block (None: constant) and (T, m)
        for term in self.kernel.terms:
            if isinstance(term.x, Constant) and isinstance(term.y, Constant):
                spatial.append(None)
            else:
                spatial.append((term.x.matrix(xs, px, theta)[:, None, :]
                                * term.y.matrix(ys, py, theta)[None, :, :]).reshape(cells, -1))
            weights.append(theta[term.scale] * term.t.matrix(ts, days, theta))   # (T, m)
        day_of = torch.as_tensor(self._day_of)
        mean = torch.zeros(cells, len(ts), dtype=torch.float64)
        for a, w in zip(spatial, weights, strict=True):
            time_part = (w[:, day_of] * self._alpha[None, :]).T                   # (n, T)
            mean += time_part.sum(dim=0)[None, :] if a is None else a @ time_part
        shape = (len(ts), len(xs), len(ys))
        mean_grid = mean.T.reshape(shape).numpy()
        if not variance:
            return mean_grid, None
        quadratic = self._grid_quadratic(spatial, torch.cat(weights, dim=1).numpy(), cells)
        prior = self.kernel.prior_variance(np.asarray(ts_days, np.float64), self.theta)
        latent = np.maximum(prior[:, None] - quadratic, 0.0)
        return mean_grid, latent.reshape(shape)

    def _grid_quadratic(self, spatial: list[torch.Tensor | None], weights: np.ndarray,
                        cells: int) -> np.ndarray:
        """k*^T K^-1 k* for every cell and time, (T, M*N), from per-day blocks: with k* =
        sum_r A_r[p, :] w_r[t, day(:)], the form is the sum over (r, d), (r', d') of
        w_r[t, d] w_r'[t, d'] G[p, (r, d), (r', d')], G the day-block quadratic forms of K^-1.
        A spatially constant term (A_r = 1) has blocks that are sums of K^-1's entries."""
        inverse = torch.cholesky_inverse(self._factor)
        m = len(self._days)
        starts = np.searchsorted(self._day_of, np.arange(m + 1))
        indicator = np.zeros((len(self._day_of), m))
        indicator[np.arange(len(self._day_of)), self._day_of] = 1.0
        blocks = np.empty((cells, len(spatial) * m, len(spatial) * m))

        def at(r: int) -> slice:
            return slice(r * m, (r + 1) * m)

        for r, a in enumerate(spatial):
            if a is None:
                continue
            for d in range(m):
                group = slice(int(starts[d]), int(starts[d + 1]))
                z = (a[:, group] @ inverse[group, :]).numpy()                 # (P, n)
                for r2, a2 in enumerate(spatial):
                    row = blocks[:, r * m + d, at(r2)]
                    if a2 is None:
                        row[:] = z @ indicator
                    elif r2 >= r:
                        row[:] = np.add.reduceat(z * a2.numpy(), starts[:-1], axis=1)
            for r2 in range(r):
                if spatial[r2] is not None:
                    blocks[:, at(r), at(r2)] = blocks[:, at(r2), at(r)].transpose(0, 2, 1)
        for r, a in enumerate(spatial):
            if a is not None:
                continue
            for r2, a2 in enumerate(spatial):
                if a2 is None:
                    blocks[:, at(r), at(r2)] = indicator.T @ inverse.numpy() @ indicator
                else:
                    blocks[:, at(r), at(r2)] = blocks[:, at(r2), at(r)].transpose(0, 2, 1)
        pairs = (weights[:, :, None] * weights[:, None, :]).reshape(len(weights), -1)
        return (blocks.reshape(cells, -1) @ pairs.T).T
