"""What a growth history says of the sward a farmer sees: its height just after each cut and its
net growth through the growing season, the two figures measured swards are compared on
(docs/growth-validation.md: the FAO experiments' residuals give 26-28 mm, their May-September
growth 67-75 kg DM/ha/day)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pasture.history.height import HeightRelation


def net_growth(yields: pd.DataFrame) -> pd.Series:
    """Each day's change of green dry matter with that day's harvest put back (kg/ha/day), by
    row of `yields` (a site's first day has none: NaN)."""
    change = yields.groupby("site", sort=False)["green_dm_kg_ha"].diff()
    return change + yields["harvested_kg_ha"]


def sward_summary(yields: pd.DataFrame, relation: HeightRelation,
                  growing_months: list[int]) -> dict[str, float]:
    """The median height on the days a harvest shows (what a cut leaves) and the median net
    growth over the growing-season months."""
    cut = yields["harvested_kg_ha"].to_numpy() > 0
    heights = relation(yields.loc[cut, "green_dm_kg_ha"].to_numpy())
    growing = yields["date"].dt.month.isin(growing_months)
    return {
        "after_cut_height_mm_median": float(np.median(heights)) if cut.any() else float("nan"),
        "growing_season_net_growth_kg_ha_day_median": float(net_growth(yields)[growing].median()),
    }
