"""Sequences of heightmaps: alpha input frames at stride delta, then alpha target frames.

Normalisation statistics and the day-of-year climatology come from training frames only, so
changing which years are held out for validation or test never changes what a model sees.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from pasture.days import DAYS_IN_YEAR, calendar_days
from pasture.history.crop_prior import CropPrior

if TYPE_CHECKING:  # imported where tensors are made: the calendar helpers serve torch-free stages
    import torch


def frame_soil_water(index: pd.DataFrame) -> np.ndarray:
    """The growth model's soil water on each frame's day (the heightmaps index's `soil_water`),
    NaN where the index has none (a perceived flight's): the crop prior then weighs its
    members the same."""
    if "soil_water" not in index:
        return np.full(len(index), np.nan)
    return index["soil_water"].to_numpy(np.float64)


def frame_offsets(alpha: int, delta: int) -> np.ndarray:
    """Offsets (days) of the 2 alpha frames of a sequence from its first frame."""
    return delta * np.arange(2 * alpha)


def window_starts(index: pd.DataFrame, split: str, frames: int, delta: int) -> np.ndarray:
    """First frames of every run of `frames` frames at stride `delta` over consecutive days of
    one site, all in `split` (index: the heightmaps' table with columns frame, date, site,
    split)."""
    offsets = delta * np.arange(frames)
    span = int(offsets[-1])
    count = len(index)
    if count <= span:
        return np.zeros(0, dtype=np.int64)
    dates = pd.to_datetime(index["date"]).to_numpy()
    sites = index["site"].to_numpy()
    in_split = index["split"].to_numpy() == split
    first = np.arange(count - span)
    last = first + span
    contiguous = (sites[first] == sites[last]) & (
        (dates[last] - dates[first]) == np.timedelta64(span, "D")
    )
    every_in_split = np.ones(len(first), dtype=bool)
    for offset in offsets:
        every_in_split &= in_split[first + offset]
    return first[contiguous & every_in_split]


def sequence_starts(index: pd.DataFrame, split: str, alpha: int, delta: int) -> np.ndarray:
    """First frames of every sequence (2 alpha frames, `frame_offsets`) in `split`."""
    return window_starts(index, split, 2 * alpha, delta)


def climatology_table(index: pd.DataFrame, split: str = "train") -> np.ndarray:
    """Mean field height (mm) per calendar day 1..365 (`calendar_days`) over the `split`
    frames."""
    rows = index[index["split"] == split]
    means = rows.groupby(calendar_days(rows["date"]))["mean_mm"].mean()
    table = means.reindex(range(1, DAYS_IN_YEAR + 1)).ffill().bfill().to_numpy(np.float64)
    if np.isnan(table).any():
        raise ValueError(f"no {split} frames to build a day-of-year climatology from")
    return table


@dataclass(frozen=True)
class FeatureEncoder:
    """Turns frames (mm) and days of year into model tensors and back.

    `condition` adds what no 15-frame window shows:
    - `"climatology"`: for every frame, the training years' mean height on its day of year, as
      a constant channel (inputs) or value (future steps): the calendar a farmer knows (mowing
      dates, seasonal growth);
    - `"crop_ensemble"`: the same input channel; each future step gets the crop-model
      ensemble's forecast from the last input map (`prior`) instead, as the climatology on the
      origin day plus the ensemble's mean change to that step (so a climatology anchor becomes
      the crop-ensemble forecast), and the ensemble's spread;
    - `"none"`: heights only, as the paper.
    """

    alpha: int
    delta: int
    mean_mm: float
    std_mm: float
    climatology_mm: tuple[float, ...]
    condition: str                       # "climatology", "crop_ensemble" or "none"
    prior: CropPrior | None = None       # needed by "crop_ensemble"

    def __post_init__(self) -> None:
        if (self.condition == "crop_ensemble") != (self.prior is not None):
            raise ValueError("a crop prior is needed by, and only by, condition 'crop_ensemble'")

    @classmethod
    def fit(cls, heights: np.ndarray, index: pd.DataFrame, alpha: int, delta: int,
            condition: str, prior: CropPrior | None = None) -> FeatureEncoder:
        """Statistics from the training frames only."""
        train_frames = index.loc[index["split"] == "train", "frame"].to_numpy()
        if len(train_frames) == 0:
            raise ValueError("no training frames: the height stage's split has no 'train' years")
        total, total_sq, count = 0.0, 0.0, 0
        for chunk in np.array_split(train_frames, max(1, len(train_frames) // 256)):
            values = np.asarray(heights[chunk], dtype=np.float64)
            total += values.sum()
            total_sq += np.square(values).sum()
            count += values.size
        mean = total / count
        std = float(np.sqrt(max(total_sq / count - mean**2, 1e-12)))
        return cls(alpha, delta, float(mean), std, tuple(climatology_table(index)), condition,
                   prior)

    @property
    def input_channels(self) -> int:
        return 1 if self.condition == "none" else 2

    @property
    def future_channels(self) -> int:
        return {"none": 0, "climatology": 1, "crop_ensemble": 2}[self.condition]

    def normalise(self, heights_mm: np.ndarray) -> np.ndarray:
        return (heights_mm - self.mean_mm) / self.std_mm

    def to_mm(self, values: np.ndarray) -> np.ndarray:
        return values * self.std_mm + self.mean_mm

    def encode(self, input_frames_mm: np.ndarray, days_of_year: np.ndarray,
               origin_year: np.ndarray | None = None, origin_mm: np.ndarray | None = None,
               origin_soil_water: np.ndarray | None = None,
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """input frames (B, alpha, M, N) in mm and the calendar days (B, 2 alpha) of all frames to
        `inputs` (B, alpha, C, M, N) and `future` (B, alpha, C_f), float32. For training
        windows only: `origin_year` (B,), whose member the crop prior leaves out, and
        `origin_mm` (B,), the whole field's mean height on the last input day (default: the
        frames' own), so a window gets the field's prior as a whole field does.
        `origin_soil_water` (B,), the growth model's soil water on the last input day, weights
        the crop prior's members (None or NaN: the same weights)."""
        frames_mm = np.asarray(input_frames_mm, dtype=np.float64)
        heights = self.normalise(frames_mm)
        channels = [heights]
        future = np.zeros((*days_of_year.shape[:1], self.alpha, 0))
        if self.condition != "none":
            clim_mm = np.asarray(self.climatology_mm)[days_of_year - 1]
            clim = self.normalise(clim_mm)
            channels.append(np.broadcast_to(clim[:, : self.alpha, None, None], heights.shape))
            future = clim[:, self.alpha:, None]
        if self.prior is not None:
            if origin_mm is None:
                origin_mm = frames_mm[:, -1].mean(axis=(1, 2))
            mean, spread = self.prior.forecast(origin_mm, days_of_year[:, self.alpha - 1],
                                               self.delta * np.arange(1, self.alpha + 1),
                                               origin_year, origin_soil_water)
            level = clim_mm[:, self.alpha - 1, None] + mean - origin_mm[:, None]
            future = np.stack([self.normalise(level), spread / self.std_mm], axis=2)
        inputs = np.stack(channels, axis=2)
        import torch

        return (torch.from_numpy(inputs.astype(np.float32)),
                torch.from_numpy(future.astype(np.float32)))

    def as_dict(self) -> dict[str, object]:
        return {"alpha": self.alpha, "delta": self.delta, "mean_mm": self.mean_mm,
                "std_mm": self.std_mm, "climatology_mm": list(self.climatology_mm),
                "condition": self.condition,
                "prior": None if self.prior is None else self.prior.as_dict()}

    @classmethod
    def from_dict(cls, values: dict[str, object]) -> FeatureEncoder:
        prior = values.get("prior")
        return cls(int(values["alpha"]), int(values["delta"]), float(values["mean_mm"]),
                   float(values["std_mm"]), tuple(float(v) for v in values["climatology_mm"]),
                   str(values["condition"]), None if prior is None else CropPrior.from_dict(prior))


class SequenceSampler:
    """Random (or fixed) sequences, optionally cropped to square windows, as model tensors."""

    def __init__(self, heights: np.ndarray, days_of_year: np.ndarray, starts: np.ndarray,
                 encoder: FeatureEncoder, crop: int | None,
                 years: np.ndarray | None = None, soil_water: np.ndarray | None = None) -> None:
        """`years`: the calendar year of every frame, where a sequence's own year must be left
        out of the crop prior's members (the training split); `soil_water`: the growth model's
        soil water on every frame's day, which weights the crop prior's members."""
        if len(starts) == 0:
            raise ValueError("no complete sequences in this split for the chosen alpha and delta")
        self.heights, self.days_of_year, self.starts = heights, days_of_year, starts
        self.encoder, self.crop, self.years = encoder, crop, years
        self.soil_water = soil_water
        self.offsets = frame_offsets(encoder.alpha, encoder.delta)

    def batch(self, rng: np.random.Generator,
              size: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(inputs, future, targets) of `size` random sequences and windows."""
        chosen = rng.choice(self.starts, size=size)
        rows, cols = self.heights.shape[1:]
        crop_r = min(self.crop or rows, rows)
        crop_c = min(self.crop or cols, cols)
        tops = rng.integers(0, rows - crop_r + 1, size=size)
        lefts = rng.integers(0, cols - crop_c + 1, size=size)
        frames = chosen[:, None] + self.offsets[None]
        windows = np.stack([
            self.heights[frame_row][:, top:top + crop_r, left:left + crop_c]
            for frame_row, top, left in zip(frames, tops, lefts, strict=True)
        ])
        origins = frames[:, self.encoder.alpha - 1]
        origin_mm = np.array([np.asarray(self.heights[origin], np.float64).mean()
                              for origin in origins])
        origin_year = None if self.years is None else self.years[origins]
        water = None if self.soil_water is None else self.soil_water[origins]
        return self.tensors(windows, self.days_of_year[frames], origin_year, origin_mm, water)

    def tensors(self, windows_mm: np.ndarray, days_of_year: np.ndarray,
                origin_year: np.ndarray | None = None, origin_mm: np.ndarray | None = None,
                origin_soil_water: np.ndarray | None = None,
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        alpha = self.encoder.alpha
        inputs, future = self.encoder.encode(windows_mm[:, :alpha], days_of_year, origin_year,
                                             origin_mm, origin_soil_water)
        import torch

        targets = torch.from_numpy(
            self.encoder.normalise(windows_mm[:, alpha:].astype(np.float64)).astype(np.float32))
        return inputs, future, targets
