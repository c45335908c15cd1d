"""The Gaussian-process forecaster of the paper's second comparison: a GP over (x, y, t)
conditioned on random pixels of the alpha input maps, predicting the frames after them.

Frame i of a sequence (inputs 0..alpha-1, then the predicted frames) sits at
t = (i - (alpha - 1)) delta days, so the forecast origin (the last input) is t = 0, and cell
(r, c) at x = (r + 1/2) cell, y = (c + 1/2) cell metres. The GP models the residual from a prior
mean: `climatology`, the training years' mean height on each frame's day of year (the paper's
"mean kernel from the historical data"), or `shifted_climatology`, the last input map moved by
the climatological change since its day (the `climatology` baseline). Predictive spreads are
of an observed pixel (latent variance plus the kernel's noise), as the truth maps are pixels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from pasture.gp.kernels import SpaceTimeKernel
from pasture.gp.regression import FitReport, GPError, Points, Posterior, fit_hyperparameters
from pasture.registry import get_prior


@dataclass(frozen=True)
class GPForecaster:
    """A fitted kernel (theta) and how it is fed: `points` random pixels across the inputs."""

    kernel: SpaceTimeKernel
    theta: dict[str, float]
    prior: str
    points: int
    delta: int
    cell_m: float

    def times(self, frames: np.ndarray | Sequence[int], alpha: int) -> np.ndarray:
        """Days from the forecast origin of sequence frames (0..alpha-1 are the inputs)."""
        return (np.asarray(frames, np.float64) - (alpha - 1)) * self.delta

    def centres(self, cells: np.ndarray) -> np.ndarray:
        return (np.asarray(cells, np.float64) + 0.5) * self.cell_m

    def prior_mean(self, inputs_mm: np.ndarray, days_of_year: np.ndarray,
                   climatology_mm: np.ndarray) -> np.ndarray:
        """Prior mean of every frame whose day of year is given (inputs first), broadcastable
        to (frames, M, N)."""
        return get_prior(self.prior)(np.asarray(inputs_mm, np.float64), days_of_year,
                                     climatology_mm)

    def training_points(self, inputs_mm: np.ndarray, prior_mm: np.ndarray,
                        rng: np.random.Generator) -> Points:
        """`points` distinct pixels drawn uniformly across the alpha input maps, as residuals
        from the prior mean (the paper: 1,000 random points across the 15 heightmaps)."""
        inputs = np.asarray(inputs_mm, np.float64)
        alpha, rows, cols = inputs.shape
        total = inputs.size
        if self.points > total:
            raise GPError(f"GP training set: {self.points} points asked from {alpha} maps of "
                          f"{rows} x {cols} = {total} pixels")
        bad = ~np.isfinite(inputs)
        if bad.any():
            raise GPError(f"GP inputs: {int(bad.sum())} pixels are NaN or infinite (first at "
                          f"frame, row, col {tuple(int(i) for i in np.argwhere(bad)[0])})")
        flat = np.sort(rng.choice(total, size=self.points, replace=False))
        frame, row, col = np.unravel_index(flat, inputs.shape)
        prior = np.broadcast_to(prior_mm[:alpha], inputs.shape)
        return Points(self.centres(row), self.centres(col), self.times(frame, alpha),
                      inputs[frame, row, col] - prior[frame, row, col])

    def measurement_points(self, frame: np.ndarray, row: np.ndarray, col: np.ndarray,
                           value_mm: np.ndarray, noise_mm: np.ndarray, prior_mm: np.ndarray,
                           alpha: int, shape: tuple[int, int]) -> Points:
        """Measurements at sequence frames (e.g. the horizon's), with their own noise, as
        residuals from the prior mean of those frames."""
        prior = np.broadcast_to(prior_mm, (len(prior_mm), *shape))
        return Points(self.centres(row), self.centres(col), self.times(frame, alpha),
                      np.asarray(value_mm, np.float64) - prior[frame, row, col],
                      noise_var=np.square(np.asarray(noise_mm, np.float64)))

    def posterior(self, *points: Points) -> Posterior:
        """The exact posterior given training pixels and any measurements."""
        return Posterior(self.kernel, dict(self.theta),
                         Points.concatenate(points, self.theta, self.kernel))

    def predict(self, posterior: Posterior, frames: np.ndarray, alpha: int, shape: tuple[int, int],
                prior_mm: np.ndarray, variance: bool = True,
                ) -> tuple[np.ndarray, np.ndarray | None]:
        """Mean (clipped at 0) and pixel std (mm) of sequence frames `frames` (len F, M, N)."""
        rows, cols = shape
        mean, latent = posterior.predict_grid(self.centres(np.arange(rows)),
                                              self.centres(np.arange(cols)),
                                              self.times(frames, alpha), variance)
        mean_mm = np.maximum(mean + prior_mm[np.asarray(frames)], 0.0)
        if latent is None:
            return mean_mm, None
        return mean_mm, np.sqrt(latent + float(self.theta[self.kernel.noise]))


def fit_forecaster(base: GPForecaster, windows: Sequence[tuple[np.ndarray, np.ndarray]],
                   climatology_mm: np.ndarray, rng: np.random.Generator,
                   max_iterations: int) -> tuple[GPForecaster, FitReport]:
    """`base` with hyperparameters maximising the summed exact marginal likelihood of one
    pixel draw from each window's input maps; `windows` are (inputs (alpha, M, N), days of
    year of the inputs) pairs, e.g. from validation years."""
    datasets = [base.training_points(inputs, base.prior_mean(inputs, days, climatology_mm), rng)
                for inputs, days in windows]
    report = fit_hyperparameters(base.kernel, datasets, max_iterations)
    return replace(base, theta=report.theta), report
