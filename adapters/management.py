"""A farm's management table (CSV) into `pasture.history.lingra.ManagementTable`.

One row an event, in date order or not:

    date,event,residual_kg_ha,residual_height_mm,nitrogen_kg_ha,production_level
    2019-05-10,mow,1500,,,
    2019-06-02,graze,,60,,
    2019-06-03,fertilise,,,40,nitrogen_limited

- `date` (YYYY-MM-DD) and `event` (`mow`, `graze` or `fertilise`) on every row;
- a `mow` or `graze` leaves either `residual_kg_ha` (green dry matter) or `residual_height_mm`
  (converted with the pipeline's height relation, so the history's heights after it are the
  farm's);
- a `fertilise` gives `nitrogen_kg_ha` (honoured by the nitrogen-limited model only);
- `production_level` (optional, any row of a year) sets that year's level; one level a year.

Only `date` and `event` are required columns; any other column is refused, and every bad cell
is an `InputError` naming the file, its line and what was expected.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Callable
from pathlib import Path
from typing import get_args

import numpy as np
import pandas as pd

from pasture.errors import InputError
from pasture.history.management import DEFOLIATIONS, ManagementTable
from pasture.history.lingra_parameters import ProductionLevel

FERTILISE = "fertilise"
EVENTS = (*DEFOLIATIONS, FERTILISE)
REQUIRED = ("date", "event")
OPTIONAL = ("residual_kg_ha", "residual_height_mm", "nitrogen_kg_ha", "production_level")
LEVELS = get_args(ProductionLevel)


def read_management(path: Path, mass_for_height: Callable[[float], float]) -> ManagementTable:
    """The table at `path`; `mass_for_height` turns a residual height (mm) into kg/ha."""
    source = str(path)
    if not path.is_file():
        raise InputError(source, "management table not found (growth.management)")
    try:
        frame = pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
    except (pd.errors.ParserError, UnicodeDecodeError, pd.errors.EmptyDataError) as exc:
        raise InputError(source, f"not a readable CSV table ({str(exc).splitlines()[0]})") from None
    columns = [column.strip() for column in frame.columns]
    frame.columns = columns
    missing = [name for name in REQUIRED if name not in columns]
    unknown = [name for name in columns if name not in (*REQUIRED, *OPTIONAL)]
    if missing or unknown:
        raise InputError(source, f"columns {missing or unknown} "
                         f"{'missing' if missing else 'not known'}: expected "
                         f"{list(REQUIRED)} and any of {list(OPTIONAL)}", line=1)
    if frame.empty:
        raise InputError(source, "no events: a table gives at least one row")
    defoliations, nitrogen, levels, seen = [], [], {}, set()
    for index, row in enumerate(frame.to_dict("records")):
        line = index + 2
        cells = {name: str(row.get(name, "")).strip() for name in (*REQUIRED, *OPTIONAL)}
        day = _day(cells["date"], source, line)
        event = cells["event"]
        if event not in EVENTS:
            raise InputError(source, f"event {event!r}: expected one of {list(EVENTS)}", line)
        if (day, event) in seen:
            raise InputError(source, f"{event} on {day} is given twice", line)
        seen.add((day, event))
        if event == FERTILISE:
            _refuse_filled(cells, ("residual_kg_ha", "residual_height_mm"), event, source, line)
            nitrogen.append((day, _positive(cells, "nitrogen_kg_ha", source, line)))
        else:
            _refuse_filled(cells, ("nitrogen_kg_ha",), event, source, line)
            defoliations.append((day, event, _residual(cells, mass_for_height, source, line)))
        if cells["production_level"]:
            level = cells["production_level"]
            if level not in LEVELS:
                raise InputError(source, f"production_level {level!r}: expected one of "
                                 f"{list(LEVELS)}", line)
            if levels.setdefault(day.year, level) != level:
                raise InputError(source, f"production_level {level!r} in {day.year}, where an "
                                 f"earlier row gives {levels[day.year]!r}: one level a year",
                                 line)
    return ManagementTable(defoliations=tuple(sorted(defoliations)),
                           nitrogen=tuple(sorted(nitrogen)), production_levels=levels)


def _day(text: str, source: str, line: int) -> dt.date:
    try:
        return dt.date.fromisoformat(text)
    except ValueError:
        raise InputError(source, f"date {text!r}: expected YYYY-MM-DD", line) from None


def _number(cells: dict[str, str], name: str, source: str, line: int) -> float:
    try:
        value = float(cells[name])
    except ValueError:
        raise InputError(source, f"{name} {cells[name]!r}: expected a number", line) from None
    if not np.isfinite(value) or value <= 0:
        raise InputError(source, f"{name} {cells[name]!r}: expected a positive number", line)
    return value


def _positive(cells: dict[str, str], name: str, source: str, line: int) -> float:
    if not cells[name]:
        raise InputError(source, f"{name} is empty: a {FERTILISE} gives the kg N/ha", line)
    return _number(cells, name, source, line)


def _residual(cells: dict[str, str], mass_for_height: Callable[[float], float], source: str,
              line: int) -> float:
    given = [name for name in ("residual_kg_ha", "residual_height_mm") if cells[name]]
    if len(given) != 1:
        raise InputError(source, f"{cells['event']} gives {given or 'no residual'}: expected "
                         "one of residual_kg_ha or residual_height_mm", line)
    value = _number(cells, given[0], source, line)
    if given[0] == "residual_kg_ha":
        return value
    try:
        return float(mass_for_height(value))
    except ValueError as exc:
        raise InputError(source, f"residual_height_mm: {exc}", line) from None


def _refuse_filled(cells: dict[str, str], names: tuple[str, ...], event: str, source: str,
                   line: int) -> None:
    filled = [name for name in names if cells[name]]
    if filled:
        raise InputError(source, f"a {event} gives no {filled[0]} (it has {cells[filled[0]]!r})",
                         line)
