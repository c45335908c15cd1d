"""Forecasts of whole fields over a set of sequence starts, for scoring and figures.

Every forecast mean is clipped at 0 mm, as the heightmaps are: a sward has no negative height,
and a linear trend or a shifted climatology would otherwise predict one after a mowing."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from pasture.prediction.baselines import Baseline
from pasture.prediction.mc_dropout import forecast_field
from pasture.prediction.sequences import FeatureEncoder, frame_offsets
from pasture.prediction.tiling import Tiling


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
                         tiling: Tiling | None) -> tuple[np.ndarray, np.ndarray | None]:
    """Mean (clipped at 0) and std (None for the deterministic pass, `samples` = 0) in mm of the
    alpha frames after `inputs_mm` (alpha, M, N); `days_of_year` covers all 2 alpha frames.
    The inputs may come from anywhere: synthesised maps or a flight's point clouds."""
    inputs, future = encoder.encode(np.asarray(inputs_mm, np.float64)[None], days_of_year[None])
    mean, variance = forecast_field(module, inputs, future, samples, chunk, tiling)
    mean_mm = np.maximum(encoder.to_mm(mean[0].double().numpy()), 0.0)
    std_mm = (None if variance is None
              else np.sqrt(variance[0].double().numpy()) * encoder.std_mm)
    return mean_mm, std_mm


def model_forecasts(module: nn.Module, encoder: FeatureEncoder, heights: np.ndarray,
                    days_of_year: np.ndarray, starts: np.ndarray, samples: int, chunk: int,
                    tiling: Tiling | None, seed: int) -> Iterator[Forecast]:
    """One forecast per start: MC dropout mean and std with `samples` > 0, else the
    deterministic pass. Seeded per start, so a forecast does not depend on which others ran."""
    alpha = encoder.alpha
    for start in starts:
        frames, days = sequence_frames(heights, days_of_year, int(start), alpha, encoder.delta)
        torch.manual_seed(seed * 1_000_003 + int(start))
        mean_mm, std_mm = forecast_from_inputs(module, encoder, frames[:alpha], days, samples,
                                               chunk, tiling)
        yield Forecast(int(start), frames[alpha:], mean_mm, std_mm)


def baseline_forecasts(baseline: Baseline, climatology_mm: np.ndarray, heights: np.ndarray,
                       days_of_year: np.ndarray, starts: np.ndarray, alpha: int,
                       delta: int) -> Iterator[Forecast]:
    for start in starts:
        frames, days = sequence_frames(heights, days_of_year, int(start), alpha, delta)
        mean = baseline(frames[None, :alpha], days[None], climatology_mm)[0]
        yield Forecast(int(start), frames[alpha:], np.maximum(mean, 0.0), None)
