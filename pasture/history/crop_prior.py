"""The crop-model ensemble as a forecast prior: each member year's growth carried from an
observed origin height, members weighted by the origin's soil water. Built from the ensemble by
`pasture.history.ensemble.crop_prior`; carried by the forecasters that condition on it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pasture.days import DAYS_IN_YEAR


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
