"""Stationary Gaussian-process paths on a regular grid in O(T log T) by circulant embedding.

The covariance row is embedded in a circulant matrix of size m >= 2(T - 1), whose eigenvalues
are the FFT of that row; complex white noise scaled by their square roots and transformed back
gives two independent exact samples per FFT. No T x T matrix is ever formed.
"""

from __future__ import annotations

import numpy as np


def squared_exponential(lags: np.ndarray, variance: float, length_scale: float) -> np.ndarray:
    return variance * np.exp(-0.5 * (lags / length_scale) ** 2)


def circulant_eigenvalues(
    n_points: int, variance: float, length_scale: float, tolerance: float = 1e-9
) -> np.ndarray:
    """Eigenvalues of the smallest power-of-two embedding that is positive semi-definite.

    Round-off negatives below `tolerance * max` are set to zero; a larger negative eigenvalue
    doubles the embedding (and fails past 64x, which a squared-exponential kernel never needs).
    """
    size = 1 << max(1, int(np.ceil(np.log2(2 * max(n_points - 1, 1)))))
    for _ in range(7):
        lags = np.minimum(np.arange(size), size - np.arange(size)).astype(float)
        eigenvalues = np.fft.rfft(squared_exponential(lags, variance, length_scale)).real
        floor = -tolerance * eigenvalues.max()
        if eigenvalues.min() >= floor:
            return np.clip(eigenvalues, 0.0, None)
        size *= 2
    raise ValueError(
        f"no positive semi-definite circulant embedding for {n_points} points "
        f"(length scale {length_scale})"
    )


def sample_paths(
    n_paths: int,
    n_points: int,
    variance: float,
    length_scale: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """`n_paths` independent zero-mean GP paths of `n_points` unit-spaced steps: (n_paths, T)."""
    if n_paths < 1 or n_points < 1:
        raise ValueError(f"need at least one path and one point, got {n_paths} x {n_points}")
    half_spectrum = circulant_eigenvalues(n_points, variance, length_scale)
    size = 2 * (half_spectrum.size - 1)
    spectrum = np.concatenate([half_spectrum, half_spectrum[-2:0:-1]])
    scale = np.sqrt(spectrum / size)
    n_pairs = (n_paths + 1) // 2
    noise = rng.standard_normal((n_pairs, size)) + 1j * rng.standard_normal((n_pairs, size))
    field = np.fft.fft(scale * noise, axis=1)
    paths = np.concatenate([field.real, field.imag], axis=0)[:n_paths, :n_points]
    return np.ascontiguousarray(paths)
