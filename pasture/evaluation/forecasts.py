"""Forecasts of whole fields over a set of sequence starts, for scoring and figures.

Every forecast mean is clipped at 0 mm, as the heightmaps are: a sward has no negative height,
and a linear trend or a shifted climatology would otherwise predict one after a mowing."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd
import torch
from torch import nn

from pasture.gp.forecast import GPForecaster
from pasture.prediction.baselines import Baseline
from pasture.prediction.mc_dropout import forecast_field
from pasture.evaluation.metrics import MetricAccumulator
from pasture.prediction.sequences import (FeatureEncoder, frame_offsets, frame_soil_water,
                                          sequence_starts)
from pasture.prediction.tiling import Tiling


@dataclass(frozen=True)
class World:
    """A trained network and the heightmaps it forecasts, the truth of the trials and of the
    scores."""

    module: nn.Module
    encoder: FeatureEncoder
    heights_mm: np.ndarray               # (frames, M, N), e.g. memory-mapped
    days_of_year: np.ndarray             # calendar day of every frame
    cell_m: float
    soil_water: np.ndarray | None = None  # the growth model's on every frame's day

    def soil_water_on(self, frame: int) -> float:
        """The soil water that weights the crop prior's members from `frame` (NaN: none)."""
        return float("nan") if self.soil_water is None else float(self.soil_water[frame])


@dataclass(frozen=True)
class Forecast:
    start: int
    truth_mm: np.ndarray             # (alpha, M, N)
    mean_mm: np.ndarray              # (alpha, M, N)
    std_mm: np.ndarray | None        # (alpha, M, N); None without uncertainty


def sequence_frames(heights: np.ndarray, days_of_year: np.ndarray, start: int, alpha: int,
                    delta: int) -> tuple[np.ndarray, np.ndarray]:
    """All 2 alpha frames (mm, float64) of the sequence at `start` and their days of year."""
    frames = start + frame_offsets(alpha, delta)
    return np.asarray(heights[frames], dtype=np.float64), days_of_year[frames]


def forecast_from_inputs(module: nn.Module, encoder: FeatureEncoder, inputs_mm: np.ndarray,
                         days_of_year: np.ndarray, samples: int, chunk: int,
                         tiling: Tiling | None, generator: torch.Generator | None = None,
                         origin_soil_water: float = float("nan"),
                         ) -> tuple[np.ndarray, np.ndarray | None]:
    """Mean (clipped at 0) and std (None for the deterministic pass, `samples` = 0) in mm of the
    alpha frames after `inputs_mm` (alpha, M, N); `days_of_year` covers all 2 alpha frames.
    The inputs may come from anywhere: synthesised maps or a flight's point clouds. MC dropout
    draws its masks from `generator`. `origin_soil_water`, the growth model's on the last
    input day, weights the crop prior's members (NaN: the same weights)."""
    inputs, future = encoder.encode(np.asarray(inputs_mm, np.float64)[None], days_of_year[None],
                                    origin_soil_water=np.array([origin_soil_water]))
    mean, variance = forecast_field(module, inputs, future, samples, chunk, tiling, generator)
    mean_mm = np.maximum(encoder.to_mm(mean[0].double().numpy()), 0.0)
    std_mm = (None if variance is None
              else np.sqrt(variance[0].double().numpy()) * encoder.std_mm)
    return mean_mm, std_mm


def model_forecasts(module: nn.Module, encoder: FeatureEncoder, heights: np.ndarray,
                    days_of_year: np.ndarray, starts: np.ndarray, samples: int, chunk: int,
                    tiling: Tiling | None, seed: int,
                    soil_water: np.ndarray | None = None) -> Iterator[Forecast]:
    """One forecast per start: MC dropout mean and std with `samples` > 0, else the
    deterministic pass. Seeded per start, so a forecast does not depend on which others ran.
    `soil_water` (per frame, `frame_soil_water`) weights the crop prior's members."""
    alpha = encoder.alpha
    for start in starts:
        frames, days = sequence_frames(heights, days_of_year, int(start), alpha, encoder.delta)
        generator = torch.Generator().manual_seed(seed * 1_000_003 + int(start))
        origin = int(start) + (alpha - 1) * encoder.delta
        water = float("nan") if soil_water is None else float(soil_water[origin])
        mean_mm, std_mm = forecast_from_inputs(module, encoder, frames[:alpha], days, samples,
                                               chunk, tiling, generator, water)
        yield Forecast(int(start), frames[alpha:], mean_mm, std_mm)


def baseline_forecasts(baseline: Baseline, climatology_mm: np.ndarray, heights: np.ndarray,
                       days_of_year: np.ndarray, starts: np.ndarray, alpha: int,
                       delta: int) -> Iterator[Forecast]:
    for start in starts:
        frames, days = sequence_frames(heights, days_of_year, int(start), alpha, delta)
        mean = baseline(frames[None, :alpha], days[None], climatology_mm)[0]
        yield Forecast(int(start), frames[alpha:], np.maximum(mean, 0.0), None)


def gp_forecasts(forecaster: GPForecaster, climatology_mm: np.ndarray, heights: np.ndarray,
                 days_of_year: np.ndarray, starts: np.ndarray, alpha: int, delta: int,
                 seed: int) -> Iterator[Forecast]:
    """The GP's forecast from every start, its training pixels drawn per start (seeded by
    `seed` and the start, so a forecast does not depend on which others ran)."""
    for start in starts:
        frames, days = sequence_frames(heights, days_of_year, int(start), alpha, delta)
        mean, std = forecaster.forecast(frames[:alpha], days, climatology_mm,
                                        np.random.default_rng((seed, int(start))))
        yield Forecast(int(start), frames[alpha:], mean, std)


@dataclass(frozen=True)
class FrameEnsemble:
    """The crop-model ensemble (`pasture.history.ensemble`) from every heightmap frame as origin:
    field-mean height mean and std (frames, lead days 1..L) and the growth model's own height on
    the origin day (frames,), from which the ensemble's change is measured."""

    mean_mm: np.ndarray
    std_mm: np.ndarray
    origin_mm: np.ndarray

    def change(self, start: int, alpha: int, delta: int) -> tuple[np.ndarray, np.ndarray]:
        """Field-mean change from the last input frame of the sequence at `start` to each of its
        alpha target frames, and the ensemble's spread there: (alpha,) each."""
        origin = start + (alpha - 1) * delta
        leads = delta * np.arange(1, alpha + 1) - 1
        if leads[-1] >= self.mean_mm.shape[1]:
            raise ValueError(f"the crop ensemble reaches {self.mean_mm.shape[1]} days, the "
                             f"forecast {leads[-1] + 1}")
        return (self.mean_mm[origin, leads] - self.origin_mm[origin],
                self.std_mm[origin, leads])


def crop_ensemble_forecasts(ensemble: FrameEnsemble, heights: np.ndarray,
                            days_of_year: np.ndarray, starts: np.ndarray, alpha: int,
                            delta: int) -> Iterator[Forecast]:
    """The last input map moved by the ensemble's mean change (its spatial pattern kept, as the
    climatology baseline does); `std_mm` is the ensemble's field-level spread on every pixel."""
    for start in starts:
        frames, _ = sequence_frames(heights, days_of_year, int(start), alpha, delta)
        change, spread = ensemble.change(int(start), alpha, delta)
        mean = np.maximum(frames[alpha - 1][None] + change[:, None, None], 0.0)
        std = np.broadcast_to(spread[:, None, None], mean.shape)
        yield Forecast(int(start), frames[alpha:], mean, std)


def score_forecasts_from_inputs(
    models: Mapping[str, Callable[[], tuple[nn.Module, FeatureEncoder]]], index: pd.DataFrame,
    heights: np.ndarray, days_of_year: np.ndarray, measured: Mapping[int, np.ndarray],
    alpha: int, delta: int, samples: int, chunk: int, seed: int,
) -> dict[str, object]:
    """The latest test forecast at `delta` whose alpha input days were all measured: each
    model's MC dropout forecast from the measured maps (`point_cloud`) and from the
    synthesised maps of the same days (`synthetic`), scored on the synthesised maps after.
    `measured` maps heightmap frames to measured maps (mm); `models` loads each model by name
    (only when there is a forecast to make). Empty when no forecast's inputs were measured."""
    inputs = frame_offsets(alpha, delta)[:alpha]
    starts = [s for s in sequence_starts(index, "test", alpha, delta).tolist()
              if all(int(s + o) in measured for o in inputs)]
    if not starts:
        return {}
    frames = max(starts) + frame_offsets(alpha, delta)
    truth = np.asarray(heights[frames[alpha:]], np.float64)
    sources = {"point_cloud": np.stack([measured[int(f)] for f in frames[:alpha]]),
               "synthetic": np.asarray(heights[frames[:alpha]], np.float64)}
    scores: dict[str, object] = {
        "origin": str(pd.Timestamp(index["date"].iloc[int(frames[alpha - 1])]).date())}
    origin_water = float(frame_soil_water(index)[int(frames[alpha - 1])])
    for name, load in models.items():
        module, encoder = load()
        scores[name] = {}
        for source, frames_mm in sources.items():
            mean, std = forecast_from_inputs(module, encoder, frames_mm, days_of_year[frames],
                                             samples, chunk, None,
                                             torch.Generator().manual_seed(seed), origin_water)
            accumulator = MetricAccumulator(alpha, with_uncertainty=True)
            accumulator.update(mean[None], truth[None], std[None])
            summary = accumulator.summary()
            scores[name][source] = {"rmse_mm": summary["rmse"], "mae_mm": summary["mae"],
                                    "mape_pct": summary["mape"], "astd_mm": summary["astd"]}
    return scores
