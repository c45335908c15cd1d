"""The dynamic Gaussian mixture of the paper (section "Pasture Environment Data Synthesis").

G_t(x, y) = sum_b w_b(t) K_b exp(-|(x, y) - c_b|^2 / (2 s_b^2)); each weight path is a 1-D GP
over the whole multi-year series, shifted once so every weight is >= 0, then multiplied by the
basis multiplier. Per day the map is shifted so its mean equals that day's historical height and
clipped at 0; the noisy map adds i.i.d. Gaussian pixel noise before the shift. The noise-free map
is the ground truth a LiDAR flight would see.

Maps are (M, N) arrays with x along the first axis and y along the second; cell (i, j) has its
centre at ((i + 0.5) dx, (j + 0.5) dy).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pasture.grid import FieldGrid
from pasture.synthesis.gp import sample_paths


@dataclass(frozen=True)
class Basis:
    centre_m: tuple[float, float]
    length_scale_m: float
    amplitude: float
    multiplier: float


def basis_maps(grid: FieldGrid, bases: list[Basis]) -> np.ndarray:
    """K_b exp(-|x - c_b|^2 / (2 s_b^2)) on the grid: (B, M, N)."""
    x, y = grid.cell_centres()
    maps = np.empty((len(bases), grid.rows, grid.cols))
    for index, basis in enumerate(bases):
        dx2 = (x - basis.centre_m[0])[:, None] ** 2
        dy2 = (y - basis.centre_m[1])[None, :] ** 2
        maps[index] = basis.amplitude * np.exp(-(dx2 + dy2) / (2.0 * basis.length_scale_m**2))
    return maps


def basis_weights(
    n_days: int,
    bases: list[Basis],
    variance: float,
    length_scale_days: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Daily weights (T, B): GP paths, one global shift to >= 0, then the multipliers."""
    paths = sample_paths(len(bases), n_days, variance, length_scale_days, rng)
    paths -= paths.min()
    multipliers = np.array([basis.multiplier for basis in bases])
    return (paths * multipliers[:, None]).T.copy()


@dataclass(frozen=True)
class SynthesisResult:
    """Per-day map means (mm) of the noisy and of the noise-free maps."""

    noisy_mean_mm: np.ndarray
    truth_mean_mm: np.ndarray


def synthesize_into(
    history_mm: np.ndarray,
    weights: np.ndarray,
    bases: np.ndarray,
    noise_mean_mm: float,
    noise_std_mm: float,
    rng: np.random.Generator,
    noisy_out: np.ndarray,
    truth_out: np.ndarray,
    chunk_days: int = 64,
    on_chunk: Callable[[int], None] | None = None,
) -> SynthesisResult:
    """Fill `noisy_out` and `truth_out` (T, M, N) a chunk of days at a time: arrays, memory
    maps, or any writer that takes `out[start:stop] = block` of whole days.

    `history_mm` (T,) is the target mean height per day, `weights` (T, B) and `bases` (B, M, N).
    The noise is drawn day after day from `rng`, so `chunk_days` changes memory use, not maps;
    `on_chunk(days_done)` is called after each chunk (progress reporting).
    """
    n_days = history_mm.shape[0]
    n_bases, rows, cols = bases.shape
    if weights.shape != (n_days, n_bases):
        raise ValueError(f"weights shape {weights.shape} != (days, bases) {(n_days, n_bases)}")
    for name, out in (("noisy_out", noisy_out), ("truth_out", truth_out)):
        if out.shape != (n_days, rows, cols):
            raise ValueError(f"{name} shape {out.shape} != {(n_days, rows, cols)}")
    if not np.all(np.isfinite(history_mm)):
        raise ValueError("history_mm has non-finite values")
    flat_bases = bases.reshape(n_bases, rows * cols).astype(np.float32)
    noisy_mean = np.empty(n_days)
    truth_mean = np.empty(n_days)
    for start in range(0, n_days, chunk_days):
        stop = min(start + chunk_days, n_days)
        target = history_mm[start:stop].astype(np.float64)
        field = weights[start:stop].astype(np.float32) @ flat_bases
        truth = _match_mean_and_clip(field.copy(), target)
        truth_out[start:stop] = truth.reshape(stop - start, rows, cols)
        truth_mean[start:stop] = truth.mean(axis=1, dtype=np.float64)
        noise = rng.standard_normal(field.shape, dtype=np.float32)
        noise *= np.float32(noise_std_mm)
        noise += np.float32(noise_mean_mm)
        field += noise
        noisy = _match_mean_and_clip(field, target)
        noisy_out[start:stop] = noisy.reshape(stop - start, rows, cols)
        noisy_mean[start:stop] = noisy.mean(axis=1, dtype=np.float64)
        if on_chunk is not None:
            on_chunk(stop - start)
    return SynthesisResult(noisy_mean_mm=noisy_mean, truth_mean_mm=truth_mean)


def _match_mean_and_clip(field: np.ndarray, target_mm: np.ndarray) -> np.ndarray:
    shift = target_mm - field.mean(axis=1, dtype=np.float64)
    field += shift.astype(np.float32)[:, None]
    np.maximum(field, np.float32(0.0), out=field)
    return field


def relief_p95(truth: np.ndarray, truth_mean: np.ndarray, n_sample: int = 200) -> float:
    """95th percentile of |map - map mean| over a sample of days: the field's spatial relief."""
    frames = np.linspace(0, len(truth_mean) - 1, min(n_sample, len(truth_mean))).astype(int)
    return float(np.percentile(np.abs(truth[frames] - truth_mean[frames, None, None]), 95))
