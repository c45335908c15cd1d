"""The crop-model ensemble, two-part spread calibration, bootstrap intervals and paired tests,
and the spatial-skill and reliability scores: known values and properties."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.stats import spearmanr

from pasture.evaluation.bootstrap import (
    block_resamples,
    headline_intervals,
    interval,
    paired_p_value,
)
from pasture.forecasting.archive import Archive, origin_forecasts
from pasture.forecasting.crop_ensemble import CropEnsembleForecaster, FrameEnsemble
from pasture.evaluation.metrics import MetricAccumulator, rank_correlation
from pasture.history.ensemble import GrowthYears, crop_prior
from pasture.history.height import AgPastureHeight
from pasture.prediction.calibration import (
    CalibrationFit,
    field_covariates,
    pattern_spread,
    spread_scales,
    standardised_errors,
)
from pasture.prediction.models import SequenceShape, build_model
from pasture.history.crop_prior import CropPrior, soil_water_weights
from pasture.prediction.sequences import FeatureEncoder, SequenceSampler


def yields_table(daily_growth: dict[int, float], mowing=((5, 15),), residual=1000.0,
                 start_dm=500.0) -> pd.DataFrame:
    """Whole years of green DM growing by a constant per year, cut to `residual` on the mowing
    days (the harvest recorded), as a growth backend writes them."""
    rows = []
    for year, growth in daily_growth.items():
        green = start_dm
        for date in pd.date_range(f"{year}-01-01", f"{year}-12-31"):
            green += growth
            harvested = 0.0
            if (date.month, date.day) in mowing and green > residual:
                harvested, green = green - residual, residual
            rows.append({"date": date, "site": "s", "year": year, "doy": date.day_of_year,
                         "green_dm_kg_ha": green, "harvested_kg_ha": harvested, "lai": np.nan})
    return pd.DataFrame(rows)


def test_members_carry_the_origin_state_with_their_growth_and_the_mowing_calendar():
    years = GrowthYears.from_yields(yields_table({2000: 10.0, 2001: 20.0, 2002: 30.0}))
    assert years.mowing_days.tolist() == [135] and years.residual_kg_ha == 1000.0
    assert years.growth[0, 10] == pytest.approx(10.0)      # harvest put back: pure growth
    assert years.growth[0, 133] == pytest.approx(10.0)
    # origin 2002, day 100 (state 500 + 100 * 30 = 3500, above the residual: not yet cut)
    identity = lambda dm: dm  # noqa: E731 -- heights in kg/ha keep the arithmetic visible
    mean, std = years.forecast(np.array([2002]), np.array([100]), 40,
                               lambda year: np.array([2000, 2001]), identity)
    state = 500.0 + 100 * 30.0
    assert mean[0, 0] == pytest.approx(state + 15.0)       # members grow 10 and 20 a day
    assert std[0, 0] == pytest.approx(5.0)
    assert mean[0, 33] == pytest.approx(state + 34 * 15.0)  # day 134
    assert mean[0, 34] == pytest.approx(1000.0)            # cut on day 135: every member
    assert std[0, 34] == pytest.approx(0.0)
    assert mean[0, 35] == pytest.approx(1015.0)


def test_members_whose_weather_ends_before_the_horizon_are_left_out():
    years = GrowthYears.from_yields(yields_table({2000: 10.0, 2001: 20.0}, mowing=()))
    mean, std = years.forecast(np.array([2001]), np.array([360]), 10,
                               lambda year: np.array([2000, 2001]), lambda dm: dm)
    # both members for 5 days (10 and 20 a day), then only 2000, whose weather carries on
    # into 2001 (the crop's restart on 1 January included); 2001's ends on its day 365
    state = 500.0 + 360 * 20.0
    assert mean[0, 4] == pytest.approx(state + 75.0) and std[0, 4] == pytest.approx(25.0)
    assert mean[0, 5] == pytest.approx(state + 50.0 + (520.0 - (500.0 + 366 * 10.0)))   # leap
    assert std[0, 5] == 0.0
    with pytest.raises(ValueError, match="leads must be 1..365"):
        years.forecast(np.array([2001]), np.array([1]), 400, lambda y: np.array([2000]),
                       lambda dm: dm)


def test_the_ensemble_forecast_moves_the_last_map_by_its_change():
    heights = np.stack([np.full((3, 4), 10.0 + t) for t in range(8)])
    heights[3, 0, 0] = 50.0
    mean = np.tile(np.arange(1, 9, dtype=float), (8, 1)) + 100.0
    ensemble = FrameEnsemble(mean, np.full((8, 8), 2.0), np.full(8, 100.0))
    [forecast] = origin_forecasts(CropEnsembleForecaster(ensemble, delta=2),
                                  Archive(heights, np.arange(1, 9), 1.0), np.array([0]),
                                  alpha=2, delta=2, samples=0, seed=0)
    # last input frame is frame 2; targets at 2 and 4 days later
    assert forecast.mean_mm[:, 1, 1].tolist() == [12.0 + 2.0, 12.0 + 4.0]
    assert forecast.truth_mm.shape == (2, 3, 4)
    assert forecast.std_mm is None                  # its spread is the field's, a covariate
    assert ensemble.change(2, alpha=2, delta=2)[1].tolist() == [2.0, 2.0]
    with pytest.raises(ValueError, match="reaches 8 days"):
        ensemble.change(0, alpha=3, delta=3)


def test_the_prior_from_the_growth_models_own_state_is_the_crop_ensemble_forecast():
    table = yields_table({2000: 10.0, 2001: 20.0, 2002: 30.0, 2003: 15.0})
    years = GrowthYears.from_yields(table)
    relation = AgPastureHeight(25.0, 600.0, 10000.0, 2.8)
    prior = crop_prior([years], [2000, 2001, 2002], 40, relation)
    assert prior.growth_kg_ha.shape == (3, 365 + 40) and prior.mowing_days == (135,)
    origins = np.array([100, 130, 300])
    state = 500.0 + origins * 15.0                            # 2003's own green DM those days
    state = np.where(origins >= 135, 1000.0 + (origins - 135) * 15.0, state)
    leads = np.array([1, 5, 40])
    mean, std = prior.forecast(relation(state), origins, leads)
    expected, spread = years.forecast(np.full(3, 2003), origins, 40,
                                      lambda year: np.array([2000, 2001, 2002]), relation)
    np.testing.assert_allclose(mean, expected[:, leads - 1], atol=1e-3)
    np.testing.assert_allclose(std, spread[:, leads - 1], atol=1e-3)
    with pytest.raises(ValueError, match="leads must lie in 1..40"):
        prior.forecast(relation(state), origins, np.array([41]))
    # a training origin in a member's own year leaves that member out
    assert prior.member_years == (2000, 2001, 2002)
    own, own_spread = prior.forecast(relation(state), origins, leads, np.array([2001] * 3))
    others, other_spread = years.forecast(np.full(3, 2003), origins, 40,
                                          lambda year: np.array([2000, 2002]), relation)
    np.testing.assert_allclose(own, others[:, leads - 1], atol=1e-3)
    np.testing.assert_allclose(own_spread, other_spread[:, leads - 1], atol=1e-3)
    single = crop_prior([years], [2000], 40, relation)
    with pytest.raises(ValueError, match="the crop prior's only member year"):
        single.forecast(relation(state), origins, leads, np.array([2000] * 3))


def test_soil_water_weights_are_a_kernel_over_the_allowed_members():
    members = np.array([[0.20, 0.30, 0.40], [0.20, 0.30, 0.40]])
    weights = soil_water_weights(members, np.array([0.30, 0.20]), 0.5)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0)
    spread = members[0].std()                                   # 0.0816: z = 0.1 / (0.5 spread)
    kernel = np.exp(-0.5 * (0.1 / (0.5 * spread)) ** 2)
    np.testing.assert_allclose(weights[0], np.array([kernel, 1.0, kernel]) / (1 + 2 * kernel))
    assert weights[1, 0] > weights[1, 1] > weights[1, 2]        # the closest member counts most
    # a left-out member gets no weight, and the spread is that of the members left
    allowed = np.array([[True, False, True], [True, True, True]])
    left = soil_water_weights(members, np.array([0.20, 0.20]), 0.5, allowed)
    assert left[0, 1] == 0.0 and left[0, 0] > left[0, 2] > 0.0
    # no bandwidth, an unknown origin, an unknown member or equal members: equal weights
    for water, width, origin in ((members, None, 0.2), (members, 0.5, np.nan),
                                 (np.array([[0.2, np.nan, 0.4]] * 2), 0.5, 0.2),
                                 (np.full((2, 3), 0.3), 0.5, 0.2)):
        np.testing.assert_allclose(soil_water_weights(water, np.full(2, origin), width),
                                   np.full((2, 3), 1 / 3))


def test_members_whose_soil_water_was_like_the_origins_count_most():
    table = yields_table({2000: 10.0, 2001: 20.0, 2002: 30.0, 2003: 15.0})
    water = {2000: 0.20, 2001: 0.30, 2002: 0.40, 2003: 0.21}    # 2003 as dry as 2000
    table["soil_water"] = table["year"].map(water)
    years = GrowthYears.from_yields(table)
    relation = AgPastureHeight(25.0, 600.0, 10000.0, 2.8)
    members = lambda year: np.array([2000, 2001, 2002])  # noqa: E731
    equal, _ = years.forecast(np.array([2003]), np.array([100]), 10, members, relation)
    weighted, weighted_std = years.forecast(np.array([2003]), np.array([100]), 10, members,
                                            relation, 0.5)
    assert weighted[0, -1] < equal[0, -1]              # pulled towards the slow dry member
    weights = soil_water_weights(np.array([[0.20, 0.30, 0.40]]), np.array([0.21]), 0.5)[0]
    state = 500.0 + 100 * 15.0 + 10 * np.array([10.0, 20.0, 30.0])
    np.testing.assert_allclose(weighted[0, -1], weights @ relation(state), rtol=1e-9)
    # the prior a model carries weighs its members the same way from the origin's water
    prior = crop_prior([years], [2000, 2001, 2002], 10, relation, 0.5)
    assert prior.soil_water.shape == (3, 365)
    origin_mm = relation(np.array([500.0 + 100 * 15.0]))
    mean, std = prior.forecast(origin_mm, np.array([100]), np.array([10]),
                               origin_soil_water=np.array([0.21]))
    np.testing.assert_allclose(mean[0, 0], weighted[0, -1], atol=1e-3)   # the prior's height
    np.testing.assert_allclose(std[0, 0], weighted_std[0, -1], atol=1e-3)  # table interpolates
    unweighted, _ = prior.forecast(origin_mm, np.array([100]), np.array([10]))
    np.testing.assert_allclose(unweighted[0, 0], equal[0, -1], atol=1e-3)
    again = CropPrior.from_dict(prior.as_dict())
    assert again.soil_water_bandwidth == 0.5
    np.testing.assert_array_equal(again.soil_water, prior.soil_water)


def test_the_prior_leaves_out_members_without_growth_to_the_horizon():
    years = GrowthYears.from_yields(yields_table({2000: 10.0, 2001: 20.0}, mowing=()))
    prior = crop_prior([years], [2000, 2001], 10, lambda dm: dm)
    assert len(prior.growth_kg_ha) == 1                       # 2001's weather ends on day 365
    assert prior.mowing_days == () and prior.residual_kg_ha == 0.0
    with pytest.raises(ValueError, match="no member year of \\[2001\\] has growth to a 10-day"):
        crop_prior([years], [2001], 10, lambda dm: dm)


def crop_encoder(prior, delta: int = 2) -> FeatureEncoder:
    climatology = tuple(60.0 + 30.0 * np.sin(np.arange(365) / 58.0))
    return FeatureEncoder(3, delta, 80.0, 25.0, climatology, "crop_ensemble", prior)


def test_a_crop_ensemble_encoder_anchors_on_the_crop_ensemble_forecast():
    years = GrowthYears.from_yields(yields_table({2000: 10.0, 2001: 20.0, 2002: 30.0}))
    relation = AgPastureHeight(25.0, 600.0, 10000.0, 2.8)
    encoder = crop_encoder(crop_prior([years], [2000, 2001, 2002], 6, relation))
    rng = np.random.default_rng(0)
    frames = 60.0 + 20.0 * rng.random((2, 3, 8, 8))
    days = np.array([[90, 92, 94, 96, 98, 100], [200, 202, 204, 206, 208, 210]])
    inputs, future = encoder.encode(frames, days)
    assert inputs.shape == (2, 3, 2, 8, 8) and future.shape == (2, 3, 2)
    origin = frames[:, -1].mean(axis=(1, 2))
    mean, spread = encoder.prior.forecast(origin, days[:, 2], np.array([2, 4, 6]))
    np.testing.assert_allclose(future[..., 1].numpy(), spread / 25.0, rtol=1e-5)
    # an untrained anchored model (zero head, no level branch) forecasts the last map moved by
    # the ensemble's mean change from the map's own level: the crop_ensemble forecast
    for name, extra in (("simvp", {"patch": 2, "hidden": 8, "blocks": 1, "kernel": 3}),
                        ("convlstm_unet", {"channels": [4, 8], "encoder_layers": 1,
                                           "decoder_layers": 1})):
        model = build_model(name, SequenceShape(2, 2, 3, 3),
                            extra | {"dropout": 0.0, "climatology_anchor": True,
                                     "level_branch": 0}).eval()
        forecast = encoder.to_mm(model(inputs, future).detach().double().numpy())
        expected = frames[:, -1][:, None] + (mean - origin[:, None])[:, :, None, None]
        np.testing.assert_allclose(forecast, expected, atol=1e-3)
    again = FeatureEncoder.from_dict(encoder.as_dict())
    np.testing.assert_array_equal(again.encode(frames, days)[1].numpy(), future.numpy())
    # a training sequence's own year is no member of its prior; other years leave it as it is
    own_year = encoder.encode(frames, days, np.array([2001, 1999]))[1].numpy()
    assert not np.allclose(own_year[0], future[0].numpy()) and np.array_equal(
        own_year[1], future[1].numpy())
    with pytest.raises(ValueError, match="needed by, and only by, condition 'crop_ensemble'"):
        crop_encoder(None)


def test_a_training_window_gets_the_whole_fields_prior_without_its_own_year():
    years = GrowthYears.from_yields(yields_table({2000: 10.0, 2001: 20.0, 2002: 30.0}))
    relation = AgPastureHeight(25.0, 600.0, 10000.0, 2.8)
    encoder = crop_encoder(crop_prior([years], [2000, 2001, 2002], 6, relation), delta=1)
    rng = np.random.default_rng(1)
    heights = 60.0 + 40.0 * rng.random((12, 8, 8))
    days = np.arange(100, 112)
    frame_years = np.full(12, 2001)
    sampler = SequenceSampler(heights, days, np.array([2]), encoder, crop=3, years=frame_years)
    inputs, future, targets = sampler.batch(np.random.default_rng(0), 4)
    assert inputs.shape == (4, 3, 2, 3, 3) and targets.shape == (4, 3, 3, 3)
    whole = encoder.encode(heights[None, 2:5], days[None, 2:8], np.array([2001]))[1]
    np.testing.assert_allclose(future.numpy(), np.repeat(whole.numpy(), 4, axis=0), rtol=1e-6)
    assert not np.allclose(encoder.encode(heights[None, 2:5], days[None, 2:8])[1].numpy(),
                           whole.numpy())


def two_part_forecasts(count: int, rng: np.random.Generator, shape=(4, 20, 20)):
    """Errors = a field level with std 3 x the ensemble spread (which varies by forecast) plus
    pixel noise 2 x the model's spread map; the model's own spread says nothing of the level."""
    for _ in range(count):
        field_std = np.full(shape[0], rng.uniform(0.5, 6.0))
        pixel_std = rng.uniform(0.5, 2.0, size=shape)
        error = (3.0 * field_std * rng.standard_normal(shape[0]))[:, None, None] + (
            2.0 * pixel_std * rng.standard_normal(shape))
        yield error, pixel_std, field_std


def test_the_two_part_calibration_holds_where_one_factor_per_lead_does_not():
    rng = np.random.default_rng(0)
    fit = CalibrationFit(100, np.zeros((4, 20, 20)), rng)   # a field without a pattern
    single = []
    for error, pixel_std, field_std in two_part_forecasts(400, rng):
        fit.add(error, pixel_std, field_std)
        single.append(standardised_errors(-error[None], pixel_std[None],
                                          np.zeros((1, *error.shape)), 100, rng))
    calibration = fit.fit(0.9)
    assert calibration.pixel == pytest.approx(np.full(4, 2.0), rel=0.05)
    assert calibration.field[:, 0] == pytest.approx(np.full(4, 3.0), rel=0.15)
    assert calibration.pattern == pytest.approx(np.zeros(4))
    scales = spread_scales(single, 0.9)
    # held out: the quiet forecasts (small ensemble spread) and the wild ones apart
    quiet, wild = MetricAccumulator(4, True), MetricAccumulator(4, True)
    quiet_single, wild_single = MetricAccumulator(4, True), MetricAccumulator(4, True)
    for error, pixel_std, field_std in two_part_forecasts(300, np.random.default_rng(1)):
        calm = field_std.mean() < 3.25
        target, target_single = (quiet, quiet_single) if calm else (wild, wild_single)
        zero = np.zeros((1, *error.shape))
        target.update(zero, error[None], calibration.std(pixel_std, field_std)[None])
        target_single.update(zero, error[None], (scales[:, None, None] * pixel_std)[None])
    for accumulator in (quiet, wild):
        assert 0.86 <= accumulator.summary()["coverage_90"] <= 0.94
    single_coverage = sorted(a.summary()["coverage_90"] for a in (quiet_single, wild_single))
    assert single_coverage[0] < 0.86 and single_coverage[1] > 0.94


def test_a_flat_ensemble_spread_calibrates_to_a_constant_field_part():
    rng = np.random.default_rng(3)
    fit = CalibrationFit(50, np.zeros((2, 8, 8)), rng)
    for _ in range(200):
        error = 4.0 * rng.standard_normal(2)[:, None, None] + rng.standard_normal((2, 8, 8))
        fit.add(error, np.ones((2, 8, 8)), np.zeros(2))
    calibration = fit.fit(0.9)
    assert calibration.field_floor_mm == pytest.approx(np.full(2, 4.0), rel=0.15)
    assert calibration.pixel == pytest.approx(np.ones(2), rel=0.05)


def test_field_covariates_are_the_ensemble_spread_and_the_origins_departures_from_normal():
    climatology = np.arange(1.0, 366.0)            # 1 mm more each calendar day
    covariates = field_covariates(np.array([10.0, 14.0, 30.0]), np.array([5, 6, 7]),
                                  climatology, np.array([2.0, 3.0]))
    # on day 7 the field is 23 mm above normal; it grew 20 mm where normal grew 2
    np.testing.assert_allclose(covariates, [[2.0, 23.0, 18.0], [3.0, 23.0, 18.0]])


def test_a_level_error_that_grows_with_an_origin_covariate_is_covered_in_both_regimes():
    """Field-level errors 2 x an origin covariate (a dry spell: large departures, large errors)
    and an uninformative ensemble spread: the fit puts the level part on the covariate, so
    calm and dry forecasts held out are both covered, where the spread alone covers neither."""
    def forecasts(count: int, rng: np.random.Generator):
        for _ in range(count):
            departure = rng.choice([1.0, 6.0])
            error = (2.0 * departure * rng.standard_normal(2))[:, None, None] + (
                rng.standard_normal((2, 6, 6)))
            yield error, departure, np.column_stack([np.full(2, 3.0), np.full(2, departure)])

    with_covariate = CalibrationFit(36, np.zeros((2, 6, 6)), np.random.default_rng(7))
    spread_only = CalibrationFit(36, np.zeros((2, 6, 6)), np.random.default_rng(7))
    for error, _, covariates in forecasts(600, np.random.default_rng(8)):
        with_covariate.add(error, np.ones((2, 6, 6)), covariates)
        spread_only.add(error, np.ones((2, 6, 6)), covariates[:, 0])
    fitted, plain = with_covariate.fit(0.9), spread_only.fit(0.9)
    assert fitted.field[:, 1] == pytest.approx(np.full(2, 2.0), rel=0.15)
    coverage = {}
    for error, departure, covariates in forecasts(400, np.random.default_rng(9)):
        for label, calibration, field in (("covariate", fitted, covariates),
                                          ("spread", plain, covariates[:, 0])):
            accumulator = coverage.setdefault((label, departure), MetricAccumulator(2, True))
            accumulator.update(np.zeros((1, *error.shape)), error[None],
                               calibration.std(np.ones(error.shape), field)[None])
    for departure in (1.0, 6.0):
        assert 0.86 <= coverage[("covariate", departure)].summary()["coverage_90"] <= 0.95
    assert coverage[("spread", 1.0)].summary()["coverage_90"] > 0.97
    assert coverage[("spread", 6.0)].summary()["coverage_90"] < 0.85


def test_pattern_spread_is_each_pixels_rms_change_against_the_field_mean():
    heights = np.zeros((6, 1, 4))
    heights[[2, 5], 0, 0] = [4.0, -8.0]   # one pixel moves by 4 then -8 between the frames
    spread = pattern_spread(heights, np.array([0, 3]), 1, np.array([2]), chunk=1)
    # changes (4, 0, 0, 0) and (-8, 0, 0, 0): minus their means, 3/4 and -1/4 of each
    expected = np.sqrt(np.array([3.0, 1.0, 1.0, 1.0]) ** 2 / 16 * (16 + 64) / 2)
    np.testing.assert_allclose(spread[0, 0], expected)
    with pytest.raises(ValueError, match="no sequences"):
        pattern_spread(heights, np.array([], dtype=int), 1, np.array([2]))


def test_the_pattern_part_ranks_pixels_by_their_error_where_mc_spread_cannot():
    """Residuals 1.5 x a fixed pattern (large on the left half) and a flat MC map: the fit
    puts the pixel part on the pattern, and the calibrated map then ranks pixels by their
    errors (spatial skill > 0) where the MC map alone scores 0."""
    rng = np.random.default_rng(5)
    pattern = np.ones((3, 10, 10))
    pattern[:, :5] = 4.0
    fit = CalibrationFit(60, pattern, rng)

    def forecasts(count: int, rng: np.random.Generator):
        for _ in range(count):
            error = (2.0 * rng.standard_normal(3))[:, None, None] + (
                1.5 * pattern * rng.standard_normal(pattern.shape))
            yield error, np.full(pattern.shape, 2.0), np.full(3, 1.0)

    for error, pixel_std, field_std in forecasts(300, rng):
        fit.add(error, pixel_std, field_std)
    calibration = fit.fit(0.9)
    assert calibration.pattern == pytest.approx(np.full(3, 1.5), rel=0.1)
    assert calibration.pixel == pytest.approx(np.zeros(3), abs=0.3)
    held_out, flat = MetricAccumulator(3, True), MetricAccumulator(3, True)
    for error, pixel_std, field_std in forecasts(100, np.random.default_rng(6)):
        zero = np.zeros((1, *error.shape))
        held_out.update(zero, error[None], calibration.std(pixel_std, field_std)[None])
        flat.update(zero, error[None], pixel_std[None])
    assert held_out.summary()["spatial_skill"] > 0.3
    assert flat.summary()["spatial_skill"] == 0.0
    assert 0.87 <= held_out.summary()["coverage_90"] <= 0.93
    with pytest.raises(ValueError, match="pattern spread"):
        fit.add(np.zeros((3, 5, 5)), None, np.ones(3))


def test_block_resamples_keep_each_years_count_and_runs_of_consecutive_forecasts():
    years = np.array([2018] * 7 + [2019] * 5)
    draws = block_resamples(years, 3, 200, np.random.default_rng(0))
    assert draws.shape == (200, 12)
    assert np.all(years[draws[:, :7]] == 2018) and np.all(years[draws[:, 7:]] == 2019)
    first_block = draws[:, :3]
    assert np.all(np.diff(first_block, axis=1) == 1)
    with pytest.raises(ValueError, match="block and draws"):
        block_resamples(years, 0, 10, np.random.default_rng(0))


def test_paired_tests_and_intervals_on_known_gaps():
    rng = np.random.default_rng(5)
    count = 60
    years = np.repeat([2018, 2019, 2020], 20)
    squared_model = rng.uniform(80, 120, count)
    hits = np.concatenate([np.full(20, 0.95), np.tile([0.88, 0.92], 10), np.full(20, 0.85)])
    totals = {
        "model": {"squared": squared_model, "count": np.ones(count), "hit_90": hits},
        "close": {"squared": squared_model + rng.normal(0, 5, count), "count": np.ones(count)},
        "worse": {"squared": squared_model * 2.0, "count": np.ones(count)},
    }
    summary = headline_intervals(totals, years, "model", ["worse"], ["close"], block=3,
                                 draws=500, rng=rng)
    assert summary["best_baseline"] == "worse"
    assert summary["skill"] == pytest.approx(1 - 1 / np.sqrt(2))
    low, high = summary["skill_ci"]
    assert low <= summary["skill"] <= high and high - low < 0.05
    assert summary["rmse_mm_ci"][0] <= summary["rmse_mm"] <= summary["rmse_mm_ci"][1]
    assert summary["coverage_90"] == pytest.approx(0.9)
    by_year = summary["coverage_90_by_year_ci"]
    assert by_year["2018"] == pytest.approx([0.95, 0.95])     # every forecast alike
    assert by_year["2020"] == pytest.approx([0.85, 0.85])
    low, high = by_year["2019"]                              # blocks of 3 of 0.88 / 0.92
    assert 0.88 < low < 0.9 < high < 0.92
    assert summary["p_value"]["worse"] == pytest.approx(1 / 500)
    assert summary["p_value"]["close"] > 0.05
    assert paired_p_value(np.array([-1.0, 1.0])) == 1.0
    assert interval(np.arange(101.0)) == pytest.approx([5.0, 95.0])


def test_spatial_skill_is_zero_for_a_flat_map_and_one_for_a_perfect_ranking():
    rows = np.stack([np.full(50, 3.0), np.arange(50.0), -np.arange(50.0)])
    assert rank_correlation(rows, np.tile(np.arange(50.0) ** 2, (3, 1))) == pytest.approx(
        [0.0, 1.0, -1.0])
    noisy = np.random.default_rng(5).standard_normal((4, 2, 300))
    assert rank_correlation(noisy[:, 0], noisy[:, 1]) == pytest.approx(
        [spearmanr(a, b).statistic for a, b in noisy], abs=1e-12)
    rng = np.random.default_rng(2)
    std = rng.uniform(1, 5, size=(3, 2, 10, 10))
    error = std * rng.standard_normal(std.shape)
    informed, flat = MetricAccumulator(2, True), MetricAccumulator(2, True)
    informed.update(np.zeros_like(error), error, std, [2018, 2018, 2019])
    flat.update(np.zeros_like(error), error, np.full_like(std, 3.0), [2018, 2018, 2019])
    assert informed.summary()["spatial_skill"] > 0.2
    assert flat.summary()["spatial_skill"] == 0.0
    summary = informed.summary()
    assert set(summary["coverage_90_by_year"]) == {"2018", "2019"}
    assert set(summary["rmse_by_year"]) == {"2018", "2019"}
    curves = informed.calibration_curves()
    assert sum(curves["pit"]) == pytest.approx(1.0) and len(curves["reliability"]) == 9
    assert curves["reliability"] == sorted(curves["reliability"])
    assert curves["reliability"][8] == pytest.approx(summary["coverage_90"])
