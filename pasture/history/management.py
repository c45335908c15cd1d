"""A farm's dated management (cuts, grazings, fertiliser, a production level per year), the
events a growth model is driven by or, where the model ran its own (an APSIM report), is set
beside. Operational grass-growth forecasters ingest the same (MoSt reads grazing and cutting
dates from PastureBase)."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pandas as pd

from pasture.history.lingra_parameters import ProductionLevel

Defoliation = Literal["mow", "graze"]
DEFOLIATIONS: tuple[Defoliation, ...] = ("mow", "graze")
"""LINGRA knows one defoliation, green leaf cut to a residual mass; a grazing is simulated as
one, on its day (the animals' days on the paddock are not modelled)."""
HARVEST_MATCH_DAYS = 1
"""A report's harvest within a day of an event is that event's (LINGRA's shows the day after)."""


@dataclass(frozen=True)
class ManagementTable:
    """A farm's dated management, year by year: for each year it covers it replaces the yearly
    calendar (`pasture.history.lingra.Management`), so cuts and grazings can fall on other days
    in other years."""

    defoliations: tuple[tuple[dt.date, Defoliation, float], ...]  # day, event, residual kg/ha
    nitrogen: tuple[tuple[dt.date, float], ...] = ()               # day, kg N/ha
    production_levels: dict[int, ProductionLevel] = field(default_factory=dict)  # by year

    def years(self) -> set[int]:
        return ({day.year for day, _, _ in self.defoliations}
                | {day.year for day, _ in self.nitrogen} | set(self.production_levels))


def beside_harvests(yields: pd.DataFrame, farm: ManagementTable) -> dict[str, object]:
    """The table's defoliations beside the harvests a yield table reports, over the years both
    cover: the events with a harvest within `HARVEST_MATCH_DAYS`, the events without one and
    the harvests no event explains (dates as text). Nothing is changed: a model that ran its
    own management is only compared with the farm's."""
    years = farm.years() & set(yields["year"].unique().tolist())
    shown = yields[(yields["harvested_kg_ha"] > 0) & yields["year"].isin(years)]
    harvests = pd.DatetimeIndex(shown["date"]).normalize().unique().sort_values()
    events = pd.DatetimeIndex([day for day, _, _ in farm.defoliations if day.year in years])
    apart = (np.abs((harvests.to_numpy()[None, :] - events.to_numpy()[:, None])
                    .astype("timedelta64[D]").astype(np.int64)) <= HARVEST_MATCH_DAYS
             if len(events) and len(harvests) else np.zeros((len(events), len(harvests)), bool))
    return {
        "years": sorted(int(year) for year in years),
        "events_with_a_harvest": int(apart.any(axis=1).sum()),
        "events_without": [day.strftime("%Y-%m-%d") for day in events[~apart.any(axis=1)]],
        "harvests_without_an_event": [day.strftime("%Y-%m-%d")
                                      for day in harvests[~apart.any(axis=0)]],
    }
