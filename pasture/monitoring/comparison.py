"""What the played seasons say: each schedule's figures pooled over the seasons and by year,
and every schedule against flying every 7 days, paired by season (the same year, site, seed
and noise), with 95% intervals and the seasons a 0.5 mm interval would need.

A season is one (site, year, seed). Seeds share their year's weather and field, so they narrow
an interval only by the noise they draw (dropout masks, robot noise, the policy's choices); the
years are what the schedules are really compared over.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pasture.monitoring.season import SeasonTrace
from pasture.planning.comparison import HALF_WIDTH_MM, student_interval, units_for_half_width

FIGURES = ("nowcast_rmse_mm", "forecast7_rmse_mm", "deployment_days", "measurements")
REFERENCE = "every_7_days"
BEST_PHASE = "best_phase"         # the reference's phase that was best in hindsight
SEASON_KEYS = ("site", "year", "seed")


def season_rows(traces: dict[str, SeasonTrace], site: str, year: int,
                seed: int) -> list[dict[str, object]]:
    """One row per schedule of a played season (a fixed schedule: the mean over its phases),
    and `best_phase`: the reference's best phase."""
    rows = [{"schedule": name} | _figures(trace) for name, trace in traces.items()]
    reference = traces[REFERENCE]
    best = reference.best_phase()
    rows.append({"schedule": BEST_PHASE, "phase": best} | _figures(reference.phase(best)))
    return [row | {"site": site, "year": year, "seed": seed} for row in rows]


def _figures(trace: SeasonTrace) -> dict[str, float]:
    summary = trace.summary()
    return {name: float(summary[name]) for name in FIGURES}


def season_comparison(table: pd.DataFrame) -> dict[str, object]:
    """The season metrics from `season_rows` of every season: `<schedule>` the figures'
    means over the seasons, `by_year` the same per year, `paired_vs_every_7_days` each
    schedule's nowcast RMSE minus the reference's, paired by season."""
    schedules = list(dict.fromkeys(table["schedule"]))
    pooled = {name: _means(table[table["schedule"] == name]) for name in schedules}
    by_year = {str(year): {name: _means(rows[rows["schedule"] == name]) for name in schedules}
               for year, rows in table.groupby("year", sort=True)}
    errors = table.pivot_table(index=list(SEASON_KEYS), columns="schedule",
                               values="nowcast_rmse_mm")
    paired = {}
    for name in schedules:
        if name == REFERENCE:
            continue
        difference = (errors[name] - errors[REFERENCE]).to_numpy()
        mean, interval = student_interval(difference)
        paired[name] = {"mean_difference_mm": mean, "ci95": interval, "n": len(difference),
                        "wins": int((difference < 0).sum()),
                        "seasons_for_half_mm": units_for_half_width(difference,
                                                                    HALF_WIDTH_MM)}
    return pooled | {"by_year": by_year, "paired_vs_every_7_days": paired,
                     "seasons": int(len(errors)),
                     "years": sorted(int(year) for year in table["year"].unique())}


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
