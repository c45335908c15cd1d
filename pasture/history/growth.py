"""Daily pasture yield tables, the common output of every growth backend.

Columns (APSIM-style): `date, site, year, doy, green_dm_kg_ha` (standing green/live above-ground
dry matter), `harvested_kg_ha` (removed that day), `lai` (NaN where a backend has none).
Backends: `lingra` (pcse's LINGRA driven by the weather table, `pasture.history.lingra`) and
`apsim` (a real APSIM Next Generation Report table, mapped by `yields_from_report`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from pasture.errors import InputError

YIELD_COLUMNS = ("date", "site", "year", "doy", "green_dm_kg_ha", "harvested_kg_ha", "lai",
                 "soil_water")
YIELD_UNITS = {"green_dm_kg_ha": "kg/ha", "harvested_kg_ha": "kg/ha", "lai": "m2/m2",
               "soil_water": "m3/m3 (LINGRA) or the APSIM report's unit"}


def yields_from_report(
    report: pd.DataFrame,
    columns: Mapping[str, str | None],
    source: str,
    default_site: str = "apsim",
) -> pd.DataFrame:
    """Map an APSIM report (or its CSV export) to the yield table.

    `columns` names the report column for each of `date`, `green_dm_kg_ha`, and optionally
    `harvested_kg_ha`, `lai`, `soil_water` and `site` (None: absent). Dates are APSIM's text dates.
    """
    available = list(report.columns)
    wanted = {key: name for key, name in columns.items() if name is not None}
    for key in ("date", "green_dm_kg_ha"):
        if key not in wanted:
            raise InputError(source, f"no column configured for required field '{key}'")
    for key, name in wanted.items():
        if name not in report.columns:
            if key == "site":
                continue
            raise InputError(
                source,
                f"column {name!r} (for '{key}') not found; the report has {available}",
            )
    dates = pd.to_datetime(report[wanted["date"]], errors="coerce")
    if dates.isna().any():
        row = int(np.argmax(dates.isna().to_numpy()))
        raise InputError(
            source, f"column {wanted['date']!r} row {row}: expected a date, "
            f"got {report[wanted['date']].iloc[row]!r}",
        )
    site_column = wanted.get("site")
    sites = (
        report[site_column].astype(str) if site_column in report.columns
        else pd.Series([default_site] * len(report))
    )
    table = pd.DataFrame(
        {
            "date": dates.dt.normalize().astype("datetime64[s]").to_numpy(),
            "site": pd.Series(sites.to_numpy(), dtype="string"),
        }
    )
    for key in ("green_dm_kg_ha", "harvested_kg_ha", "lai", "soil_water"):
        name = wanted.get(key)
        if name is None:
            table[key] = 0.0 if key == "harvested_kg_ha" else np.nan
            continue
        values = pd.to_numeric(report[name], errors="coerce").to_numpy(dtype=float)
        bad = ~np.isfinite(values) | (values < 0)
        if bad.any():
            row = int(np.argmax(bad))
            raise InputError(
                source, f"column {name!r} row {row}: expected a number >= 0, "
                f"got {report[name].iloc[row]!r}",
            )
        table[key] = values
    table["year"] = table["date"].dt.year.astype("int32")
    table["doy"] = table["date"].dt.day_of_year.astype("int16")
    return check_daily(table[list(YIELD_COLUMNS)], source)


def check_daily(table: pd.DataFrame, source: str) -> pd.DataFrame:
    """Sort by site and date; every site must have one row per day with no gaps."""
    table = table.sort_values(["site", "date"]).reset_index(drop=True)
    for site, frame in table.groupby("site"):
        steps = frame["date"].diff().dt.days.to_numpy()[1:]
        if len(steps) and np.median(steps) > 1:
            raise InputError(
                source, f"site {site!r}: {len(frame)} rows from {frame['date'].iloc[0].date()} "
                f"to {frame['date'].iloc[-1].date()}, a median {np.median(steps):g} days apart: "
                "this looks like a per-harvest or periodic report; the growth stage needs a "
                "daily report (one row per day, reported on [Clock].DoReport)")
        if (steps == 0).any():
            day = frame["date"].iloc[int(np.argmax(steps == 0)) + 1].date()
            raise InputError(source, f"site {site!r}: date {day} appears twice")
        if (steps > 1).any():
            day = frame["date"].iloc[int(np.argmax(steps > 1))].date()
            raise InputError(
                source, f"site {site!r}: days missing after {day}; expected one row per day"
            )
    return table
