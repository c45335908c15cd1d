"""Sequences of heightmaps: alpha input frames at stride delta, then alpha target frames.

Normalisation statistics and the day-of-year climatology come from training frames only, so
changing which years are held out for validation or test never changes what a model sees.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

if TYPE_CHECKING:  # imported where tensors are made: the calendar helpers serve torch-free stages
    import torch

DAYS_IN_YEAR = 365


def calendar_days(dates: pd.Series | np.ndarray) -> np.ndarray:
    """Day of a 365-day calendar (1..365): in leap years February 29 shares February 28's day
    and later days move back by one, so fixed-date management (mowing on 15 May) falls on the
    same day every year."""
    stamps = pd.DatetimeIndex(pd.to_datetime(dates))
    day = stamps.day_of_year.to_numpy().astype(np.int64)
    late_in_leap_year = stamps.is_leap_year & (stamps.month > 2)
    return day - late_in_leap_year.astype(np.int64) - (
        stamps.is_leap_year & (stamps.month == 2) & (stamps.day == 29)).astype(np.int64)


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


def soil_water_weights(member_water: np.ndarray, origin_water: np.ndarray,
                       bandwidth: float | None, allowed: np.ndarray | None = None) -> np.ndarray:
    """Member weights (B, M), each row summing to 1, from the root-zone soil water of the
    members (B, M) and of the origin (B,) on the origin's calendar day: a Gaussian kernel
    `bandwidth` x the members' spread wide (weighted ensemble streamflow prediction, Werner et
    al. 2004). A water-limited sward's next weeks of growth depend on the water it starts with,
    which another year's weather does not carry. Only `allowed` members (B, M; default all)
    get weight. A row weighs its allowed members the same where `bandwidth` is None, the
    origin's water is unknown (NaN), an allowed member's is, or they are all the same."""
    member_water = np.asarray(member_water, np.float64)
    origin_water = np.asarray(origin_water, np.float64)
    allowed = (np.ones(member_water.shape, dtype=bool) if allowed is None
               else np.asarray(allowed, dtype=bool))
    weights = allowed.astype(np.float64)
    if bandwidth is not None:
        complete = ~(allowed & ~np.isfinite(member_water)).any(axis=1)
        water = np.where(allowed & complete[:, None], member_water, 0.0)
        count = allowed.sum(axis=1)
        centre = water.sum(axis=1) / count
        spread = np.sqrt(np.where(allowed, np.square(water - centre[:, None]), 0.0).sum(axis=1)
                         / count)
        known = complete & np.isfinite(origin_water) & (spread > 0)
        squared = np.where(allowed, np.square(
            (water - np.where(known, origin_water, 0.0)[:, None])
            / (bandwidth * np.where(known, spread, 1.0)[:, None])), np.inf)
        kernel = np.exp(-0.5 * (squared - squared.min(axis=1, keepdims=True)))
        weights = np.where(known[:, None], kernel, weights)
    return weights / weights.sum(axis=1, keepdims=True)


@dataclass(frozen=True)
class CropPrior:
    """The crop-model ensemble (`pasture.history.ensemble`) as a table a forecaster carries:
    each member year's daily net growth, the mowing calendar and the height relation.

    From any origin (a calendar day and the field-mean height seen that day) it carries the state
    through every member as the `crop_ensemble` forecast does, but from the measured height
    rather than the growth model's own state: the measurement is the better estimate of today's
    sward, and a registered model then needs nothing but its input maps. Given the origin's
    root-zone soil water, members are weighted by how close theirs was on that day
    (`soil_water_weights`). Built by `pasture.history.ensemble.crop_prior`; reaches
    `growth_kg_ha.shape[1] - 365` days ahead.
    """

    growth_kg_ha: np.ndarray      # (members, 365 + horizon): net growth during the day after
                                  # calendar day d of the member year at column d - 1, running
                                  # on into the next year
    member_years: tuple[int, ...] # each member's weather year
    mowing_days: tuple[int, ...]  # calendar days (1..365) cut to the residual
    residual_kg_ha: float
    dry_matter_kg_ha: np.ndarray  # increasing grid of the height relation ...
    height_mm: np.ndarray         # ... and its heights (non-decreasing)
    soil_water: np.ndarray | None = None   # (members, 365) at the end of each calendar day
    soil_water_bandwidth: float | None = None   # None: members weigh the same

    def __post_init__(self) -> None:
        if self.growth_kg_ha.ndim != 2 or len(self.growth_kg_ha) == 0:
            raise ValueError("a crop prior needs at least one member's growth")
        if len(self.member_years) != len(self.growth_kg_ha):
            raise ValueError("a crop prior needs one weather year per member")
        if not np.isfinite(self.growth_kg_ha).all():
            raise ValueError("a crop prior's member growth must be finite to its horizon")
        if np.any(np.diff(self.dry_matter_kg_ha) <= 0) or np.any(np.diff(self.height_mm) < 0):
            raise ValueError("the height relation table must be increasing")
        if (self.soil_water is not None
                and self.soil_water.shape != (len(self.growth_kg_ha), DAYS_IN_YEAR)):
            raise ValueError(f"a crop prior's soil water must be (members, {DAYS_IN_YEAR})")

    @property
    def horizon_days(self) -> int:
        return self.growth_kg_ha.shape[1] - DAYS_IN_YEAR

    def forecast(self, origin_height_mm: np.ndarray, origin_day: np.ndarray,
                 leads: np.ndarray, origin_year: np.ndarray | None = None,
                 origin_soil_water: np.ndarray | None = None,
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Ensemble mean and std (mm) of field-mean height `leads` days (ascending, >= 1) after
        each origin: (B, L) each. `origin_height_mm` (B,) is the height seen on the origin's
        calendar day `origin_day` (B,, 1..365). An origin in a member's own year
        (`origin_year`, training sequences) leaves that member out: its weather is the truth.
        `origin_soil_water` (B,; NaN or None: unknown) weights the members."""
        leads = np.asarray(leads, dtype=np.int64)
        if leads.min() < 1 or leads.max() > self.horizon_days:
            raise ValueError(f"leads must lie in 1..{self.horizon_days} days, got "
                             f"{leads.min()}..{leads.max()}")
        origin_day = np.asarray(origin_day, dtype=np.int64)
        state = np.interp(np.asarray(origin_height_mm, np.float64), self.height_mm,
                          self.dry_matter_kg_ha)
        state = np.repeat(state[:, None], len(self.growth_kg_ha), axis=1)  # (B, members)
        mowing = np.zeros(DAYS_IN_YEAR + 1, dtype=bool)
        mowing[list(self.mowing_days)] = True
        weight = np.ones(state.shape)
        if origin_year is not None:
            weight = (np.asarray(origin_year)[:, None]
                      != np.asarray(self.member_years)[None, :]).astype(np.float64)
            if not weight.any(axis=1).all():
                raise ValueError("an origin's year is the crop prior's only member year")
        if self.soil_water is not None and origin_soil_water is not None:
            weight = soil_water_weights(self.soil_water[:, origin_day - 1].T, origin_soil_water,
                                        self.soil_water_bandwidth, weight > 0)
        weight /= weight.sum(axis=1, keepdims=True)
        mean = np.empty((len(state), len(leads)))
        std = np.empty_like(mean)
        reported = {int(lead): column for column, lead in enumerate(leads)}
        for lead in range(1, int(leads.max()) + 1):
            state = np.maximum(state + self.growth_kg_ha[:, origin_day + lead - 2].T, 0.0)
            cut = mowing[(origin_day - 1 + lead) % DAYS_IN_YEAR + 1][:, None]
            state = np.where(cut, np.minimum(state, self.residual_kg_ha), state)
            if lead in reported:
                heights = np.interp(state, self.dry_matter_kg_ha, self.height_mm)
                centre = (weight * heights).sum(axis=1)
                mean[:, reported[lead]] = centre
                std[:, reported[lead]] = np.sqrt(
                    (weight * np.square(heights - centre[:, None])).sum(axis=1))
        return mean, std

    def as_dict(self) -> dict[str, object]:
        return {"growth_kg_ha": self.growth_kg_ha.tolist(),
                "member_years": list(self.member_years), "mowing_days": list(self.mowing_days),
                "residual_kg_ha": self.residual_kg_ha,
                "dry_matter_kg_ha": self.dry_matter_kg_ha.tolist(),
                "height_mm": self.height_mm.tolist(),
                "soil_water": None if self.soil_water is None else self.soil_water.tolist(),
                "soil_water_bandwidth": self.soil_water_bandwidth}

    @classmethod
    def from_dict(cls, values: dict[str, object]) -> CropPrior:
        return cls(np.asarray(values["growth_kg_ha"], np.float64),
                   tuple(int(year) for year in values["member_years"]),
                   tuple(int(day) for day in values["mowing_days"]),
                   float(values["residual_kg_ha"]),
                   np.asarray(values["dry_matter_kg_ha"], np.float64),
                   np.asarray(values["height_mm"], np.float64),
                   None if values.get("soil_water") is None
                   else np.asarray(values["soil_water"], np.float64),
                   values.get("soil_water_bandwidth"))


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
