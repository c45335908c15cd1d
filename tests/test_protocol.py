"""The scoring protocol (`pasture.evaluation.protocol`): one loop over forecasters of every
kind, each scored as its kind asks, with random draws that do not depend on who comes after."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pasture.evaluation.protocol import (
    SPARSE_ORIGINS,
    Design,
    Scoring,
    StrideScores,
    score_stride,
    scoring,
)
from pasture.forecasting.archive import Archive, origin_forecasts
from pasture.forecasting.baseline import BaselineForecaster
from pasture.forecasting.crop_ensemble import CropEnsembleForecaster, FrameEnsemble
from pasture.forecasting.interface import Forecast, Inputs
from pasture.prediction.baselines import persistence
from pasture.prediction.calibration import field_covariates

ALPHA, DELTA, FRAMES, SIDE = 3, 2, 120, 5


class NoisyNetwork:
    """A stand-in for a network: the last input map plus seeded noise, and a spread with MC
    samples (none without), as MC dropout gives."""

    def forecast(self, inputs: Inputs, samples: int, seed: int) -> Forecast:
        last = np.repeat(np.asarray(inputs.maps_mm)[-1:], inputs.alpha, axis=0)
        if samples == 0:
            return Forecast(last, None)
        rng = np.random.default_rng(seed)
        return Forecast(last + rng.normal(0, 1, last.shape), np.full(last.shape, 2.0))


class SpreadOnly:
    """A forecaster with its own pixel spread (a GP's kind)."""

    def forecast(self, inputs: Inputs, samples: int, seed: int) -> Forecast:
        last = np.repeat(np.asarray(inputs.maps_mm)[-1:], inputs.alpha, axis=0)
        return Forecast(last + 1.0, np.full(last.shape, 4.0))


@pytest.fixture(scope="module")
def world():
    rng = np.random.default_rng(0)
    days = (np.arange(FRAMES) % 365) + 100
    heights = (100 + 20 * np.sin(np.arange(FRAMES) / 9.0)[:, None, None]
               + rng.normal(0, 3, (FRAMES, SIDE, SIDE)))
    archive = Archive(heights, days, 0.5)
    ensemble = FrameEnsemble(np.full((FRAMES, 12), 110.0), np.full((FRAMES, 12), 3.0),
                             np.full(FRAMES, 105.0))
    climatology = np.full(365, 100.0)
    forecasters = {"net": NoisyNetwork(),
                   "persistence": BaselineForecaster(persistence, climatology),
                   "crop": CropEnsembleForecaster(ensemble, DELTA),
                   "gp_like": SpreadOnly()}
    return archive, ensemble, climatology, forecasters


def design(archive: Archive, ensemble: FrameEnsemble, climatology: np.ndarray) -> Design:
    test = np.arange(60, 100, 2)
    means = archive.heights_mm.mean(axis=(1, 2))

    def field_spread(start: int) -> np.ndarray:
        inputs = start + DELTA * np.arange(ALPHA)
        return field_covariates(means[inputs], archive.days_of_year[inputs], climatology,
                                ensemble.change(int(inputs[-1]), ALPHA, DELTA)[1])

    return Design(ALPHA, DELTA, test, np.arange(0, 50, 2),
                  origin_year=np.where(test < 80, 2001, 2002), sparse_every=4, mc_samples=8,
                  seed=7, level=0.9, pixels=20, pattern_mm=np.full((ALPHA, SIDE, SIDE), 1.0),
                  field_spread=field_spread, per_forecast=3, bootstrap_block=2,
                  bootstrap_draws=50, references=("crop",))


class Seen:
    """A figure observer that records what it is shown and draws as the figures' does."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng, self.starts, self.picks = rng, [], []

    def add(self, forecast, std, per_forecast: int) -> None:
        self.starts.append(forecast.start)
        self.picks.append(self.rng.integers(0, forecast.truth_mm.size, per_forecast).tolist())


def run(world, kinds: dict[str, str]) -> StrideScores:
    archive, ensemble, climatology, forecasters = world
    calls: list[tuple[str, int, int]] = []

    def forecasts(name, starts, samples, seed):
        calls.append((name, len(starts), samples))
        return origin_forecasts(forecasters[name], archive, starts, ALPHA, DELTA, samples, seed)

    result = score_stride(design(archive, ensemble, climatology),
                          [scoring(name, kind) for name, kind in kinds.items()], forecasts, Seen,
                          np.random.default_rng(3))
    result.scores["calls"] = calls
    return result


KINDS = {"net": "network", "persistence": "baseline", "crop": "crop_ensemble",
         "gp_like": "gp"}


def test_each_kind_is_scored_as_it_asks(world):
    result = run(world, KINDS)
    scores = result.scores
    assert scores["calls"] == [("net", 25, 8), ("net", 20, 8), ("net", 20, 0),
                               ("persistence", 20, 0), ("crop", 25, 0), ("crop", 20, 0),
                               ("gp_like", 5, 0)]
    assert {"net", "net_uncalibrated", "net_no_ue", "persistence", "crop", "gp_like",
            "summary"} <= set(scores)
    assert len(scores["net"]["spread_scale"]) == ALPHA and "calibration" in scores["net"]
    assert scores["net"][SPARSE_ORIGINS]["n_forecasts"] == 5
    assert "calibration" in scores["crop"] and "spread_scale" not in scores["crop"]
    assert scores["gp_like"]["n_forecasts"] == 5 and "calibration" not in scores["gp_like"]
    assert "coverage_90" not in scores["persistence"]["by_lead"]   # no spread, no coverage
    assert set(result.curves) == {"net", "net_uncalibrated", "crop", "gp_like"}
    assert scores["summary"]["best_baseline"] == "persistence"
    # the deterministic pass is the last input map: persistence's numbers exactly
    assert scores["net_no_ue"]["rmse"] == scores["persistence"]["rmse"]


def test_a_forecaster_added_last_changes_no_other_number(world):
    without = run(world, {name: kind for name, kind in KINDS.items() if name != "gp_like"})
    with_it = run(world, KINDS)
    for name in ("net", "net_uncalibrated", "net_no_ue", "persistence", "crop"):
        entry = {k: v for k, v in with_it.scores[name].items() if k != "against_baselines"}
        assert json.dumps(entry, sort_keys=True, default=str) == json.dumps(
            {k: v for k, v in without.scores[name].items() if k != "against_baselines"},
            sort_keys=True, default=str), name
    for name in ("net", "persistence", "crop"):
        assert with_it.figures[name].picks == without.figures[name].picks


def test_an_unknown_kind_names_the_known_ones():
    with pytest.raises(KeyError, match="forecaster 'x': no scoring for kind 'lstm'; known: "
                                       "network, baseline, crop_ensemble, gp"):
        scoring("x", "lstm")
    assert scoring("m", "network") == Scoring("m", has_spread=True, calibrated=True,
                                              mc_dropout=True)
