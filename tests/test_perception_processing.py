"""Point clouds to heightmaps on analytic scenes with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from adapters.params import load_params
from adapters.settings.perception import build_perception
from adapters.quiet import native_stdout_silenced
from pasture.grid import FieldGrid
from pasture.perception.processing import (
    PointCloudError,
    cloth_ground,
    expected_normal_maximum,
    ground_noise,
    fill_empty,
    fit_least_squares,
    fit_orthogonal,
    fit_ransac,
    heightmap,
    heightmap_from_cloud,
    plot_heights,
    rasterise,
    smooth,
)

CLOTH = build_perception(load_params().perceive).cloth
PROCESSING = {"fit": "least_squares", "crop_margin_m": 1.0, "ground_sigmas": 4.0,  # the paper's
              "bare_sigmas": 1.0, "cloth": CLOTH}

GRID = FieldGrid(rows=10, cols=8, extent_x_m=2.0, extent_y_m=1.6)


def ground(n: int, rng: np.random.Generator, lo: float = -1.0, hi: float = 3.0,
           slope=(0.0, 0.0), sigma: float = 0.0) -> np.ndarray:
    xy = rng.uniform(lo, hi, (n, 2))
    z = 0.5 + slope[0] * xy[:, 0] + slope[1] * xy[:, 1] + rng.normal(0, sigma, n) if sigma \
        else 0.5 + slope[0] * xy[:, 0] + slope[1] * xy[:, 1]
    return np.column_stack([xy, z])


@pytest.mark.parametrize("fit", [fit_least_squares, fit_orthogonal, fit_ransac])
def test_plane_fits_recover_a_tilted_ground(fit):
    rng = np.random.default_rng(0)
    points = ground(2000, rng, slope=(0.05, -0.02), sigma=0.002)
    plane = fit(points)
    expected_tilt = np.degrees(np.arctan(np.hypot(0.05, 0.02)))
    assert plane.tilt_deg == pytest.approx(expected_tilt, abs=0.05)
    np.testing.assert_allclose(plane.height(points), 0, atol=0.01)
    normal = np.array(plane.normal)
    np.testing.assert_allclose(normal / normal[2], [-0.05, 0.02, 1.0], atol=2e-3)


def test_ransac_ignores_grass_left_on_the_perimeter():
    rng = np.random.default_rng(1)
    points = ground(1500, rng, slope=(0.03, 0.0), sigma=0.002)
    tufts = points[:300].copy()
    tufts[:, 2] += rng.uniform(0.05, 0.2, 300)
    plane = fit_ransac(np.vstack([points, tufts]), threshold_m=0.008)
    assert plane.tilt_deg == pytest.approx(np.degrees(np.arctan(0.03)), abs=0.05)
    assert abs(np.median(plane.height(points))) < 0.002


@pytest.mark.parametrize("fit", [fit_least_squares, fit_orthogonal, fit_ransac])
def test_collinear_perimeter_points_are_a_clear_error(fit):
    t = np.linspace(0, 1, 50)
    line = np.column_stack([t, 2 * t, 0.1 * t])
    with pytest.raises(PointCloudError, match="lie on one line"):
        fit(line)


def test_bad_clouds_are_named():
    with pytest.raises(PointCloudError, match="point cloud is empty"):
        heightmap_from_cloud(np.zeros((0, 3)), GRID, "max", **PROCESSING)
    bad = np.ones((5, 3))
    bad[3, 1] = np.nan
    with pytest.raises(PointCloudError, match="1 points have NaN or infinite coordinates "
                                              r"\(first at index 3\)"):
        heightmap_from_cloud(bad, GRID, "max", **PROCESSING)
    inside_only = np.column_stack([np.full(10, 1.0), np.full(10, 0.8), np.zeros(10)])
    with pytest.raises(PointCloudError, match="0 perimeter points: a plane fit needs at least 3"):
        heightmap_from_cloud(inside_only, GRID, "max", **PROCESSING)


def test_boxes_on_a_plane_come_back_at_their_heights():
    """A tilted ground with two flat-topped boxes: per-cell max heights above the fitted plane
    are the box heights, and bare cells read 0."""
    rng = np.random.default_rng(2)
    slope = (0.04, 0.01)
    points = ground(60_000, rng, lo=-1.0, hi=3.0, slope=slope)
    x, y = points[:, 0], points[:, 1]
    in_box_a = (x >= 0.2) & (x < 0.8) & (y >= 0.2) & (y < 0.6)
    in_box_b = (x >= 1.2) & (x < 1.8) & (y >= 1.0) & (y < 1.4)
    rise = np.where(in_box_a, 0.15, np.where(in_box_b, 0.30, 0.0))
    normal = np.array([-slope[0], -slope[1], 1.0])
    points = points + rise[:, None] * normal / np.linalg.norm(normal)  # boxes stand on the slope
    settings = PROCESSING | {"fit": "orthogonal", "ground_sigmas": None}
    plot = plot_heights(points, GRID, **settings)
    raw = heightmap(plot, GRID, "max").raw_m
    assert raw[1:4, 1:3] == pytest.approx(0.15, abs=1e-6)   # cells fully on box a
    assert raw[6:9, 5:7] == pytest.approx(0.30, abs=1e-6)
    assert raw[9, 0] == pytest.approx(0.0, abs=1e-6) and plot.bare[9, 0]
    assert not plot.bare[1:4, 1:3].any()
    assert plot.ground.tilt_deg == pytest.approx(np.degrees(np.arctan(np.hypot(*slope))),
                                                abs=1e-3)


def test_noise_only_ground_has_its_99th_percentile_near_2_33_sigma():
    rng = np.random.default_rng(3)
    sigma = 0.004
    points = ground(200_000, rng, lo=-1.0, hi=3.0, sigma=sigma)
    plot = plot_heights(points, GRID, **(PROCESSING | {"ground_sigmas": None}))
    assert plot.ground_noise_m == pytest.approx(sigma, rel=0.03)
    assert np.percentile(plot.heights_m, 99) == pytest.approx(2.326 * sigma, rel=0.05)
    assert plot.bare.all()                              # noise alone is bare ground
    assert (heightmap(plot, GRID, "max_denoised").processed_m == 0).all()


def test_percentile_raster_matches_numpy_per_cell_and_empty_cells_are_nan():
    rng = np.random.default_rng(4)
    grid = FieldGrid(rows=3, cols=2, extent_x_m=3.0, extent_y_m=2.0)
    points = np.column_stack([rng.uniform(0, 3, 400), rng.uniform(0, 1, 400), rng.normal(size=400)])
    cells = grid.cells(points)
    for statistic in (50, 90, 99.5):
        raster = rasterise(cells, points[:, 2], grid, statistic)
        for cell in range(6):
            values = points[cells == cell, 2]
            expected = np.percentile(values, statistic) if len(values) else np.nan
            np.testing.assert_allclose(raster.ravel()[cell], expected)
    assert np.isnan(rasterise(cells, points[:, 2], grid, "max")[:, 1]).all()  # y >= 1 is empty


def test_a_flights_percentile_maps_from_its_shared_sort_equal_maps_sorted_alone():
    rng = np.random.default_rng(9)
    grass = np.column_stack([rng.uniform(0, 2.0, 20_000), rng.uniform(0, 1.6, 20_000),
                             0.5 + rng.gamma(2.0, 0.03, 20_000)])
    plot = plot_heights(np.vstack([ground(5000, rng, sigma=0.002), grass]), GRID,
                        **PROCESSING)
    assert not plot.bare.any()
    for statistic in (50.0, 95.0, 99.5, "max"):
        np.testing.assert_array_equal(heightmap(plot, GRID, statistic).raw_m,
                                      rasterise(plot.cells, plot.heights_m, GRID, statistic))


def test_filling_and_filtering():
    raster = np.array([[1.0, np.nan, 3.0], [np.nan, 5.0, np.nan], [7.0, 8.0, 9.0]])
    filled = fill_empty(raster)
    assert not np.isnan(filled).any() and filled[0, 0] == 1.0 and filled[1, 1] == 5.0
    with pytest.raises(PointCloudError, match="every map cell is empty"):
        fill_empty(np.full((2, 2), np.nan))
    spike = np.zeros((7, 7))
    spike[3, 3] = 100.0
    np.testing.assert_array_equal(smooth(spike), 0.0)  # the median removes a lone spike
    ramp = np.add.outer(np.arange(7.0), np.arange(7.0))
    np.testing.assert_allclose(smooth(ramp)[2:-2, 2:-2], ramp[2:-2, 2:-2])  # linear kept


def test_growth_errors_compare_percentile_growth_with_true_growth_per_delta():
    from pasture.perception.processing import growth_errors

    truth = np.array([100.0, 110.0, 120.0, 130.0, 140.0])
    days = np.array([0, 1, 2, 3, 4])
    exact = truth + 7.0                      # offset, but the right growth
    off = truth * 1.1                        # 10% too much growth
    errors = growth_errors({"exact": exact, "off": off}, truth, days, [1, 4])
    assert errors["exact"] == {"delta_1": pytest.approx(0.0), "delta_4": pytest.approx(0.0)}
    assert errors["off"] == {"delta_1": pytest.approx(10.0), "delta_4": pytest.approx(10.0)}
    assert growth_errors({"x": exact}, truth, days, [9]) == {"x": {}}
    pooled = growth_errors({"off": off}, truth, days, [1, 4], pooled=True)
    # delta 1: 4 pairs of 10 mm true growth; delta 4: one of 40 mm; all 10% off
    assert pooled["off"]["pooled"] == pytest.approx(10.0)
    half = truth.copy()
    half[4] = 135.0                          # last day under-reads by 5 mm
    mixed = growth_errors({"h": half}, truth, days, [1, 4], pooled=True)["h"]
    assert mixed["delta_1"] == pytest.approx(100 * 5 / 40)
    assert mixed["delta_4"] == pytest.approx(100 * 5 / 40)
    assert mixed["pooled"] == pytest.approx(100 * 10 / 80)


def test_the_cloth_filter_follows_uneven_ground_that_a_plane_cannot():
    """A wavy ground (6 cm amplitude) under grass-like boxes: heights above the cloth's ground
    surface recover the boxes; above the best plane they are off by the waves."""
    rng = np.random.default_rng(5)
    xy = rng.uniform(-1.0, 3.0, (80_000, 2))
    wave = 0.06 * np.sin(2 * np.pi * xy[:, 0] / 2.0)
    rise = np.zeros(len(xy))
    in_plot = (xy[:, 0] >= 0) & (xy[:, 0] < 2.0) & (xy[:, 1] >= 0) & (xy[:, 1] < 1.6)
    tops = in_plot & (rng.random(len(xy)) < 0.6)       # 40% of plot returns reach the ground
    rise[tops] = 0.12
    points = np.column_stack([xy, wave + rise + rng.normal(0, 0.002, len(xy))])
    with native_stdout_silenced():
        cloth = plot_heights(points, GRID, **(PROCESSING | {"fit": "cloth"}))
    plane = heightmap_from_cloud(points, GRID, "max", **(PROCESSING | {"fit": "orthogonal"}))
    cloth_error = np.abs(heightmap(cloth, GRID, "max").raw_m - 0.12).max()
    assert cloth_error < 0.025                         # a 0.2 m cloth on 2 m waves
    assert np.nanmax(np.abs(plane.raw_m - 0.12)) > 2 * cloth_error
    heights = cloth.ground.height(np.column_stack([xy[~tops], wave[~tops]]))
    assert np.abs(heights).mean() < 0.005


def test_the_cloth_filter_needs_ground_over_an_area():
    t = np.linspace(0, 1, 500)
    with pytest.raises(PointCloudError, match="one line|too little area"), \
            native_stdout_silenced():
        cloth_ground(np.column_stack([t, 2 * t, np.zeros_like(t)]), CLOTH)


def test_the_expected_maximum_of_normal_draws_matches_simulation():
    rng = np.random.default_rng(11)
    for n in (2, 5, 50, 300, 1000):
        simulated = rng.normal(size=(10_000, n)).max(axis=1).mean()
        assert expected_normal_maximum(np.array([n]))[0] == pytest.approx(simulated, abs=0.02)
    assert expected_normal_maximum(np.array([2]))[0] == pytest.approx(1 / np.sqrt(np.pi))
    assert expected_normal_maximum(np.array([0, 1]))[0] == 0.0


def test_ground_noise_reads_the_perimeter_or_else_the_returns_below_the_ground():
    rng = np.random.default_rng(12)
    perimeter = rng.normal(0, 0.004, 2000)
    perimeter[:100] += 0.1                  # grass overhanging the ring: the MAD ignores it
    assert ground_noise(perimeter, np.zeros(1)) == pytest.approx(0.004, rel=0.1)
    plot = np.concatenate([rng.normal(0, 0.03, 5000), rng.uniform(0.05, 0.2, 5000)])
    assert ground_noise(perimeter[:10], plot) == pytest.approx(0.03, rel=0.05)


def test_the_denoised_maximum_reads_a_reached_canopy_top_that_the_maximum_overshoots():
    """Flat-topped grass seen through 30 mm range noise: the per-cell maximum reads about
    three sigmas high; less the noise's own expected maximum it reads the top."""
    rng = np.random.default_rng(13)
    sigma, top = 0.03, 0.15
    ring = ground(30_000, rng)
    grass = np.column_stack([rng.uniform(0, 2.0, 60_000), rng.uniform(0, 1.6, 60_000),
                             np.full(60_000, 0.5 + top)])
    points = np.vstack([ring[~GRID.inside(ring)], grass])
    points[:, 2] += rng.normal(0, sigma, len(points))
    plot = plot_heights(points, GRID, **(PROCESSING | {"ground_sigmas": 2.0}))
    assert plot.ground_noise_m == pytest.approx(sigma, rel=0.1)
    raw_max = heightmap(plot, GRID, "max").processed_m.mean()
    denoised = heightmap(plot, GRID, "max_denoised").processed_m.mean()
    assert raw_max - top > 2.5 * sigma
    assert abs(denoised - top) < 0.2 * sigma


def test_a_bare_strip_reads_zero_is_masked_and_leaves_the_grass_beside_it_sharp():
    rng = np.random.default_rng(14)
    grid = FieldGrid(20, 16, 4.0, 3.2)
    ring = ground(60_000, rng, lo=-1.0, hi=5.0, sigma=0.004)
    ring = ring[~grid.inside(ring)]
    xy = rng.uniform(0, 1, (150_000, 2)) * [4.0, 3.2]
    strip = (xy[:, 0] >= 1.6) & (xy[:, 0] < 2.4)         # rows 8 to 11 bare
    canopy = np.where(strip | (rng.uniform(size=len(xy)) < 0.3), 0.0, 0.12)
    plot = np.column_stack([xy, 0.5 + canopy + rng.normal(0, 0.004, len(xy))])
    result = heightmap_from_cloud(np.vstack([ring, plot]), grid, "max_denoised",
                                  **(PROCESSING | {"ground_sigmas": 2.0}))
    assert result.bare[8:12].all() and not result.bare[:8].any() and not result.bare[12:].any()
    assert (result.processed_m[8:12] == 0).all()
    np.testing.assert_allclose(result.processed_m[[7, 12]], 0.12, atol=0.006)   # edges sharp


def test_smoothing_keeps_bare_cells_out_of_the_mean():
    raster = np.full((6, 6), 0.1)
    bare = np.zeros((6, 6), bool)
    bare[:, :3] = True
    raster[bare] = 0.0
    smoothed = smooth(raster, bare)
    assert (smoothed[bare] == 0).all()
    np.testing.assert_allclose(smoothed[~bare], 0.1)
    assert smooth(raster)[0, 3] < 0.1                   # the paper's filter blurs the edge
