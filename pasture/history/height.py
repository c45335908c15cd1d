"""Dry matter to average sward height, and the year split used by every later stage.

Relations are chosen by name (`pasture.registry.get_height_relation`):
- `agpasture`: APSIM AgPasture's HeightfromDM curve,
  H = Hmin + (Hmax - Hmin) * (p - p*r + r) * r**(p - 1), r = min(DM / MassForMax, 1).
  Defaults 25 mm, 600 mm, 10000 kg/ha, p = 2.8 (1000 kg/ha -> 49 mm, 2000 -> 102, 4000 -> 255).
- `linear`: H = (DM - b) / a with user coefficients (a in kg/ha per mm, b in kg/ha), floored at 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd



@dataclass(frozen=True)
class AgPastureHeight:
    h_min_mm: float
    h_max_mm: float
    mass_for_max_kg_ha: float
    exponent: float

    def __call__(self, dry_matter_kg_ha: np.ndarray) -> np.ndarray:
        ratio = np.clip(np.asarray(dry_matter_kg_ha, dtype=float) / self.mass_for_max_kg_ha, 0, 1)
        p = self.exponent
        shape = (p - p * ratio + ratio) * ratio ** (p - 1.0)
        return self.h_min_mm + (self.h_max_mm - self.h_min_mm) * shape


@dataclass(frozen=True)
class LinearHeight:
    slope_kg_ha_per_mm: float
    intercept_kg_ha: float

    def __call__(self, dry_matter_kg_ha: np.ndarray) -> np.ndarray:
        height = (np.asarray(dry_matter_kg_ha, dtype=float) - self.intercept_kg_ha)
        return np.maximum(height / self.slope_kg_ha_per_mm, 0.0)


HeightRelation = Callable[[np.ndarray], np.ndarray]
MOST_MASS_KG_HA = 30000.0
"""The heaviest sward `mass_for_height` looks at."""


def mass_for_height(relation: HeightRelation, height_mm: float) -> float:
    """The dry matter (kg/ha) whose height the relation gives as `height_mm`: a residual a farm
    states as a height becomes the mass the growth model cuts to. Bisection, as the relations
    are non-decreasing in mass but have no closed inverse."""
    low, high = 0.0, MOST_MASS_KG_HA
    shortest, tallest = (float(relation(np.array([mass]))[0]) for mass in (low, high))
    if not shortest <= height_mm <= tallest:
        raise ValueError(f"a height of {height_mm:g} mm is outside what the height relation "
                         f"gives ({shortest:.0f} to {tallest:.0f} mm)")
    for _ in range(60):
        middle = 0.5 * (low + high)
        if float(relation(np.array([middle]))[0]) < height_mm:
            low = middle
        else:
            high = middle
    return high


def split_years(
    years: list[int] | np.ndarray, validation_years: int, test_years: int
) -> dict[int, str]:
    """The last `test_years` years are test, the `validation_years` before them validation."""
    ordered = sorted({int(year) for year in years})
    needed = validation_years + test_years + 1
    if len(ordered) < needed:
        raise ValueError(
            f"{len(ordered)} years ({ordered[0]}..{ordered[-1]}) cannot give "
            f"{test_years} test + {validation_years} validation years and at least one train year"
        )
    split = {year: "train" for year in ordered}
    for year in ordered[len(ordered) - test_years - validation_years: len(ordered) - test_years]:
        split[year] = "validation"
    for year in ordered[len(ordered) - test_years:]:
        split[year] = "test"
    return split


def height_history(
    yields: pd.DataFrame, relation: HeightRelation, split: dict[int, str]
) -> pd.DataFrame:
    """Daily sward height per site: `date, site, year, doy, green_dm_kg_ha, height_mm, split,
    soil_water` (NaN where the yield table has none; it weights the crop ensemble's members)."""
    history = yields[["date", "site", "year", "doy", "green_dm_kg_ha"]].copy()
    history["height_mm"] = relation(history["green_dm_kg_ha"].to_numpy())
    history["soil_water"] = (yields["soil_water"].to_numpy(np.float64) if "soil_water" in yields
                             else np.nan)
    history["split"] = history["year"].map(split).astype("string")
    return history.sort_values(["site", "date"]).reset_index(drop=True)


def day_of_year_statistics(history: pd.DataFrame) -> pd.DataFrame:
    """Mean and standard deviation of height per site and day of year, over the years."""
    grouped = history.groupby(["site", "doy"])["height_mm"]
    stats = grouped.agg(mean_mm="mean", std_mm="std", min_mm="min", max_mm="max", n_years="count")
    return stats.reset_index()


def season_summary(
    history: pd.DataFrame, growing_months: list[int], winter_months: list[int]
) -> dict[str, float]:
    """The mean height over growing-season months and the lowest winter height."""
    months = history["date"].dt.month
    growing = history.loc[months.isin(growing_months), "height_mm"]
    winter = history.loc[months.isin(winter_months), "height_mm"]
    return {
        "growing_season_mean_mm": float(growing.mean()),
        "growing_season_p05_mm": float(growing.quantile(0.05)),
        "growing_season_p95_mm": float(growing.quantile(0.95)),
        "winter_min_mm": float(winter.min()),
    }
