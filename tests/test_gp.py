"""The Gaussian-process forecaster: kernels by known values, exact posteriors against dense
textbook algebra, the marginal likelihood, the fit, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal

from pasture.forecasting.gp import GPFieldForecaster
from pasture.forecasting.interface import Inputs
from pasture.gp.forecast import GPForecaster
from pasture.registry import KERNELS, UnknownMethodError, get_kernel
from pasture.gp.regression import (
    GPError,
    Points,
    Posterior,
    _lml,
    fit_hyperparameters,
    log_marginal_likelihood,
)

PAPER_THETA = {"space_var": 40.0, "length_m": 0.8, "slope_var": 0.5, "time_offset_days": -3.0,
               "noise_var": 4.0}
PRODUCT_THETA = {"signal_var": 40.0, "length_m": 0.8, "time_scale_days": 4.0, "noise_var": 4.0}


def random_points(rng: np.random.Generator, count: int, days: int = 5) -> Points:
    return Points(rng.uniform(0, 3, count), rng.uniform(0, 3, count),
                  rng.integers(-days + 1, 1, count).astype(float), rng.normal(0, 5, count))


def textbook_covariance(name: str, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The kernels written out by hand (no project code)."""
    squared = np.sum((a[:, None, :2] - b[None, :, :2]) ** 2, axis=-1)
    if name == "paper":
        t = PAPER_THETA
        return (t["space_var"] * np.exp(-squared / (2 * t["length_m"] ** 2))
                + t["slope_var"] * (a[:, None, 2] - t["time_offset_days"])
                * (b[None, :, 2] - t["time_offset_days"]))
    t = PRODUCT_THETA
    r = np.sqrt(3.0) * np.abs(a[:, None, 2] - b[None, :, 2]) / t["time_scale_days"]
    return t["signal_var"] * np.exp(-squared / (2 * t["length_m"] ** 2)) * (1 + r) * np.exp(-r)


@pytest.mark.parametrize("shape, at_length", [("squared_exponential", np.exp(-0.5)),
                                              ("matern12", np.exp(-1.0)),
                                              ("matern32", (1 + np.sqrt(3)) * np.exp(-np.sqrt(3))),
                                              ("matern52", (1 + np.sqrt(5) + 5 / 3)
                                               * np.exp(-np.sqrt(5)))])
def test_stationary_factors_known_values(shape, at_length):
    kernel = get_kernel("product", spatial=shape, temporal="matern12")
    factor = kernel.terms[0].x
    values = factor.numpy(np.array([0.0, 2.0]), np.array([0.0, 2.0, 4.0]), {"length_m": 2.0})
    assert values[0, 0] == pytest.approx(1.0)
    assert values[0, 1] == pytest.approx(at_length)
    assert values[1, 2] == pytest.approx(at_length)


@pytest.mark.parametrize("name, theta", [("paper", PAPER_THETA), ("product", PRODUCT_THETA)])
def test_kernels_equal_their_formulas(name, theta):
    rng = np.random.default_rng(1)
    a, b = random_points(rng, 7).inputs, random_points(rng, 5).inputs
    np.testing.assert_allclose(get_kernel(name).covariance_numpy(a, b, theta),
                               textbook_covariance(name, a, b), rtol=1e-12)


def test_the_kernel_registry_names_its_kernels_and_refuses_others():
    assert set(KERNELS) == {"paper", "product"}
    with pytest.raises(UnknownMethodError, match="known: paper, product"):
        get_kernel("spectral_mixture")
    with pytest.raises(ValueError, match="temporal must be a Matern"):
        get_kernel("product", temporal="squared_exponential")


@pytest.mark.parametrize("name, theta", [("paper", PAPER_THETA), ("product", PRODUCT_THETA)])
def test_the_posterior_equals_dense_textbook_algebra(name, theta):
    """Mean and variance on a grid, including measurements with their own noise, against
    K*^T (K + N)^-1 y and k** - K*^T (K + N)^-1 K* written with numpy."""
    rng = np.random.default_rng(2)
    training = random_points(rng, 60)
    measured = Points(rng.uniform(0, 3, 9), rng.uniform(0, 3, 9), np.full(9, 2.0),
                      rng.normal(0, 5, 9), noise_var=np.full(9, 0.25))
    kernel = get_kernel(name)
    posterior = Posterior(kernel, theta, Points.concatenate([training, measured], theta, kernel))
    xs, ys, ts = np.linspace(0, 3, 4), np.linspace(0, 3, 5), np.array([-1.0, 1.0, 2.0, 4.0])
    mean, variance = posterior.predict_grid(xs, ys, ts)
    x = np.vstack([training.inputs, measured.inputs])
    y = np.concatenate([training.value_mm, measured.value_mm])
    noise = np.concatenate([np.full(60, theta["noise_var"]), measured.noise_var])
    grid = np.stack(np.meshgrid(ts, xs, ys, indexing="ij"), -1).reshape(-1, 3)[:, [1, 2, 0]]
    k = textbook_covariance(name, x, x) + np.diag(noise)
    cross = textbook_covariance(name, grid, x)
    dense_mean = cross @ np.linalg.solve(k, y)
    dense_variance = (np.diag(textbook_covariance(name, grid, grid))
                      - np.sum(cross * np.linalg.solve(k, cross.T).T, axis=1))
    np.testing.assert_allclose(mean.ravel(), dense_mean, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(variance.ravel(), dense_variance, rtol=1e-8)
    assert posterior.jitter == 0.0


def test_the_log_marginal_likelihood_is_the_gaussian_log_density():
    rng = np.random.default_rng(3)
    points = random_points(rng, 40)
    covariance = textbook_covariance("product", points.inputs, points.inputs) \
        + PRODUCT_THETA["noise_var"] * np.eye(40)
    expected = multivariate_normal(np.zeros(40), covariance).logpdf(points.value_mm)
    assert log_marginal_likelihood(get_kernel("product"), PRODUCT_THETA, points) == \
        pytest.approx(expected, rel=1e-10)


@pytest.mark.parametrize("name, theta", [("paper", PAPER_THETA), ("product", PRODUCT_THETA)])
def test_the_fits_closed_form_gradient_matches_finite_differences(name, theta):
    """The fit's gradient goes through K by 0.5 (a a^T - K^-1), not back through the
    Cholesky factorisation: it must still be the likelihood's gradient."""
    points = random_points(np.random.default_rng(8), 60)
    kernel = get_kernel(name)
    tensors = {key: torch.tensor(value, dtype=torch.float64, requires_grad=True)
               for key, value in theta.items()}
    covariance, value, weight, _ = _lml(kernel, tensors, points)
    torch.sum(covariance * weight).backward()
    assert value == pytest.approx(log_marginal_likelihood(kernel, theta, points), rel=1e-12)
    for key, tensor in tensors.items():
        step = 1e-5 * max(abs(theta[key]), 1.0)
        above = log_marginal_likelihood(kernel, theta | {key: theta[key] + step}, points)
        below = log_marginal_likelihood(kernel, theta | {key: theta[key] - step}, points)
        assert float(tensor.grad) == pytest.approx((above - below) / (2 * step), rel=1e-5,
                                                   abs=1e-8), key


def test_the_fit_recovers_the_hyperparameters_a_field_was_drawn_with():
    rng = np.random.default_rng(4)
    truth = {"signal_var": 100.0, "length_m": 1.0, "time_scale_days": 5.0, "noise_var": 4.0}
    kernel = get_kernel("product")
    datasets = []
    for _ in range(3):
        points = random_points(rng, 300, days=10)
        covariance = kernel.covariance_numpy(points.inputs, points.inputs, truth) \
            + truth["noise_var"] * np.eye(300)
        values = np.linalg.cholesky(covariance) @ rng.normal(size=300)
        datasets.append(Points(points.x_m, points.y_m, points.t_days, values))
    report = fit_hyperparameters(kernel, datasets)
    assert report.converged and report.at_bounds == ()
    for name, value in truth.items():
        assert report.theta[name] == pytest.approx(value, rel=0.5), name
    at_truth = sum(log_marginal_likelihood(kernel, truth, d) for d in datasets)
    assert report.log_marginal_likelihood >= at_truth


def test_an_unconverged_fit_is_reported_not_hidden():
    rng = np.random.default_rng(5)
    report = fit_hyperparameters(get_kernel("paper"), [random_points(rng, 50)],
                                 max_iterations=1)
    assert not report.converged
    assert "ITERATIONS" in report.message.upper()


def test_too_few_points_and_nan_values_are_refused():
    rng = np.random.default_rng(6)
    with pytest.raises(GPError, match="at least 10 points, got sizes \\[4\\]"):
        fit_hyperparameters(get_kernel("product"), [random_points(rng, 4)])
    with pytest.raises(GPError, match="1 of 3 value values are NaN"):
        Points(np.zeros(3), np.zeros(3), np.zeros(3), np.array([1.0, np.nan, 2.0]))


def test_a_singular_covariance_gets_reported_jitter_and_a_hopeless_one_is_refused():
    """Two points at one place with a noise a round-off below zero: the smallest jitter that
    makes the Cholesky factor exist is added and reported."""
    twice = Points(np.array([1.0, 1.0]), np.array([1.0, 1.0]), np.zeros(2), np.array([3.0, 3.0]))
    round_off = PRODUCT_THETA | {"noise_var": -1e-9 * PRODUCT_THETA["signal_var"]}
    posterior = Posterior(get_kernel("product"), round_off, twice)
    assert 1e-9 <= posterior.jitter <= 1e-8
    negative = PRODUCT_THETA | {"noise_var": -100.0}
    with pytest.raises(GPError, match="numerically singular even with 1e-06"):
        Posterior(get_kernel("product"), negative, random_points(np.random.default_rng(7), 20))


def forecaster(points: int = 50) -> GPForecaster:
    return GPForecaster(get_kernel("product"), PRODUCT_THETA, "climatology", points, delta=2,
                        cell_m=0.5)


def test_training_points_are_distinct_input_pixels_as_residuals_from_the_prior():
    rng = np.random.default_rng(8)
    inputs = rng.uniform(50, 150, (3, 6, 6))
    climatology = np.linspace(100, 200, 365)
    days = np.array([10, 12, 14, 16, 18, 20])
    gp = forecaster()
    prior = gp.prior_mean(inputs, days, climatology)
    points = gp.training_points(inputs, prior, rng)
    cells = set(zip(points.t_days, points.x_m, points.y_m, strict=True))
    assert len(cells) == 50
    assert set(points.t_days) <= {-4.0, -2.0, 0.0}          # the inputs, delta 2 apart
    frame = (points.t_days / 2 + 2).astype(int)
    row, col = (points.x_m / 0.5 - 0.5).round().astype(int), \
        (points.y_m / 0.5 - 0.5).round().astype(int)
    np.testing.assert_allclose(points.value_mm + climatology[days[frame] - 1],
                               inputs[frame, row, col])


def gp_forecast(gp: GPForecaster, inputs: np.ndarray, days: np.ndarray,
                climatology: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    forecast = GPFieldForecaster(gp, climatology).forecast(Inputs(inputs, days, gp.cell_m), 0,
                                                           seed)
    return forecast.mean_mm, forecast.std_mm


def test_a_forecaster_refuses_more_points_than_pixels_and_nan_maps():
    inputs = np.full((3, 4, 4), 100.0)
    days = np.arange(1, 7)
    climatology = np.full(365, 100.0)
    with pytest.raises(GPError, match="1000 points asked from 3 maps of 4 x 4 = 48 pixels"):
        gp_forecast(forecaster(1000), inputs, days, climatology, 0)
    inputs[1, 2, 3] = np.nan
    with pytest.raises(GPError, match="1 pixels are NaN or infinite \\(first at frame, row, "
                                      "col \\(1, 2, 3\\)\\)"):
        gp_forecast(forecaster(10), inputs, days, climatology, 0)


def test_a_forecast_of_a_constant_field_is_that_field_with_spread_at_least_the_noise():
    inputs = np.full((3, 6, 6), 120.0)
    climatology = np.full(365, 100.0)
    mean, std = gp_forecast(forecaster(60), inputs, np.arange(1, 7), climatology, 1)
    assert mean.shape == std.shape == (3, 6, 6)
    assert np.all(std >= np.sqrt(PRODUCT_THETA["noise_var"]) - 1e-12)
    assert np.all(np.diff(std.mean(axis=(1, 2))) > 0)       # less sure further ahead
    assert 100.0 < mean.mean() < 120.0                         # pulled back to the prior
