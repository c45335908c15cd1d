"""GP forecaster and mutual-information placement speed, against dense baselines in the same
process.

- GP fit: hyperparameters of each kernel by exact marginal likelihood on 1,000 points drawn from
  the kernel itself (target <= 10 s), with the gradient through the covariance in closed form
  (the project's) against autograd back through the Cholesky factorisation (the naive way).
- GP prediction: 15 frames of 100 x 100 with variances from the 1,000 points, by day blocks
  (target <= 2 s), against the dense per-point prediction (K* (K + N)^-1 per grid point).
- MI: the exact lazy greedy on the full 100 x 100 x 15 grid, 768 picks (12 days x 64; target
  <= 60 s), and on a `--dense-side` grid both by structure and by the dense method (the full
  covariance and its inverse in memory, the same greedy with rank-one updates), with the
  largest gain difference between the two.

Its last line is one JSON object of the figures. Run: `python bench/gp_mi.py`.
"""

from __future__ import annotations

import argparse
import json
import time
from contextlib import contextmanager

import numpy as np
import torch

from pasture.gp import regression
from pasture.registry import get_kernel
from pasture.gp.regression import Points, Posterior, fit_hyperparameters
from pasture.planning.greedy import greedy
from pasture.planning.mutual_information import MutualInformation
from pasture.planning.problem import Budget, Instance, Robots

THETAS = {"paper": {"space_var": 160.0, "length_m": 1.8, "slope_var": 0.2,
                    "time_offset_days": -16.0, "noise_var": 10.0},
          "product": {"signal_var": 200.0, "length_m": 1.9, "time_scale_days": 55.0,
                      "noise_var": 9.0}}   # about what gp_fit finds on the default pipeline


def timed(function, *args, **kwargs):
    started = time.perf_counter()
    result = function(*args, **kwargs)
    return time.perf_counter() - started, result


def autograd_lml(kernel, theta, points):
    """`regression._lml` the naive way: the likelihood itself as the surrogate (weight 1), so
    the fit's backward pass goes through the Cholesky factorisation."""
    x = torch.as_tensor(points.inputs)
    y = torch.as_tensor(np.asarray(points.value_mm, np.float64))
    covariance = kernel.covariance(x, x, theta) + torch.diag(
        theta[kernel.noise] * torch.ones(len(points), dtype=torch.float64))
    factor, jitter = regression._cholesky(covariance, "marginal likelihood")
    alpha = torch.cholesky_solve(y[:, None], factor)[:, 0]
    value = (-0.5 * y @ alpha - torch.sum(torch.log(torch.diagonal(factor)))
             - 0.5 * len(points) * np.log(2 * np.pi))
    return value, float(value.detach()), torch.ones((), dtype=torch.float64), jitter


@contextmanager
def naive_gradient():
    project = regression._lml
    regression._lml = autograd_lml
    try:
        yield
    finally:
        regression._lml = project


def drawn_points(name: str, count: int, rng: np.random.Generator) -> Points:
    """`count` pixels of a 10 m field on 15 days, values drawn from the kernel."""
    x, y = rng.integers(0, 100, count) * 0.1 + 0.05, rng.integers(0, 100, count) * 0.1 + 0.05
    t = rng.integers(-14, 1, count).astype(float)
    points = Points(x, y, t, np.zeros(count))
    kernel, theta = get_kernel(name), THETAS[name]
    covariance = kernel.covariance_numpy(points.inputs, points.inputs, theta) \
        + theta["noise_var"] * np.eye(count)
    return Points(x, y, t, np.linalg.cholesky(covariance) @ rng.normal(size=count))


def dense_greedy(covariance: np.ndarray, days: int, per_day: int, shape) -> list[float]:
    """The dense method: the full covariance and precision in memory, the greedy's gains for
    every location by rank-one updates of both conditional variances (no structure)."""
    precision = np.linalg.inv(covariance)
    size = len(covariance)
    given = np.diag(covariance).copy()
    schur = np.diag(precision).copy()
    sigma_columns, precision_columns, gains = [], [], []
    counts = np.zeros(shape[0], int)
    chosen = np.zeros(size, bool)
    for _ in range(days * per_day):
        with np.errstate(divide="ignore", invalid="ignore"):
            gain = 0.5 * np.log(given * schur)
        open_days = counts < per_day
        if (counts > 0).sum() >= days:
            open_days &= counts > 0
        gain[chosen | ~np.repeat(open_days, size // shape[0])] = -np.inf
        flat = int(np.argmax(gain))
        gains.append(float(gain[flat]))
        g = covariance[:, flat] - sum(c * c[flat] for c in sigma_columns)
        g /= np.sqrt(g[flat])
        h = precision[:, flat] - sum(c * c[flat] for c in precision_columns)
        h /= np.sqrt(h[flat])
        sigma_columns.append(g)
        precision_columns.append(h)
        given -= g**2
        schur -= h**2
        chosen[flat] = True
        counts[flat // (size // shape[0])] += 1
    return gains


def mi_instance(side: int, per_day: int, days: int, cell_m: float) -> Instance:
    rng = np.random.default_rng(0)
    robots = Robots(rng.uniform(2, 8, per_day * days), rng.uniform(0.5, 1.5, per_day * days))
    shape = (15, side, side)
    return Instance(np.zeros(shape), np.ones(shape), robots, Budget(per_day, days), cell_m)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--dense-side", type=int, default=30)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    figures: dict[str, object] = {}
    xs = np.arange(100) * 0.1 + 0.05
    horizon = np.arange(1.0, 16.0)
    for name in ("paper", "product"):
        points = drawn_points(name, 1000, rng)
        seconds, report = timed(fit_hyperparameters, get_kernel(name), [points])
        with naive_gradient():
            naive_seconds, naive = timed(fit_hyperparameters, get_kernel(name), [points])
        figures[f"gp_fit_seconds_{name}"] = seconds
        figures[f"gp_fit_autograd_seconds_{name}"] = naive_seconds
        print(f"GP fit ({name}, 1000 points): {seconds:.2f} s, converged {report.converged} "
              f"after {report.iterations} iterations; autograd through the Cholesky "
              f"{naive_seconds:.2f} s after {naive.iterations} (ratio "
              f"{naive_seconds / seconds:.2f}); largest theta difference "
              f"{max(abs(report.theta[k] / naive.theta[k] - 1) for k in report.theta):.1e} "
              "(relative)")
        posterior = Posterior(get_kernel(name), THETAS[name], points)
        seconds, (mean, variance) = timed(posterior.predict_grid, xs, xs, horizon)
        figures[f"gp_predict_seconds_{name}"] = seconds
        grid = np.stack(np.meshgrid(horizon, xs, xs, indexing="ij"), -1).reshape(-1, 3)[:,
                                                                                     [1, 2, 0]]
        started = time.perf_counter()
        dense = [posterior.predict(chunk) for chunk in np.array_split(grid, 30)]
        figures[f"gp_predict_dense_seconds_{name}"] = time.perf_counter() - started
        difference = np.max(np.abs(np.concatenate([d[1] for d in dense]) - variance.ravel()))
        print(f"GP predict ({name}, 15 x 100 x 100 with variances): {seconds:.2f} s by day "
              f"blocks, {figures[f'gp_predict_dense_seconds_{name}']:.2f} s dense per point "
              f"(ratio {figures[f'gp_predict_dense_seconds_{name}'] / seconds:.1f}); largest "
              f"variance difference {difference:.2e} mm^2")
    for name in ("product", "paper"):
        objective = MutualInformation(get_kernel(name), THETAS[name], 1.0, 1.0)
        seconds, result = timed(greedy, mi_instance(100, 64, 12, 0.1), objective, lazy=True)
        key = "mi_full_grid_seconds" if name == "product" else "mi_full_grid_seconds_paper"
        figures[key] = seconds
        figures["mi_full_grid_picks"] = len(result.plan)
        print(f"MI greedy ({name}, 100 x 100 x 15, {len(result.plan)} picks): {seconds:.1f} s")
    side = args.dense_side
    objective = MutualInformation(get_kernel("product"), THETAS["product"], 1.0, 1.0)
    instance = mi_instance(side, 64, 12, 10.0 / side)
    structured_seconds, structured = timed(greedy, instance, objective, lazy=True)
    covariance = objective.covariance(instance).dense()
    dense_seconds, dense_gains = timed(dense_greedy, covariance, 12, 64, instance.shape)
    difference = float(np.max(np.abs(np.asarray(dense_gains) - structured.gains)
                              / np.abs(structured.gains)))
    figures |= {"mi_dense_grid": [side, side, 15], "mi_dense_seconds": dense_seconds,
                "mi_structured_seconds_at_dense_size": structured_seconds,
                "mi_dense_ratio": dense_seconds / structured_seconds,
                "mi_dense_max_rel_gain_difference": difference,
                "mi_dense_memory_gb": covariance.nbytes * 2 / 1e9}
    print(f"MI greedy on {side} x {side} x 15 (768 picks): dense {dense_seconds:.1f} s "
          f"({covariance.nbytes * 2 / 1e9:.1f} GB for the covariance and its inverse), "
          f"structured {structured_seconds:.1f} s (ratio {dense_seconds / structured_seconds:.1f})"
          f"; largest relative gain difference {difference:.1e}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
