"""The dynamic GMM: GP weight paths, bases, mean matching, clipping and determinism."""

from __future__ import annotations

import numpy as np
import pytest

from pasture.grid import FieldGrid
from pasture.synthesis.gmm import Basis, basis_maps, basis_weights, synthesize_into
from pasture.synthesis.gp import circulant_eigenvalues, sample_paths, squared_exponential

BASES = [Basis((5.0, 5.0), 1.25, 4.167, 1.2), Basis((8.0, 8.0), 1.75, 6.667, 1.2),
         Basis((1.0, 9.0), 2.5, 4.167, 1.4)]


def test_gp_paths_have_the_kernel_covariance():
    rng = np.random.default_rng(3)
    paths = sample_paths(6000, 200, variance=2.0, length_scale=22.0, rng=rng)
    assert paths.shape == (6000, 200)
    empirical = np.cov(paths, rowvar=False)
    lags = np.abs(np.arange(200)[:, None] - np.arange(200)[None, :])
    np.testing.assert_allclose(empirical, squared_exponential(lags, 2.0, 22.0), atol=0.12)
    assert empirical[50, 72] == pytest.approx(2.0 * np.exp(-0.5), abs=0.1)
    assert np.abs(paths.mean()) < 0.05


def test_circulant_embedding_is_positive_and_small():
    eigenvalues = circulant_eigenvalues(11323, 2.0, 22.0)
    assert eigenvalues.min() >= 0
    assert eigenvalues.size == 16384 + 1  # rfft of the 32768 embedding: O(T), no T x T matrix


def test_paths_are_reproducible_and_independent():
    a = sample_paths(3, 1000, 2.0, 22.0, np.random.default_rng(1))
    b = sample_paths(3, 1000, 2.0, 22.0, np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)
    assert abs(np.corrcoef(a)[0, 1]) < 0.35  # independent paths over ~45 length-scales


def test_basis_maps_peak_at_their_centres():
    grid = FieldGrid(100, 100, 10.0, 10.0)
    maps = basis_maps(grid, BASES)
    assert maps.shape == (3, 100, 100)
    peak = np.unravel_index(np.argmax(maps[0]), maps[0].shape)
    assert peak in {(49, 49), (49, 50), (50, 49), (50, 50)}
    assert maps[0].max() == pytest.approx(4.167, rel=1e-2)
    # x runs along the first axis: the (8, 8) basis peaks near row 80, column 80
    assert np.unravel_index(np.argmax(maps[1]), maps[1].shape) in {(79, 79), (79, 80), (80, 79),
                                                                   (80, 80)}
    rectangular = basis_maps(FieldGrid(64, 80, 6.4, 16.0), BASES)
    assert rectangular.shape == (3, 64, 80)


def test_weights_are_non_negative_with_multipliers():
    weights = basis_weights(3000, BASES, 2.0, 22.0, np.random.default_rng(0))
    assert weights.shape == (3000, 3)
    assert weights.min() == pytest.approx(0.0, abs=1e-12)
    assert (weights >= 0).all()


def synthesize(history, grid=FieldGrid(40, 30, 10.0, 10.0), seed=5, chunk_days=16, std=3.0):
    rng = np.random.default_rng(seed)
    maps = basis_maps(grid, BASES)
    weights = basis_weights(len(history), BASES, 2.0, 22.0, rng)
    noisy = np.zeros((len(history), grid.rows, grid.cols), np.float32)
    truth = np.zeros_like(noisy)
    result = synthesize_into(np.asarray(history, float), weights, maps, 5.0, std, rng, noisy,
                             truth, chunk_days)
    return noisy, truth, result


def test_maps_match_the_history_mean_and_never_go_negative():
    history = 80 + 60 * np.sin(np.linspace(0, 6 * np.pi, 300))  # 20..140 mm
    noisy, truth, result = synthesize(history)
    assert noisy.min() >= 0 and truth.min() >= 0
    unclipped = truth.min(axis=(1, 2)) > 0
    np.testing.assert_allclose(truth.mean(axis=(1, 2))[unclipped], history[unclipped], atol=1e-3)
    np.testing.assert_allclose(result.noisy_mean_mm, noisy.mean(axis=(1, 2)), atol=1e-3)
    residual = (noisy - truth)[history > 60]
    assert abs(residual.mean()) < 0.05  # the noise mean is absorbed by the mean matching
    assert residual.std() == pytest.approx(3.0, rel=0.03)


def test_low_history_is_clipped_at_zero():
    noisy, truth, _ = synthesize(np.full(20, 2.0))
    assert truth.min() == 0.0 and noisy.min() == 0.0


def test_same_seed_same_maps_and_chunking_does_not_matter():
    history = np.linspace(30, 150, 100)
    first = synthesize(history, chunk_days=7)
    second = synthesize(history, chunk_days=64)
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])
    other = synthesize(history, seed=6)
    assert not np.array_equal(first[0], other[0])


def test_shape_mismatches_are_refused():
    grid = FieldGrid(10, 10, 1.0, 1.0)
    maps = basis_maps(grid, BASES)
    out = np.zeros((5, 10, 10), np.float32)
    with pytest.raises(ValueError, match=r"weights shape \(4, 3\) != \(days, bases\) \(5, 3\)"):
        synthesize_into(np.ones(5), np.ones((4, 3)), maps, 0, 1, np.random.default_rng(0),
                        out, out.copy())
    with pytest.raises(ValueError, match="non-finite"):
        synthesize_into(np.array([1, np.nan, 1, 1, 1.0]), np.ones((5, 3)), maps, 0, 1,
                        np.random.default_rng(0), out, out.copy())


class _Sizes:
    """An output that keeps only the number of days of each block written to it."""

    def __init__(self, shape) -> None:
        self.shape, self.blocks = shape, []

    def __setitem__(self, days: slice, block: np.ndarray) -> None:
        self.blocks.append(block.shape[0])


def test_a_year_goes_out_a_chunk_of_days_at_a_time_and_need_not_be_kept():
    """A large field's year is made chunk by chunk into any writer (here one that keeps
    nothing): the per-day means are those of the stored maps."""
    history = np.linspace(30, 150, 50)
    grid = FieldGrid(40, 30, 10.0, 10.0)
    noisy, truth, stored = synthesize(history, grid=grid, chunk_days=16)
    rng = np.random.default_rng(5)
    maps = basis_maps(grid, BASES)
    weights = basis_weights(len(history), BASES, 2.0, 22.0, rng)
    sizes = (_Sizes(noisy.shape), _Sizes(truth.shape))
    result = synthesize_into(history, weights, maps, 5.0, 3.0, rng, *sizes, chunk_days=16)
    assert sizes[0].blocks == sizes[1].blocks == [16, 16, 16, 2]
    np.testing.assert_array_equal(result.noisy_mean_mm, stored.noisy_mean_mm)
    np.testing.assert_array_equal(result.truth_mean_mm, stored.truth_mean_mm)
