"""APSIM `.met` weather files to one validated daily table, read the way APSIM reads them.

The format (APSIM's `ApsimTextFile`): `!` comment lines and `[section]` lines anywhere,
`name = value` constants (latitude, longitude, tav, amp, ...; a unit in parentheses and a
`! comment` may follow the value) before the data, the column-name line *just before* the units
line (free text may come earlier), a units line in parentheses, then whitespace-separated daily
rows. Year and day may be floats; a `date` column may replace them. Text columns APSIM ignores
(site, code, ...) are ignored here too; units of the columns used are checked.

Day-level defects (mint > maxt, a negative radiation or rain, a repeated date) are refused by
default; a `Repair` policy lets a run proceed and lists every repaired day.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

from pasture.errors import InputError
from pasture.registry import WEATHER_REPAIRS

WEATHER_COLUMNS = ("radn", "maxt", "mint", "rain")
"""Required besides the day (year and day, or date)."""
#: Canonical unit of every column used, then the spellings accepted for it (compared
#: lower-case with spaces, `^` and `.` removed).
UNITS: dict[str, tuple[str, frozenset[str]]] = {
    "radn": ("MJ/m2/day", frozenset({"mj/m2/day", "mj/m2/d", "mj/m2", "mjm-2", "mjm-2d-1",
                                     "mjm-2day-1", "mj/m2/dy", "mj/(m2day)", "mj/(m2d)"})),
    "maxt": ("degC", frozenset({"oc", "degc", "c", "celsius", "degreesc", "degreec", "°c"})),
    "mint": ("degC", frozenset({"oc", "degc", "c", "celsius", "degreesc", "degreec", "°c"})),
    "rain": ("mm/day", frozenset({"mm", "mm/day", "mm/d", "mmd-1", "mmday-1"})),
    "evap": ("mm/day", frozenset({"mm", "mm/day", "mm/d", "mmd-1", "mmday-1"})),
    "vp": ("hPa", frozenset({"hpa", "mb", "mbar", "millibar", "millibars"})),
    "wind": ("m/s", frozenset({"m/s", "ms-1", "m/sec", "mps"})),
    "swe": ("kg/m2", frozenset({"kg/m2", "kgm-2", "mm"})),
}
NON_NEGATIVE = ("radn", "rain", "evap", "vp", "wind", "swe")
DAY_COLUMNS = ("year", "day", "date")
GapFill = Literal["none", "linear"]
Repair = Literal[WEATHER_REPAIRS]
"""What to do with day-level defects: `refuse` names them and stops; `fill` interpolates each
defective value (both temperatures of an inverted day) from the neighbouring days and drops
repeated dates (the first row of a date is kept); `swap` swaps inverted temperatures (the usual
transposed columns) and fills the rest."""


def saturated_vapour_pressure_hpa(temperature_c: np.ndarray) -> np.ndarray:
    """FAO-56 eq. 11 (Tetens), in hPa. At the daily minimum temperature it is FAO-56's estimate
    of the actual vapour pressure when humidity is not measured (dew point ~ Tmin, eq. 48), and
    what APSIM's weather model assumes when `vp` is absent."""
    t = np.asarray(temperature_c, np.float64)
    return 6.108 * np.exp(17.27 * t / (t + 237.3))


@dataclass(frozen=True)
class Repaired:
    """One run of consecutive rows with the same defect: where it was, what was wrong and what
    was done. A run, not a day: a file with transposed columns has thousands of days."""

    first: str                          # ISO dates of the run's first and last row
    last: str
    days: int
    line: int                           # the first row's line
    problem: str
    action: str


@dataclass(frozen=True)
class SiteClimate:
    """Site-level facts of one weather file; tav/amp recomputed from the data (NaN when the file
    has no complete year)."""

    site: str
    latitude: float
    longitude: float
    tav: float
    amp: float
    header: dict[str, str]
    filled_days: int
    estimated: tuple[str, ...]          # columns absent from the file and estimated (vp)
    ignored_columns: tuple[str, ...]    # columns APSIM would not use either (text, codes)
    repaired: tuple[Repaired, ...]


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


def _normal_unit(unit: str) -> str:
    return re.sub(r"[\s^.]", "", unit.lower()).replace("²", "2")


@dataclass(frozen=True)
class _Layout:
    header: dict[str, str]
    columns: list[str]
    units: list[str] | None
    column_line: int                    # 1-based line numbers
    units_line: int | None
    first_data: int                     # index into the lines of the first data row


def _significant(line: str) -> bool:
    return bool(line) and not line.startswith("!") and not (
        line.startswith("[") and line.endswith("]"))


def _layout(lines: list[str], source: str) -> _Layout:
    """Constants, column names and units: the column line is the significant line just before
    the units line (or, with no units line, just before the first data row); free text before
    it is skipped, as APSIM does."""
    header: dict[str, str] = {}
    candidate: tuple[int, list[str]] | None = None
    for index, raw in enumerate(lines):
        line = raw.strip()
        if not _significant(line):
            continue
        if line.startswith("("):
            if candidate is None:
                raise InputError(source, "a units line with no column-name line before it",
                                 index + 1)
            units = re.findall(r"\(([^)]*)\)", line)
            if len(units) != len(candidate[1]):
                raise InputError(source, f"{len(units)} units for {len(candidate[1])} columns "
                                 f"({' '.join(candidate[1])})", index + 1)
            return _Layout(header, [c.lower() for c in candidate[1]], units, candidate[0] + 1,
                           index + 1, index + 1)
        tokens = line.split()
        if candidate is not None and len(tokens) == len(candidate[1]) and _is_number(tokens[0]):
            break
        if "=" in line:
            name, _, value = line.partition("=")
            header[name.strip().lower()] = value.split("!")[0].strip()
            continue
        candidate = (index, tokens)
    if candidate is None:
        raise InputError(source, "no column line found; expected at least year day (or date) "
                         f"{' '.join(WEATHER_COLUMNS)}")
    return _Layout(header, [c.lower() for c in candidate[1]], None, candidate[0] + 1, None,
                   candidate[0] + 1)


def _check_columns(layout: _Layout, source: str) -> None:
    columns = layout.columns
    if len(set(columns)) != len(columns):
        raise InputError(source, f"repeated column names in {columns}", layout.column_line)
    has_day = {"year", "day"} <= set(columns) or "date" in columns
    missing = [name for name in WEATHER_COLUMNS if name not in columns]
    if missing or not has_day:
        raise InputError(
            source, f"missing required columns {missing + ([] if has_day else ['year, day'])}; "
            f"found {columns}, expected year day (or date) and {list(WEATHER_COLUMNS)}",
            layout.column_line)
    for name, unit in zip(columns, layout.units or [], strict=False):
        if name in UNITS and unit.strip() and _normal_unit(unit) not in UNITS[name][1]:
            raise InputError(source, f"column '{name}': unit ({unit}) is not {UNITS[name][0]} "
                             "or one of its spellings; convert the column", layout.units_line)


def parse_met(text: str, source: str, site: str, *, gap_fill: GapFill, max_gap_days: int,
              repair: Repair, years: tuple[int | None, int | None] = (None, None)) -> MetData:
    """Parse and validate the text of one `.met` file.

    Raises `InputError` naming `source`, the line and the problem for missing required columns,
    unknown units, non-numeric cells in a used column, a repeated header block, gaps (unless
    filled), and day-level defects unless `repair` allows them. Gaps of at most `max_gap_days`
    are filled by linear interpolation when `gap_fill == "linear"` (column `filled`); repaired
    days are flagged in `repaired` and listed in the climate. An absent `vp` is estimated from
    the daily minimum temperature (`saturated_vapour_pressure_hpa`). `years` (first, last,
    either open) limits the file before its values are checked: rows of other years (by their
    `year` cell, or their date) are skipped, so defects there refuse nothing.
    """
    lines = text.splitlines()
    layout = _layout(lines, source)
    columns = layout.columns
    _check_columns(layout, source)
    used = [n for n in columns if n in UNITS or n in ("year", "day")]
    by_date = "date" in columns and not {"year", "day"} <= set(columns)
    used = [n for n in used if not (by_date and n in ("year", "day"))]
    positions = [columns.index(n) for n in used]
    date_position = columns.index("date") if by_date else None
    year_position = None if by_date else columns.index("year")
    rows: list[list[float]] = []
    dates_text: list[str] = []
    row_lines: list[int] = []
    for number, raw in enumerate(lines[layout.first_data:], start=layout.first_data + 1):
        line = raw.strip()
        if not _significant(line):
            continue
        if "=" in line:
            raise InputError(source, f"repeated header block ({line!r} after the data began)",
                             number)
        tokens = line.split()
        if line.startswith("("):
            raise InputError(source, "repeated units line after the data began", number)
        if [token.lower() for token in tokens] == columns:
            raise InputError(source, "repeated header block (column names again)", number)
        if len(tokens) != len(columns):
            raise InputError(source, f"expected {len(columns)} values ({' '.join(columns)}), "
                             f"got {len(tokens)}", number)
        if year_position is not None and not _in_years(tokens[year_position], years):
            continue
        for name, at in zip(used, positions, strict=True):
            if not _is_number(tokens[at]):
                raise InputError(source, f"column '{name}': expected a finite number, got "
                                 f"{tokens[at]!r}", number)
        rows.append([float(tokens[at]) for at in positions])
        if date_position is not None:
            dates_text.append(tokens[date_position])
        row_lines.append(number)
    if not rows:
        raise InputError(source, "no data rows" if years == (None, None) else
                         f"no data rows in the years {_span(years)} (weather.first_year, "
                         "last_year)")

    frame = pd.DataFrame(np.asarray(rows), columns=used)
    lines_array = np.asarray(row_lines)
    frame["date"] = (_dates(frame, lines_array, source) if date_position is None
                     else _parse_date_column(dates_text, lines_array, source))
    frame["line"] = lines_array
    if by_date:
        first, last = years
        kept = frame["date"].dt.year.between(-math.inf if first is None else first,
                                             math.inf if last is None else last).to_numpy()
        if not kept.any():
            raise InputError(source, f"no data rows in the years {_span(years)} "
                             "(weather.first_year, last_year)")
        frame = frame[kept].reset_index(drop=True)
    estimated = ()
    if "vp" not in frame:
        frame["vp"] = saturated_vapour_pressure_hpa(frame["mint"].to_numpy())
        estimated = ("vp",)
    table, repaired = checked_days(frame, source, site, gap_fill=gap_fill,
                                   max_gap_days=max_gap_days, repair=repair)
    climate = SiteClimate(
        site=site,
        latitude=_header_float(layout.header, "latitude", source),
        longitude=_header_float(layout.header, "longitude", source, default=float("nan")),
        tav=tav_from_daily(table),
        amp=amp_from_daily(table),
        header=layout.header,
        filled_days=int(table["filled"].sum()),
        estimated=estimated,
        ignored_columns=tuple(n for n in columns if n not in used and n not in DAY_COLUMNS),
        repaired=tuple(repaired),
    )
    return MetData(table=table, climate=climate)


def _in_years(token: str, years: tuple[int | None, int | None]) -> bool:
    """Whether a row's year cell lies within the limits; a cell that is not a number is kept,
    so that the row is refused by the value checks."""
    first, last = years
    if first is None and last is None or not _is_number(token):
        return True
    year = float(token)
    return (first is None or year >= first) and (last is None or year <= last)


def _span(years: tuple[int | None, int | None]) -> str:
    first, last = years
    return f"{first if first is not None else '...'}-{last if last is not None else '...'}"


def _header_float(header: dict[str, str], name: str, source: str,
                  default: float | None = None) -> float:
    if name not in header:
        if default is not None:
            return default
        raise InputError(source, f"header '{name} = <number>' is missing")
    value = header[name].split("(")[0].strip()  # APSIM allows a unit after the value
    if not _is_number(value):
        raise InputError(source, f"header '{name}': expected a number, got {value!r}")
    return float(value)


def _dates(frame: pd.DataFrame, lines: np.ndarray, source: str) -> pd.Series:
    for name in ("year", "day"):
        fractional = (frame[name] != np.round(frame[name])).to_numpy()
        if fractional.any():
            at = int(np.argmax(fractional))
            raise InputError(source, f"column '{name}': expected a whole number, got "
                             f"{frame[name].iloc[at]}", int(lines[at]))
    years = frame["year"].astype(int).to_numpy()
    days = frame["day"].astype(int).to_numpy()
    leap = (years % 4 == 0) & ((years % 100 != 0) | (years % 400 == 0))
    bad = (days < 1) | (days > np.where(leap, 366, 365))
    if bad.any():
        at = int(np.argmax(bad))
        raise InputError(source, f"column 'day': {days[at]} is not a day of year {years[at]}",
                         int(lines[at]))
    starts = pd.to_datetime({"year": years, "month": 1, "day": 1})
    return starts + pd.to_timedelta(days - 1, unit="D")


DATE_FORMATS = ("%Y-%m-%d", "%d/%m/%Y", "%Y/%m/%d")
"""Formats tried for a `date` column, in order; a slashed date with the year last is read
day first (d/m/yyyy, APSIM's and SILO's convention)."""


def _parse_date_column(texts: list[str], lines: np.ndarray, source: str) -> pd.Series:
    values = pd.Series(texts)
    tried = [pd.to_datetime(values, format=form, errors="coerce") for form in DATE_FORMATS]
    dates = max(tried, key=lambda parsed: int(parsed.notna().sum()))
    if dates.notna().all():
        return dates
    at = int(np.argmax(dates.isna().to_numpy()))
    raise InputError(source, f"column 'date': {texts[at]!r} is not a date in any of "
                     f"{', '.join(DATE_FORMATS)}", int(lines[at]))


SWAPPED_SHARE = 0.5
"""More than this share of days with mint > maxt: the two columns are transposed, not noisy."""


def _defects(frame: pd.DataFrame, repair: Repair) -> list[tuple[str, str, np.ndarray]]:
    """Each kind of day-level defect: (problem, action, boolean mask over the rows)."""
    kinds = [("mint > maxt", "swapped" if repair == "swap" else "interpolated",
              (frame["mint"] > frame["maxt"]).to_numpy())]
    kinds += [(f"{name} < 0", "interpolated", (frame[name] < 0).to_numpy())
              for name in NON_NEGATIVE if name in frame]
    kinds.append(("date repeats", "dropped (the first row of the date is kept)",
                  (frame["date"].diff().dt.days == 0).to_numpy()))
    return [(problem, action, mask) for problem, action, mask in kinds if mask.any()]


def _runs(frame: pd.DataFrame, problem: str, action: str, mask: np.ndarray) -> list[Repaired]:
    rows = np.flatnonzero(mask)
    breaks = np.flatnonzero(np.diff(rows) != 1) + 1
    dates, lines = frame["date"].dt.date, frame["line"]
    return [Repaired(str(dates.iloc[run[0]]), str(dates.iloc[run[-1]]), int(run.size),
                     int(lines.iloc[run[0]]), problem, action)
            for run in np.split(rows, breaks)]


def _describe(frame: pd.DataFrame, row: int, problem: str) -> str:
    """One defective day as a refusal lists it, with its values."""
    name = problem.split()[0]
    if name == "mint":
        detail = f"mint {frame['mint'].iloc[row]} > maxt {frame['maxt'].iloc[row]}"
    elif name == "date":
        detail = f"date {frame['date'].iloc[row].date()} repeats"
    else:
        detail = f"{name} {frame[name].iloc[row]} is negative"
    return f"line {int(frame['line'].iloc[row])} ({frame['date'].iloc[row].date()}): {detail}"


def checked_days(frame: pd.DataFrame, source: str, site: str, *, gap_fill: GapFill,
                 max_gap_days: int, repair: Repair, setting: str = "weather.repair",
                 ) -> tuple[pd.DataFrame, list[Repaired]]:
    """The day-level checks and repairs of any reader's daily weather (columns `date`, `line`,
    the file's line of each row, and `UNITS` names), then the daily sequence: the weather
    table of one site and its repaired runs. `setting` is what a refusal tells the user to set
    (each reader has its own params section)."""
    frame, repaired = _repair_days(frame, source, repair, setting)
    frame = _check_sequence(frame, source, gap_fill, max_gap_days)
    return _tidy(frame, site), repaired


def _repair_days(frame: pd.DataFrame, source: str, repair: Repair,
                 setting: str) -> tuple[pd.DataFrame, list[Repaired]]:
    """Find day-level defects; refuse them, or repair them as `repair` says (vectorised: a
    whole file of transposed temperatures is one swap)."""
    kinds = _defects(frame, repair)
    if not kinds:
        return frame.assign(repaired=False), []
    inverted = next((mask for problem, _, mask in kinds if problem == "mint > maxt"), None)
    if inverted is not None and inverted.mean() > SWAPPED_SHARE and repair != "swap":
        raise InputError(source, f"maxt is below mint on {int(inverted.sum())} of {len(frame)} "
                         f"days: the maxt and mint columns look swapped; set {setting}: swap "
                         "to swap them (the swapped days are listed in the outputs)",
                         int(frame["line"].iloc[int(np.argmax(inverted))]))
    if repair == "refuse":
        rows = sorted((int(row), problem) for problem, _, mask in kinds
                      for row in np.flatnonzero(mask))
        listed = "; ".join(_describe(frame, row, problem) for row, problem in rows[:5])
        more = f" and {len(rows) - 5} more" if len(rows) > 5 else ""
        raise InputError(source, f"{len(rows)} day-level defects: {listed}{more}; set "
                         f"{setting} (fill or swap) to repair them, each listed in the "
                         "outputs", int(frame["line"].iloc[rows[0][0]]))
    frame = frame.copy()
    repaired = np.zeros(len(frame), dtype=bool)
    drop = np.zeros(len(frame), dtype=bool)
    for problem, action, mask in kinds:
        repaired |= mask
        name = problem.split()[0]
        if name == "date":
            drop |= mask
        elif action == "swapped":
            low, high = frame["maxt"].to_numpy().copy(), frame["mint"].to_numpy().copy()
            frame.loc[mask, "mint"], frame.loc[mask, "maxt"] = low[mask], high[mask]
        elif name == "mint":
            frame.loc[mask, ["mint", "maxt"]] = np.nan
        else:
            frame.loc[mask, name] = np.nan
    records = sorted((run for problem, action, mask in kinds
                      for run in _runs(frame, problem, action, mask)),
                     key=lambda run: (run.line, run.problem))
    frame = frame.assign(repaired=repaired)[~drop].reset_index(drop=True)
    measured = [n for n in frame.columns if n in UNITS]
    empty = [name for name in measured if frame[name].isna().all()]
    if empty:
        raise InputError(source, f"column '{empty[0]}': every day is defective, so "
                         f"{setting}: fill has nothing to interpolate from; correct the file")
    indexed = frame.set_index("date")
    frame[measured] = (indexed[measured].interpolate(method="time", limit_direction="both")
                       .to_numpy())
    return frame, records


def _check_sequence(frame: pd.DataFrame, source: str, gap_fill: GapFill,
                    max_gap_days: int) -> pd.DataFrame:
    lines = frame["line"].to_numpy()
    steps = frame["date"].diff().dt.days.to_numpy()[1:]
    not_forward = np.flatnonzero(steps < 1)
    if not_forward.size:
        at = int(not_forward[0]) + 1
        raise InputError(source, f"date {frame['date'].iloc[at].date()} repeats or goes back "
                         "in time", int(lines[at]))
    gaps = np.flatnonzero(steps > 1)
    frame = frame.assign(filled=False)
    if not gaps.size:
        return frame
    longest = int(steps[gaps].max()) - 1
    first = int(gaps[0]) + 1
    if gap_fill == "none" or longest > max_gap_days:
        allowed = "no gaps (gap_fill: none)" if gap_fill == "none" else (
            f"gaps of at most {max_gap_days} days (gap_fill: linear)")
        raise InputError(
            source,
            f"{int(steps[gaps].sum() - gaps.size)} missing days in {gaps.size} gaps (the first "
            f"before {frame['date'].iloc[first].date()}, the longest {longest} days); "
            f"expected {allowed}", int(lines[first]))
    full = pd.date_range(frame["date"].iloc[0], frame["date"].iloc[-1], freq="D")
    measured = [name for name in frame.columns if name in UNITS]
    filled = frame.set_index("date").reindex(full)
    filled["filled"] = filled["filled"].isna()
    filled["repaired"] = filled["repaired"].fillna(False).astype(bool)
    filled[measured] = filled[measured].interpolate(method="linear")
    return filled.rename_axis("date").reset_index()


def _tidy(frame: pd.DataFrame, site: str) -> pd.DataFrame:
    dates = frame["date"]
    table = pd.DataFrame({
        "site": pd.Series([site] * len(frame), dtype="string"),
        "date": dates.astype("datetime64[s]").to_numpy(),
        "year": dates.dt.year.astype("int32").to_numpy(),
        "doy": dates.dt.day_of_year.astype("int16").to_numpy(),
    })
    for name in UNITS:
        if name in frame:
            table[name] = frame[name].astype("float64").to_numpy()
    table["filled"] = frame["filled"].astype(bool).to_numpy()
    table["repaired"] = frame["repaired"].astype(bool).to_numpy()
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
    """APSIM `amp`: mean over complete years of (warmest - coldest monthly mean temperature);
    NaN without a complete year."""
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
