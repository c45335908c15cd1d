"""APSIM `.met` weather files to one validated daily table.

The format: optional `!` comment lines and `[section]` lines, `name = value` header lines
(latitude, longitude, tav, amp, ...), one line of column names, an optional line of units in
parentheses, then whitespace-separated daily rows. Year and day may be written as floats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pandas as pd

from pasture.errors import InputError

REQUIRED_COLUMNS = ("year", "day", "radn", "maxt", "mint", "rain")
#: Units of the columns this project understands (APSIM's own units).
UNITS = {
    "radn": "MJ/m2/day",
    "maxt": "degC",
    "mint": "degC",
    "rain": "mm/day",
    "vp": "hPa",
    "wind": "m/s",
    "evap": "mm/day",
    "swe": "kg/m2",
    "code": "",
}
NON_NEGATIVE = ("radn", "rain", "vp", "wind", "evap", "swe")
GapFill = Literal["none", "linear"]


@dataclass(frozen=True)
class SiteClimate:
    """Site-level facts of one weather file; tav/amp recomputed from the data."""

    site: str
    latitude: float
    longitude: float
    tav: float
    amp: float
    header: dict[str, str] = field(default_factory=dict)
    filled_days: int = 0


@dataclass(frozen=True)
class MetData:
    """One parsed `.met` file: the daily table and the site facts."""

    table: pd.DataFrame
    climate: SiteClimate


def _is_number(token: str) -> bool:
    try:
        value = float(token)
    except ValueError:
        return False
    return math.isfinite(value)


def parse_met(
    text: str,
    source: str,
    site: str,
    gap_fill: GapFill = "none",
    max_gap_days: int = 0,
) -> MetData:
    """Parse and validate the text of one `.met` file.

    Raises `InputError` naming `source`, the line and the problem for missing required columns,
    non-numeric cells, a repeated header block, gaps (unless filled), tmin > tmax and negative
    rain or radiation. Gaps of at most `max_gap_days` are filled by linear interpolation when
    `gap_fill == "linear"`; filled days are flagged in the `filled` column.
    """
    header: dict[str, str] = {}
    columns: list[str] | None = None
    rows: list[list[float]] = []
    row_lines: list[int] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("!") or (line.startswith("[") and line.endswith("]")):
            continue
        if "=" in line:
            if columns is not None:
                raise InputError(
                    source, f"repeated header block ({line!r} after the data began)", number
                )
            name, _, value = line.partition("=")
            header[name.strip().lower()] = value.split("!")[0].strip()
            continue
        tokens = line.split()
        if columns is None:
            columns = [token.lower() for token in tokens]
            missing = [name for name in REQUIRED_COLUMNS if name not in columns]
            if missing:
                raise InputError(
                    source,
                    f"missing required columns {missing}; found {columns}, "
                    f"expected at least {list(REQUIRED_COLUMNS)}",
                    number,
                )
            if len(set(columns)) != len(columns):
                raise InputError(source, f"repeated column names in {columns}", number)
            continue
        if line.startswith("("):
            if rows:
                raise InputError(source, "repeated units line after the data began", number)
            continue
        if [token.lower() for token in tokens] == columns:
            raise InputError(source, "repeated header block (column names again)", number)
        if len(tokens) != len(columns):
            raise InputError(
                source, f"expected {len(columns)} values ({' '.join(columns)}), got {len(tokens)}",
                number,
            )
        for name, token in zip(columns, tokens):
            if not _is_number(token):
                raise InputError(
                    source, f"column '{name}': expected a finite number, got {token!r}", number
                )
        rows.append([float(token) for token in tokens])
        row_lines.append(number)
    if columns is None:
        raise InputError(source, f"no column line found; expected {list(REQUIRED_COLUMNS)}")
    if not rows:
        raise InputError(source, "no data rows")

    values = np.asarray(rows)
    lines = np.asarray(row_lines)
    frame = pd.DataFrame(values, columns=columns)
    _check_rows(frame, lines, source)
    frame["date"] = _dates(frame, lines, source)
    frame = _check_sequence(frame, lines, source, gap_fill, max_gap_days)
    table = _tidy(frame, site)
    climate = SiteClimate(
        site=site,
        latitude=_header_float(header, "latitude", source),
        longitude=_header_float(header, "longitude", source, default=float("nan")),
        tav=tav_from_daily(table),
        amp=amp_from_daily(table),
        header=header,
        filled_days=int(table["filled"].sum()),
    )
    return MetData(table=table, climate=climate)


def _header_float(
    header: dict[str, str], name: str, source: str, default: float | None = None
) -> float:
    if name not in header:
        if default is not None:
            return default
        raise InputError(source, f"header '{name} = <number>' is missing")
    value = header[name].split("(")[0].strip()  # APSIM allows a unit after the value
    if not _is_number(value):
        raise InputError(source, f"header '{name}': expected a number, got {value!r}")
    return float(value)


def _check_rows(frame: pd.DataFrame, lines: np.ndarray, source: str) -> None:
    for name in ("year", "day"):
        fractional = frame[name] != np.round(frame[name])
        if fractional.any():
            at = int(np.argmax(fractional.to_numpy()))
            raise InputError(
                source, f"column '{name}': expected a whole number, got {frame[name].iloc[at]}",
                int(lines[at]),
            )
    for name in NON_NEGATIVE:
        if name in frame:
            negative = (frame[name] < 0).to_numpy()
            if negative.any():
                at = int(np.argmax(negative))
                raise InputError(
                    source, f"column '{name}': negative value {frame[name].iloc[at]}",
                    int(lines[at]),
                )
    inverted = (frame["mint"] > frame["maxt"]).to_numpy()
    if inverted.any():
        at = int(np.argmax(inverted))
        raise InputError(
            source,
            f"mint {frame['mint'].iloc[at]} > maxt {frame['maxt'].iloc[at]}",
            int(lines[at]),
        )


def _dates(frame: pd.DataFrame, lines: np.ndarray, source: str) -> pd.Series:
    years = frame["year"].astype(int).to_numpy()
    days = frame["day"].astype(int).to_numpy()
    leap = (years % 4 == 0) & ((years % 100 != 0) | (years % 400 == 0))
    bad = (days < 1) | (days > np.where(leap, 366, 365))
    if bad.any():
        at = int(np.argmax(bad))
        raise InputError(
            source, f"column 'day': {days[at]} is not a day of year {years[at]}", int(lines[at])
        )
    starts = pd.to_datetime({"year": years, "month": 1, "day": 1})
    return starts + pd.to_timedelta(days - 1, unit="D")


def _check_sequence(
    frame: pd.DataFrame, lines: np.ndarray, source: str, gap_fill: GapFill, max_gap_days: int
) -> pd.DataFrame:
    steps = frame["date"].diff().dt.days.to_numpy()[1:]
    not_forward = np.flatnonzero(steps < 1)
    if not_forward.size:
        at = int(not_forward[0]) + 1
        raise InputError(
            source,
            f"date {frame['date'].iloc[at].date()} repeats or goes back in time",
            int(lines[at]),
        )
    gaps = np.flatnonzero(steps > 1)
    frame = frame.assign(filled=False)
    if not gaps.size:
        return frame
    longest = int(steps[gaps].max()) - 1
    first = int(gaps[0]) + 1
    if gap_fill == "none" or longest > max_gap_days:
        allowed = "no gaps (gap_fill: none)" if gap_fill == "none" else (
            f"gaps of at most {max_gap_days} days (gap_fill: linear)"
        )
        raise InputError(
            source,
            f"{int(steps[gaps].sum() - gaps.size)} missing days in {gaps.size} gaps (the first "
            f"before {frame['date'].iloc[first].date()}, the longest {longest} days); "
            f"expected {allowed}",
            int(lines[first]),
        )
    full = pd.date_range(frame["date"].iloc[0], frame["date"].iloc[-1], freq="D")
    numeric = [name for name in frame.columns if name not in ("date", "filled", "year", "day")]
    filled = frame.set_index("date").reindex(full)
    filled["filled"] = filled["filled"].isna()
    filled[numeric] = filled[numeric].interpolate(method="linear")
    filled = filled.rename_axis("date").reset_index()
    filled["year"] = filled["date"].dt.year.astype(float)
    filled["day"] = filled["date"].dt.day_of_year.astype(float)
    return filled


def _tidy(frame: pd.DataFrame, site: str) -> pd.DataFrame:
    measured = [name for name in frame.columns if name not in ("year", "day", "date", "filled")]
    table = pd.DataFrame(
        {
            "site": pd.Series([site] * len(frame), dtype="string"),
            "date": frame["date"].astype("datetime64[s]").to_numpy(),
            "year": frame["year"].astype("int32").to_numpy(),
            "doy": frame["day"].astype("int16").to_numpy(),
        }
    )
    for name in measured:
        table[name] = frame[name].astype("float64").to_numpy()
    table["filled"] = frame["filled"].astype(bool).to_numpy()
    return table


def _monthly_means(table: pd.DataFrame) -> pd.DataFrame:
    mean_temperature = (table["maxt"] + table["mint"]) / 2.0
    months = pd.DataFrame(
        {"year": table["date"].dt.year, "month": table["date"].dt.month, "t": mean_temperature}
    )
    counts = months.groupby("year")["month"].nunique()
    complete_years = counts[counts == 12].index
    months = months[months["year"].isin(complete_years)]
    return months.groupby(["year", "month"])["t"].mean().unstack("month")


def tav_from_daily(table: pd.DataFrame) -> float:
    """APSIM `tav`: the mean of the 12 long-term monthly mean temperatures (degC)."""
    monthly = _monthly_means(table)
    if monthly.empty:
        return float(((table["maxt"] + table["mint"]) / 2.0).mean())
    return float(monthly.mean(axis=0).mean())


def amp_from_daily(table: pd.DataFrame) -> float:
    """APSIM `amp`: mean over complete years of (warmest - coldest monthly mean temperature)."""
    monthly = _monthly_means(table)
    if monthly.empty:
        return float("nan")
    return float((monthly.max(axis=1) - monthly.min(axis=1)).mean())


def combine_sites(parsed: list[MetData]) -> pd.DataFrame:
    """One table for all sites; columns missing at some sites are left missing (NaN) there."""
    if not parsed:
        raise InputError("weather", "no .met files given")
    names = [item.climate.site for item in parsed]
    if len(set(names)) != len(names):
        raise InputError("weather", f"site names repeat: {names}")
    return pd.concat([item.table for item in parsed], ignore_index=True)
