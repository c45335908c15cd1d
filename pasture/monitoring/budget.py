"""The deployment budget of a monitored pasture's season: the days already flown in the season
count against it, and a plan spends what is left at the pace that lasts to the season's end
(`nowcast.horizon_budget`), on the forecast's days inside the season only."""

from __future__ import annotations

import datetime
from collections.abc import Iterable
from dataclasses import dataclass

from pasture.monitoring.nowcast import horizon_budget


@dataclass(frozen=True)
class SeasonBudget:
    start: datetime.date
    end: datetime.date
    days: int                       # deployment days of the whole season
    flown: int                      # deployment days flown in it so far

    @property
    def left(self) -> int:
        return self.days - self.flown

    def allowance(self, as_of: datetime.date, dates: list[str]) -> tuple[list[int], int]:
        """The horizon's days (ISO `dates` after `as_of`) inside the season, by index, and the
        deployment days a plan on them may use."""
        first, last = self.start.isoformat(), self.end.isoformat()
        inside = [k for k, day in enumerate(dates) if first <= day <= last]
        season_left = (self.end - max(as_of, self.start - datetime.timedelta(days=1))).days
        return inside, horizon_budget(self.left, len(inside), season_left)


def season_budget(as_of: datetime.date, start: str, end: str, days: int,
                  flight_dates: Iterable[str]) -> SeasonBudget:
    """The budget of `as_of`'s season (MM-DD `start` to `end` of its year) of `days`
    deployment days, the days of the pasture's ingested flights (ISO) counting against it."""
    first = datetime.date.fromisoformat(f"{as_of.year}-{start}")
    last = datetime.date.fromisoformat(f"{as_of.year}-{end}")
    flown = {day for day in flight_dates if first.isoformat() <= day <= last.isoformat()}
    return SeasonBudget(first, last, days, len(flown))
