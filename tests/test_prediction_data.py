"""Sequences without leakage, baselines, metrics on known values, calibration, resumable
training."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from pasture.evaluation.metrics import MetricAccumulator, gaussian_crps
from pasture.prediction.baselines import linear_trend, persistence, shifted_climatology
from pasture.prediction.calibration import spread_scales, standardised_errors
from pasture.prediction.models import SequenceShape, build_model
from pasture.days import calendar_days
from pasture.prediction.sequences import (
    FeatureEncoder,
    SequenceSampler,
    climatology_table,
    frame_offsets,
    sequence_starts,
)
from pasture.prediction.training import TrainConfig, train


def toy_index(years=(2001, 2002, 2003, 2004), split_of=None) -> pd.DataFrame:
    split_of = split_of or {2001: "train", 2002: "train", 2003: "validation", 2004: "test"}
    dates = pd.date_range(f"{years[0]}-01-01", f"{years[-1]}-12-31", freq="D")
    frame = pd.DataFrame({"frame": np.arange(len(dates)), "date": dates, "site": "a",
                          "year": dates.year, "doy": dates.day_of_year})
    frame["split"] = frame["year"].map(split_of)
    frame["mean_mm"] = 100 + 50 * np.sin(2 * np.pi * frame["doy"] / 365)
    return frame


def toy_heights(index: pd.DataFrame, size=(6, 5), seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    maps = index["mean_mm"].to_numpy()[:, None, None] + rng.normal(0, 3, (len(index), *size))
    return maps.astype(np.float32)


def test_calendar_days_put_fixed_dates_on_the_same_day_in_leap_years():
    dates = pd.Series(pd.to_datetime(["2019-05-15", "2020-05-15", "2020-02-29", "2020-02-28",
                                      "2020-12-31", "2021-01-01"]))
    assert calendar_days(dates).tolist() == [135, 135, 59, 59, 365, 1]


def test_sequences_stay_in_their_split_and_never_span_a_gap_or_a_site():
    index = toy_index()
    starts = sequence_starts(index, "validation", alpha=3, delta=4)
    offsets = frame_offsets(3, 4)
    assert offsets.tolist() == [0, 4, 8, 12, 16, 20]
    assert len(starts) == 365 - 20
    assert (index.loc[starts + 20, "split"] == "validation").all()
    two_sites = pd.concat([index.assign(site="a"), index.assign(site="b")], ignore_index=True)
    two_sites["frame"] = np.arange(len(two_sites))
    across = sequence_starts(two_sites, "test", alpha=3, delta=1)
    assert (two_sites.loc[across, "site"].to_numpy()
            == two_sites.loc[across + 5, "site"].to_numpy()).all()
    assert len(across) == 2 * (366 - 5)


def test_normalisation_and_climatology_do_not_see_held_out_years():
    index = toy_index()
    heights = toy_heights(index)
    base = FeatureEncoder.fit(heights, index, 3, 1, "climatology")
    altered = heights.copy()
    altered[index["split"].to_numpy() != "train"] *= 10  # other test and validation data
    relabelled = index.assign(split=index["split"].replace({"test": "validation"}))
    assert FeatureEncoder.fit(altered, index, 3, 1, "climatology") == base
    assert FeatureEncoder.fit(heights, relabelled, 3, 1, "climatology") == base
    train_values = heights[index["split"].to_numpy() == "train"].astype(np.float64)
    assert base.mean_mm == pytest.approx(train_values.mean())
    assert base.std_mm == pytest.approx(train_values.std(), rel=1e-6)


def test_climatology_table_is_the_mean_of_training_years_per_calendar_day():
    index = toy_index()
    index.loc[index["year"] == 2002, "mean_mm"] += 10
    table = climatology_table(index)
    assert table.shape == (365,)
    day_10 = index[(index["doy"] == 10) & (index["split"] == "train")]["mean_mm"].mean()
    assert table[9] == pytest.approx(day_10)


def test_baselines_on_known_series():
    t = np.arange(6, dtype=np.float64)
    ramp = (10 + 2 * t)[None, :, None, None] * np.ones((1, 6, 2, 3))
    inputs, days = ramp[:, :3], np.array([[1, 2, 3, 4, 5, 6]])
    climatology = np.arange(365, dtype=np.float64) * 5
    np.testing.assert_allclose(persistence(inputs, days, climatology), 14.0)
    np.testing.assert_allclose(linear_trend(inputs, days, climatology), ramp[:, 3:])
    shifted = shifted_climatology(inputs, days, climatology)
    np.testing.assert_allclose(shifted[0, :, 0, 0], [14 + 5, 14 + 10, 14 + 15])


def test_metrics_on_known_values():
    truth = np.array([[[[10.0, 20.0]], [[30.0, 0.0]]]])       # (1, 2 leads, 1, 2)
    mean = np.array([[[[12.0, 18.0]], [[33.0, 1.0]]]])
    std = np.ones_like(mean)
    scores = MetricAccumulator(2, with_uncertainty=True)
    scores.update(mean, truth, std)
    summary = scores.summary()
    assert summary["rmse"] == pytest.approx(np.sqrt((4 + 4 + 9 + 1) / 4))
    assert summary["mae"] == pytest.approx((2 + 2 + 3 + 1) / 4)
    assert summary["mape"] == pytest.approx(100 * (0.2 + 0.1 + 0.1) / 3)  # truth 0 skipped
    assert summary["astd"] == pytest.approx(1.0)
    assert summary["by_lead"]["rmse"] == pytest.approx([2.0, np.sqrt(5)])
    assert summary["coverage_90"] == pytest.approx(0.25)  # only |error| 1 <= 1.645
    assert summary["spread_skill"] == pytest.approx(1.0 / summary["rmse"])
    assert gaussian_crps(np.array(0.0), np.array(1.0)) == pytest.approx(
        2 / np.sqrt(2 * np.pi) - 1 / np.sqrt(np.pi))
    no_ue = MetricAccumulator(2, with_uncertainty=False)
    no_ue.update(mean, truth)
    assert "crps" not in no_ue.summary() and "crps" not in no_ue.summary()["by_lead"]


def test_a_calibrated_gaussian_has_its_nominal_coverage_and_crps_near_mae_over_root_two():
    rng = np.random.default_rng(3)
    truth = rng.normal(0, 2, (50, 3, 20, 20))
    scores = MetricAccumulator(3, with_uncertainty=True)
    scores.update(np.zeros_like(truth), truth, np.full_like(truth, 2.0))
    summary = scores.summary()
    assert summary["coverage_50"] == pytest.approx(0.5, abs=0.01)
    assert summary["coverage_90"] == pytest.approx(0.9, abs=0.01)
    assert summary["crps"] / summary["mae"] == pytest.approx(1 / np.sqrt(2), abs=0.01)


def test_calibration_fixes_the_coverage_of_an_over_confident_forecast():
    rng = np.random.default_rng(4)
    leads = 4
    true_spread = np.array([1.0, 2.0, 3.0, 4.0])[None, :, None, None]

    def forecasts(n):
        truth = rng.normal(0, 1, (n, leads, 8, 8)) * true_spread
        return np.zeros_like(truth), np.full_like(truth, 0.5), truth  # std far too small

    mean, std, truth = forecasts(60)
    scales = spread_scales([standardised_errors(mean, std, truth, 10_000, rng)], level=0.9)
    np.testing.assert_allclose(scales, true_spread.ravel() / 0.5, rtol=0.08)
    mean, std, truth = forecasts(60)
    before, after = MetricAccumulator(leads, True), MetricAccumulator(leads, True)
    before.update(mean, truth, std)
    after.update(mean, truth, std * scales[None, :, None, None])
    assert before.summary()["coverage_90"] < 0.5
    assert after.summary()["coverage_90"] == pytest.approx(0.9, abs=0.02)
    assert after.summary()["crps"] < before.summary()["crps"]


def tiny_training(max_epochs: int, resume=None, saved=None):
    index = toy_index()
    heights = toy_heights(index, size=(8, 8))
    days = calendar_days(index["date"])
    encoder = FeatureEncoder.fit(heights, index, 3, 2, "climatology")
    samplers = [SequenceSampler(heights, days, sequence_starts(index, split, 3, 2), encoder, 8)
                for split in ("train", "validation")]
    torch.manual_seed(0)
    model = build_model("simvp", SequenceShape(2, 1, 3, 3),
                        {"patch": 4, "hidden": 8, "blocks": 1, "kernel": 5, "dropout": 0.2,
                         "climatology_anchor": True, "level_branch": 0})
    config = TrainConfig(max_epochs=max_epochs, patience=50, batch_size=4, batches_per_epoch=3,
                         validation_batches=2, learning_rate=1e-3, weight_decay=1e-2,
                         gradient_clip=1.0, seed=5)
    state, best = train(model, *samplers, config, save=saved.append if saved is not None else None,
                        resume=resume)
    return model, state, best


def test_an_interrupted_training_resumed_from_its_checkpoint_equals_an_uninterrupted_one(tmp_path):
    uninterrupted, state, best = tiny_training(4)
    checkpoints: list[dict] = []
    tiny_training(2, saved=checkpoints)
    path = tmp_path / "last.pt"
    torch.save(checkpoints[-1], path)
    restored = torch.load(path, weights_only=True)  # plain tensors and numbers only
    resumed, resumed_state, resumed_best = tiny_training(4, resume=restored)
    assert resumed_state.epoch == 4 and len(resumed_state.validation_loss) == 4
    assert resumed_state.validation_loss == state.validation_loss
    for key, value in uninterrupted.state_dict().items():
        torch.testing.assert_close(resumed.state_dict()[key], value, rtol=0, atol=0)
    assert state.train_loss[-1] < state.train_loss[0] * 1.5


def test_scored_forecasts_never_go_below_bare_ground():
    from pasture.forecasting.archive import Archive, origin_forecasts
    from pasture.forecasting.baseline import BaselineForecaster

    cut = np.maximum(60 - 12 * np.arange(12.0), 0)[:, None, None] * np.ones((12, 2, 2))
    days = np.arange(1, 13)
    forecast = next(origin_forecasts(BaselineForecaster(linear_trend, np.zeros(365)),
                                     Archive(cut.astype(np.float32), days, 1.0), np.array([0]),
                                     alpha=3, delta=2, samples=0, seed=0))
    # inputs 60, 36, 12 mm: the line goes on to -12, -36, -60 mm
    np.testing.assert_array_equal(forecast.mean_mm, 0.0)
    np.testing.assert_array_equal(forecast.truth_mm, 0.0)
