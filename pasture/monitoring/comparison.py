"""What the played seasons say: each schedule's figures pooled over the seasons and by year,
and every schedule against flying every 7 days, paired by month of a season (the same year,
site, seed, month and noise), with 95% intervals and the months a 0.5 mm interval would need.

A season is one (site, year, seed). Seeds share their year's weather and field, so they narrow
an interval only by the noise they draw (dropout masks, robot noise, the policy's choices); the
weather is what the schedules are really compared over. So the paired unit is a season's
month: months have weather of their own, and a month's error hardly carries the month before
(each flight corrects the level; the schedules fly at least every two weeks), so three test
years give fifteen nearly independent pairs where their seasons give three. The months are not
quite independent (a state crosses each boundary), so the intervals are a little narrow.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pasture.intervals import student_interval, units_for_half_width
from pasture.monitoring.season import SeasonTrace
from pasture.planning.comparison import HALF_WIDTH_MM

FIGURES = ("nowcast_rmse_mm", "forecast7_rmse_mm", "deployment_days", "measurements")
REFERENCE = "every_7_days"
BEST_PHASE = "best_phase"         # the reference's phase that was best in hindsight
SEASON_KEYS = ("site", "year", "seed")
SEASON = "season"                 # the `period` of a whole season's row


def season_rows(traces: dict[str, SeasonTrace], site: str, year: int, seed: int,
                dates: list[str]) -> list[dict[str, object]]:
    """Rows per schedule of a played season (a fixed schedule: the mean over its phases) and
    `best_phase` (the reference's best phase over the season): one of the whole season
    (`period` "season") and one per calendar month of its days `dates` (ISO; "YYYY-MM")."""
    best = traces[REFERENCE].best_phase()
    played = traces | {BEST_PHASE: traces[REFERENCE].phase(best)}
    months = np.array([day[:7] for day in dates])
    periods = [(SEASON, slice(None))] + [(month, months == month)
                                         for month in dict.fromkeys(months)]
    return [{"schedule": name, "period": period, "site": site, "year": year, "seed": seed}
            | ({"phase": best} if name == BEST_PHASE else {}) | _figures(trace.days(days))
            for period, days in periods for name, trace in played.items()]


def _figures(trace: SeasonTrace) -> dict[str, float]:
    summary = trace.summary()
    return {name: float(summary[name]) for name in FIGURES}


def season_comparison(table: pd.DataFrame) -> dict[str, object]:
    """The season metrics from `season_rows` of every season: `<schedule>` the whole seasons'
    figures' means, `by_year` the same per year, `paired_vs_every_7_days` each schedule's
    nowcast RMSE minus the reference's, paired by month of a season (module docstring)."""
    seasons = table[table["period"] == SEASON]
    schedules = list(dict.fromkeys(seasons["schedule"]))
    pooled = {name: _means(seasons[seasons["schedule"] == name]) for name in schedules}
    by_year = {str(year): {name: _means(rows[rows["schedule"] == name]) for name in schedules}
               for year, rows in seasons.groupby("year", sort=True)}
    months = table[table["period"] != SEASON]
    errors = months.pivot_table(index=[*SEASON_KEYS, "period"], columns="schedule",
                                values="nowcast_rmse_mm")
    paired = {}
    for name in schedules:
        if name == REFERENCE:
            continue
        difference = (errors[name] - errors[REFERENCE]).to_numpy()
        mean, interval = student_interval(difference)
        paired[name] = {"mean_difference_mm": mean, "ci95": interval, "n": len(difference),
                        "wins": int((difference < 0).sum()),
                        "months_for_half_mm": units_for_half_width(difference, HALF_WIDTH_MM)}
    return pooled | {"by_year": by_year, "paired_vs_every_7_days": paired,
                     "seasons": int(seasons[[*SEASON_KEYS]].drop_duplicates().shape[0]),
                     "months": int(len(errors)),
                     "years": sorted(int(year) for year in seasons["year"].unique())}


def calibration_report(traces: list[SeasonTrace], factor: float) -> dict[str, float]:
    """What the spread's calibration did on the validation seasons' flights: the factor and
    the innovation ratios' median before and after it."""
    def median_ratio(applied: float) -> float:
        return float(np.median(np.concatenate([t.innovation_ratios(applied) for t in traces])))

    return {"spread_factor": factor, "validation_seasons": len(traces),
            "innovation_ratio_median_uncalibrated": median_ratio(1.0),
            "innovation_ratio_median": median_ratio(factor)}


def _means(rows: pd.DataFrame) -> dict[str, float]:
    return {name: float(rows[name].mean()) for name in FIGURES}
