"""The crop-model ensemble forecast of field-mean sward height (operational grass-growth
forecasting: Ireland's MoSt, New Zealand's Pasture Growth Forecaster, Rawnsley et al. 2015).

From a forecast origin, the growth model's state that day (its standing green dry matter) is
carried forward with the daily net growth the model gave under each other year's weather, one
member per year, and the management calendar applied on the way: on a mowing day a member
above the residual is cut to it, as the growth model's own mowing does. Net growth is the
day's change of green dry matter with that day's harvest put back, so a member year's own
mowing does not leak into another year's trajectory.

Why growth rates and not a re-run of the growth model from the state: pcse's LINGRA steps about
400 days a second and its engines cannot be copied, so a re-run per origin and member (thousands
of origins, 60-day horizons, 25 members) would take hours; the daily growth rates are the
model's response to each year's weather, computed once. What it leaves out is the dependence
of growth on the state itself (a denser sward intercepting more light); a light-interception
correction of the rates measured no better on held-out years.

Members are weighted by how close their root-zone soil water was to the origin year's on the
origin day (`pasture.prediction.sequences.soil_water_weights`, as weighted ensemble streamflow
prediction does): a sward in a dry soil keeps growing slowly whatever rain the next weeks bring.
Measured on the five held-out years' field means, from every 5th growing-season day (members
1990-2015, bandwidth 0.5 x the members' spread): RMSE 9.35 -> 7.41 mm at lead 4, 24.9 -> 22.5 at
lead 15, the same at 30 and 60; better in every year at lead 15. Without soil water in the yield
table (an APSIM report that lacks it) the members weigh the same.

Works on any yield table (`pasture.history.growth.YIELD_COLUMNS`), LINGRA's or APSIM's: the
mowing days are the calendar days with a harvest in any member year and the residual is the
median green dry matter left on them (no harvest column: no mowing is applied).

`crop_prior` packs the training years' growth into the table a forecaster carries to condition
on the same ensemble (`pasture.prediction.sequences.CropPrior`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pasture.days import DAYS_IN_YEAR, calendar_days
from pasture.history.crop_prior import CropPrior, soil_water_weights


@dataclass(frozen=True)
class GrowthYears:
    """One site's yield table as calendar-day arrays (February 29 dropped)."""

    years: np.ndarray            # (Y,) calendar years, ascending and consecutive
    green_dm: np.ndarray         # (Y, 365) kg/ha at the end of each calendar day
    growth: np.ndarray           # (Y, 365) net growth during the next day (kg/ha; last: NaN)
    mowing_days: np.ndarray      # calendar days (1..365) of the management's mowing
    residual_kg_ha: float        # green dry matter a mowing leaves
    soil_water: np.ndarray       # (Y, 365) root-zone soil water at the end of each day (NaN:
                                 # the yield table has none)

    @classmethod
    def from_yields(cls, yields: pd.DataFrame) -> GrowthYears:
        """`yields`: one site's daily rows (`date`, `green_dm_kg_ha`, optionally
        `harvested_kg_ha` and `soil_water`)."""
        dates = pd.to_datetime(yields["date"])
        keep = ~((dates.dt.month == 2) & (dates.dt.day == 29)).to_numpy()
        rows = yields.loc[keep]
        day = calendar_days(rows["date"])
        year = pd.to_datetime(rows["date"]).dt.year.to_numpy()
        years = np.arange(year.min(), year.max() + 1)
        green = np.full((len(years), DAYS_IN_YEAR), np.nan)
        harvested = np.zeros((len(years), DAYS_IN_YEAR))
        water = np.full_like(green, np.nan)
        green[year - years[0], day - 1] = rows["green_dm_kg_ha"].to_numpy(np.float64)
        if "soil_water" in rows:
            water[year - years[0], day - 1] = rows["soil_water"].to_numpy(np.float64)
        if "harvested_kg_ha" in rows:
            harvested[year - years[0], day - 1] = np.nan_to_num(
                rows["harvested_kg_ha"].to_numpy(np.float64))
        flat_green = green.reshape(-1)
        flat_growth = np.full(flat_green.shape, np.nan)
        flat_growth[:-1] = np.diff(flat_green) + harvested.reshape(-1)[1:]
        mowed = harvested > 0
        mowing_days = np.flatnonzero(mowed.any(axis=0)) + 1
        residual = float(np.median(green[mowed])) if mowed.any() else np.inf
        return cls(years, green, flat_growth.reshape(green.shape), mowing_days, residual, water)

    def forecast(self, origin_years: np.ndarray, origin_days: np.ndarray, leads: int,
                 members: Callable[[int], np.ndarray], to_height: Callable[[np.ndarray],
                                                                           np.ndarray],
                 soil_water_bandwidth: float | None = None,
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Ensemble mean and std (mm) of field-mean height for leads 1..`leads` days after each
        origin (its year and calendar day, whose green dry matter is the state): (O, leads)
        each. `members(year)` names the member years of an origin year (a year's own weather is
        never its member); a member whose weather ends before the horizon does is left out.
        Members are weighted by soil water (`soil_water_weights`) unless the bandwidth is
        None."""
        if not 1 <= leads <= DAYS_IN_YEAR:
            raise ValueError(f"leads must be 1..{DAYS_IN_YEAR} days, got {leads}")
        flat_growth = self.growth.reshape(-1)
        origin_years = np.asarray(origin_years)
        origin_days = np.asarray(origin_days)
        mean = np.full((len(origin_years), leads), np.nan)
        std = np.full_like(mean, np.nan)
        mowing = np.zeros(DAYS_IN_YEAR + 1, dtype=bool)
        mowing[self.mowing_days] = True
        for origin_year in np.unique(origin_years):
            at = np.flatnonzero(origin_years == origin_year)
            member_rows = np.asarray(members(int(origin_year)), dtype=np.int64) - self.years[0]
            days = origin_days[at]
            state = np.repeat(
                self.green_dm[origin_year - self.years[0], days - 1][:, None],
                len(member_rows), axis=1)                                  # (origins, members)
            position = member_rows[None, :] * DAYS_IN_YEAR + (days - 1)[:, None]
            member_water = self.soil_water[member_rows][:, days - 1].T      # (origins, members)
            origin_water = self.soil_water[origin_year - self.years[0], days - 1]
            valid = np.ones(state.shape, dtype=bool)
            weighed: np.ndarray | None = None      # the valid members the weights are for
            for lead in range(1, leads + 1):
                inside = position < flat_growth.size
                step = flat_growth[np.minimum(position, flat_growth.size - 1)]
                valid &= inside & np.isfinite(step)
                state = np.maximum(state + np.where(valid, step, 0.0), 0.0)
                position = position + 1
                calendar_day = (days - 1 + lead) % DAYS_IN_YEAR + 1
                cut = mowing[calendar_day][:, None]
                state = np.where(cut, np.minimum(state, self.residual_kg_ha), state)
                some = valid.any(axis=1)
                if weighed is None or not np.array_equal(valid, weighed):  # members ran out
                    weight = np.zeros(state.shape)
                    weight[some] = soil_water_weights(member_water[some], origin_water[some],
                                                      soil_water_bandwidth, valid[some])
                    weighed = valid.copy()
                heights = to_height(state)
                centre = (weight * heights).sum(axis=1)
                spread = np.where(valid, heights - centre[:, None], 0.0)
                mean[at, lead - 1] = np.where(some, centre, np.nan)
                std[at, lead - 1] = np.where(
                    some, np.sqrt((weight * np.square(spread)).sum(axis=1)), np.nan)
        return mean, std


def crop_prior(growth: Sequence[GrowthYears], member_years: Sequence[int], horizon_days: int,
               to_height: Callable[[np.ndarray], np.ndarray],
               soil_water_bandwidth: float | None = None) -> CropPrior:
    """The members (each site's `member_years`, e.g. the training years) as a `CropPrior` that
    reaches `horizon_days`: a member whose growth ends before its horizon is left out. The mowing
    days are those of any site, the residual the sites' median. The members carry their soil
    water (weighted with `soil_water_bandwidth`) where every member has it."""
    rows, years, water = [], [], []
    for site in growth:
        flat = site.growth.reshape(-1)
        for year in member_years:
            first = (int(year) - int(site.years[0])) * DAYS_IN_YEAR
            member = flat[first:first + DAYS_IN_YEAR + horizon_days] if first >= 0 else []
            if len(member) == DAYS_IN_YEAR + horizon_days and np.isfinite(member).all():
                rows.append(member)
                years.append(int(year))
                water.append(site.soil_water[int(year) - int(site.years[0])])
    if not rows:
        raise ValueError(f"no member year of {list(member_years)} has growth to a "
                         f"{horizon_days}-day horizon")
    mowed = [site for site in growth if len(site.mowing_days)]
    top = max(float(np.nanmax(site.green_dm)) for site in growth) * 2.0 + 1.0
    dry_matter = np.linspace(0.0, top, 2049)
    return CropPrior(np.stack(rows), tuple(years), tuple(sorted({int(day) for site in mowed
                                                    for day in site.mowing_days})),
                     float(np.median([site.residual_kg_ha for site in mowed])) if mowed else 0.0,
                     dry_matter, np.asarray(to_height(dry_matter), np.float64),
                     np.stack(water) if np.isfinite(water).all() else None,
                     soil_water_bandwidth)
