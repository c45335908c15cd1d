"""Space-time covariance kernels for the Gaussian-process forecaster, by name (`get_kernel`).

Every kernel is a sum of separable terms plus white noise,
k((x, y, t), (x', y', t')) = sum_r s_r k_x,r(x, x') k_y,r(y, y') k_t,r(t, t') + noise delta,
with x, y in metres and t in days. Separable terms are what make the work exact and cheap on a
grid: over M x N cells and T days a term's covariance is the Kronecker product Kt (x) Kx (x) Ky,
and a factor that is exactly low-rank (a constant, a linear trend) gives a low-rank term.

- `paper`: the paper's composite, a 2-D squared-exponential in (x, y) plus a linear kernel in t
  plus noise: s_space SE(x) SE(y) + s_slope (t - c)(t' - c). Time enters only through the
  rank-1 linear term, so the field at one place is the same on every day up to a common linear
  trend: a measurement on one day nearly fixes that place on every day, and mutual information
  cannot tell deployment days apart (it sees no reason to wait or to hurry).
- `product`: s SE-or-Matern(x) SE-or-Matern(y) Matern(t) + noise: space and time interact, so
  a measurement informs nearby days more than distant ones. A spatial Matern is the product of
  1-D Materns in x and y (an isotropic Matern would not factor over the grid's axes); the
  squared-exponential is isotropic and separable at once.

Hyperparameters are positive (fitted on a log scale) except the linear term's offset c.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial

from typing import TYPE_CHECKING

import numpy as np

from pasture.registry import STATIONARY_SHAPES

if TYPE_CHECKING:  # imported where kernels compute: params builds kernels to validate them
    import torch

Theta = Mapping[str, float]


@dataclass(frozen=True)
class DataScale:
    """What initial hyperparameters are scaled from: the training residuals' variance, the
    span of the training times (days) and of the field (m)."""

    variance_mm2: float
    span_days: float
    extent_m: float


@dataclass(frozen=True)
class Hyperparameter:
    """A fitted value: its starting value and search interval from the data's scale, and
    whether it is optimised as its logarithm (positive). Callables are partials of module
    functions, so a kernel pickles (trials run in worker processes)."""

    name: str
    initial: Callable[[DataScale], float]
    bounds: Callable[[DataScale], tuple[float, float]]
    log: bool = True


def as_tensors(theta: Theta) -> dict[str, torch.Tensor]:
    """Hyperparameters as float64 scalar tensors (what the kernels compute with)."""
    import torch

    return {k: torch.tensor(float(v), dtype=torch.float64) for k, v in theta.items()}


class Factor:
    """A covariance on one coordinate (x, y or t)."""

    def matrix(self, a: torch.Tensor, b: torch.Tensor, theta: Mapping[str, torch.Tensor],
               ) -> torch.Tensor:
        raise NotImplementedError

    def low_rank(self, a: np.ndarray, theta: Theta) -> np.ndarray | None:
        """U with U U^T = matrix(a, a) exactly, where the factor has a small exact rank."""
        return None

    def numpy(self, a: np.ndarray, b: np.ndarray, theta: Theta) -> np.ndarray:
        import torch

        return self.matrix(torch.as_tensor(a, dtype=torch.float64),
                           torch.as_tensor(b, dtype=torch.float64), as_tensors(theta)).numpy()


@dataclass(frozen=True)
class Constant(Factor):
    """1 for every pair: the term does not vary along this coordinate."""

    def matrix(self, a, b, theta):
        import torch

        return torch.ones(len(a), len(b), dtype=torch.float64)

    def low_rank(self, a, theta):
        return np.ones((len(a), 1))


@dataclass(frozen=True)
class Linear(Factor):
    """(a - c)(b - c): a trend along the coordinate, rank 1."""

    offset: str

    def matrix(self, a, b, theta):
        c = theta[self.offset]
        return (a - c)[:, None] * (b - c)[None, :]

    def low_rank(self, a, theta):
        return (np.asarray(a, np.float64) - float(theta[self.offset]))[:, None]




@dataclass(frozen=True)
class Stationary(Factor):
    """A correlation of the distance |a - b| with length-scale `length` (1 at distance 0)."""

    shape: str
    length: str

    def __post_init__(self) -> None:
        if self.shape not in STATIONARY_SHAPES:
            raise ValueError(f"unknown stationary shape {self.shape!r}; known: "
                             f"{', '.join(STATIONARY_SHAPES)}")

    def matrix(self, a, b, theta):
        import torch

        r = torch.abs(a[:, None] - b[None, :]) / theta[self.length]
        if self.shape == "squared_exponential":
            return torch.exp(-0.5 * r**2)
        if self.shape == "matern12":
            return torch.exp(-r)
        if self.shape == "matern32":
            s = np.sqrt(3.0) * r
            return (1.0 + s) * torch.exp(-s)
        s = np.sqrt(5.0) * r
        return (1.0 + s + s**2 / 3.0) * torch.exp(-s)


@dataclass(frozen=True)
class Term:
    """s * kx(x, x') * ky(y, y') * kt(t, t'), s the hyperparameter named `scale`."""

    scale: str
    x: Factor
    y: Factor
    t: Factor


@dataclass(frozen=True)
class SpaceTimeKernel:
    """A sum of separable terms plus white noise (`noise`), and its hyperparameters."""

    name: str
    terms: tuple[Term, ...]
    hyperparameters: tuple[Hyperparameter, ...]
    noise: str = "noise_var"

    def covariance(self, a: torch.Tensor, b: torch.Tensor, theta: Mapping[str, torch.Tensor],
                   ) -> torch.Tensor:
        """Noise-free covariance between points a (n, 3) and b (m, 3) of (x, y, t)."""
        import torch

        total = torch.zeros(len(a), len(b), dtype=torch.float64)
        for term in self.terms:
            total = total + theta[term.scale] * (term.x.matrix(a[:, 0], b[:, 0], theta)
                                                 * term.y.matrix(a[:, 1], b[:, 1], theta)
                                                 * term.t.matrix(a[:, 2], b[:, 2], theta))
        return total

    def covariance_numpy(self, a: np.ndarray, b: np.ndarray, theta: Theta) -> np.ndarray:
        import torch

        return self.covariance(torch.as_tensor(a, dtype=torch.float64),
                               torch.as_tensor(b, dtype=torch.float64), as_tensors(theta)).numpy()

    def prior_variance(self, t: np.ndarray, theta: Theta) -> np.ndarray:
        """Noise-free variance k(p, p) at times t (stationary in space, so the same at every
        place)."""
        zero = np.zeros(1)
        total = np.zeros(len(t))
        for term in self.terms:
            diagonal = np.diag(term.t.numpy(t, t, theta)) if len(t) else np.zeros(0)
            total += float(theta[term.scale]) * float(term.x.numpy(zero, zero, theta)[0, 0]) \
                * float(term.y.numpy(zero, zero, theta)[0, 0]) * diagonal
        return total

    def initial(self, scale: DataScale) -> dict[str, float]:
        return {h.name: float(h.initial(scale)) for h in self.hyperparameters}


def _unit(scale: DataScale, unit: str) -> float:
    span = max(scale.span_days, 1.0)
    return {"variance": scale.variance_mm2, "extent": scale.extent_m, "span": span,
            "slope": scale.variance_mm2 / span**2, "one": 1.0}[unit]


def _scaled(unit: str, factor: float, scale: DataScale) -> float:
    return factor * _unit(scale, unit)


def _interval(unit: str, low: tuple[float, float], high: tuple[float, float],
              scale: DataScale) -> tuple[float, float]:
    """(low[0] u + low[1], high[0] u + high[1]) for the unit u of `scale`."""
    u = _unit(scale, unit)
    return low[0] * u + low[1], high[0] * u + high[1]


def _variance(name: str) -> Hyperparameter:
    return Hyperparameter(name, partial(_scaled, "variance", 0.5),
                          partial(_interval, "variance", (1e-4, 1e-6), (1e2, 1.0)))


def _noise() -> Hyperparameter:
    return Hyperparameter("noise_var", partial(_scaled, "variance", 0.5),
                          partial(_interval, "variance", (1e-6, 1e-4), (10.0, 1.0)))


def _length_m() -> Hyperparameter:
    return Hyperparameter("length_m", partial(_scaled, "extent", 0.1),
                          partial(_interval, "extent", (1e-3, 0.0), (10.0, 0.0)))


def paper_kernel() -> SpaceTimeKernel:
    """The paper's SE(x, y) + linear(t) + noise."""
    space = Stationary("squared_exponential", "length_m")
    return SpaceTimeKernel("paper", (
        Term("space_var", space, space, Constant()),
        Term("slope_var", Constant(), Constant(), Linear("time_offset_days")),
    ), (
        _variance("space_var"),
        _length_m(),
        Hyperparameter("slope_var", partial(_scaled, "slope", 0.1),
                       partial(_interval, "slope", (1e-8, 1e-12), (1e2, 1.0))),
        Hyperparameter("time_offset_days", partial(_scaled, "span", -1.0),
                       partial(_interval, "span", (-100.0, 0.0), (100.0, 0.0)), log=False),
        _noise(),
    ))


def product_kernel(spatial: str = "squared_exponential",
                   temporal: str = "matern32") -> SpaceTimeKernel:
    """s k(x) k(y) Matern(t) + noise, separable over the grid's axes."""
    if not temporal.startswith("matern"):
        raise ValueError(f"product kernel: temporal must be a Matern, got {temporal!r}")
    space = Stationary(spatial, "length_m")
    return SpaceTimeKernel("product", (
        Term("signal_var", space, space, Stationary(temporal, "time_scale_days")),
    ), (
        _variance("signal_var"),
        _length_m(),
        Hyperparameter("time_scale_days", partial(_scaled, "span", 1.0),
                       partial(_interval, "span", (0.0, 0.05), (1e3, 0.0))),
        _noise(),
    ))


