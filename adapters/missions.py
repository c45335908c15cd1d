"""Robot teams in and deployment plans out: a team CSV (`noise_mm`, `cost` per robot, and
optionally `picks_per_day` and its airframe: `speed_m_s`, `hover_s`, `battery_s`); a plan
as CSV, as RFC 7946 GeoJSON in WGS 84 when the field's CRS is known (`plan.geojson`, which GIS
tools and web maps place correctly) or else as `plan.local.json` (field metres from the plot
corner: not GeoJSON, so nothing puts it on a map by mistake), and the forecast it was planned on
as GeoTIFFs (`forecast_mean.tif`, `forecast_std.tif`, one band per horizon day)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from adapters.georeference import Georeference, to_wgs84, write_geotiff
from adapters.tables import staged_outputs, write_json
from pasture.errors import InputError
from pasture.grid import FieldGrid
from pasture.planning.problem import Plan, PlanningError, Robots
from pasture.planning.routing import Airframe

GEOJSON_DECIMALS = 8    # about 1 mm of longitude or latitude


def read_team(path: Path) -> Robots:
    """A team CSV: one robot per row, columns `noise_mm` and `cost` (numbers) and optionally
    `picks_per_day`, the picks the robot measures on one day's tour (default 1)."""
    try:
        table = pd.read_csv(path)
    except FileNotFoundError:
        raise InputError(str(path), "no such team file") from None
    except IsADirectoryError:
        raise InputError(str(path), "is a folder; expected a team CSV") from None
    except pd.errors.EmptyDataError:
        raise InputError(str(path), "is empty; expected a CSV with a header noise_mm,cost "
                         "and one robot per row") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        problem = str(exc).strip().splitlines()[0]
        raise InputError(str(path), f"not a readable CSV ({problem}); expected columns "
                         "noise_mm, cost") from None
    if table.empty:
        raise InputError(str(path), "has a header but no robots; expected one robot per row")
    missing = {"noise_mm", "cost"} - set(table.columns)
    if missing:
        raise InputError(str(path), f"missing columns {sorted(missing)}; expected noise_mm, cost")
    for column in ("noise_mm", "cost"):
        values = pd.to_numeric(table[column], errors="coerce")
        if values.isna().any():
            row = int(values.isna().to_numpy().argmax())
            raise InputError(str(path), f"column {column}: {table[column].iloc[row]!r} is not "
                             "a number", line=row + 2)
    capacity = None
    if "picks_per_day" in table.columns:
        counts = pd.to_numeric(table["picks_per_day"], errors="coerce")
        whole = counts.notna() & (counts == counts.round()) & (counts >= 1)
        if not whole.all():
            row = int((~whole).to_numpy().argmax())
            value = str(table["picks_per_day"].iloc[row])
            raise InputError(str(path), f"column picks_per_day: {value!r} is not a whole number "
                             ">= 1", line=row + 2)
        capacity = counts.to_numpy(np.int64)
    try:
        return Robots(table["noise_mm"].to_numpy(float), table["cost"].to_numpy(float), capacity)
    except (PlanningError, ValueError) as exc:
        raise InputError(str(path), str(exc)) from None


#: Optional team CSV columns that override the `flight` section's airframe per robot.
AIRFRAME_COLUMNS = ("speed_m_s", "hover_s", "battery_s")


def read_airframes(path: Path, default: Airframe) -> list[Airframe]:
    """Each team robot's airframe: `default` with the robot's own `speed_m_s`, `hover_s` or
    `battery_s` where the team CSV has those columns (a heterogeneous fleet). `read_team`
    has checked the file."""
    table = pd.read_csv(path)
    columns = [column for column in AIRFRAME_COLUMNS if column in table.columns]
    values = {column: pd.to_numeric(table[column], errors="coerce") for column in columns}
    for column, numbers in values.items():
        if numbers.isna().any():
            row = int(numbers.isna().to_numpy().argmax())
            raise InputError(str(path), f"column {column}: {table[column].iloc[row]!r} is not "
                             "a number", line=row + 2)
    try:
        return [replace(default, **{column: float(values[column].iloc[robot])
                                    for column in columns}) for robot in range(len(table))]
    except ValueError as exc:
        raise InputError(str(path), str(exc)) from None


PLAN_COLUMNS = ("date", "horizon_day", "robot", "x_m", "y_m", "row", "col", "predicted_mm",
                "predicted_std_mm", "robot_noise_mm", "robot_cost")


def plan_table(plan: Plan, mean_mm: np.ndarray, std_mm: np.ndarray, dates: list[str],
               robots: Robots, cell_m: float) -> pd.DataFrame:
    """One row per pick: its date (of `dates`, the horizon's days), robot, cell centre in
    field metres, the forecast it was planned on and its robot's noise and cost."""
    day = np.asarray(plan.day, np.int64)
    table = pd.DataFrame({
        "date": np.asarray(dates, dtype=object)[day] if len(day) else np.array([], object),
        "horizon_day": day + 1, "robot": plan.robot,
        "x_m": (plan.row + 0.5) * cell_m, "y_m": (plan.col + 0.5) * cell_m,
        "row": plan.row, "col": plan.col,
        "predicted_mm": mean_mm[plan.day, plan.row, plan.col],
        "predicted_std_mm": std_mm[plan.day, plan.row, plan.col],
        "robot_noise_mm": robots.noise_mm[plan.robot], "robot_cost": robots.cost[plan.robot]})
    return table[list(PLAN_COLUMNS)]


def plan_features(table: pd.DataFrame, coordinates: np.ndarray) -> list[dict[str, object]]:
    return [{"type": "Feature",
             "geometry": {"type": "Point", "coordinates": [float(x), float(y)]},
             "properties": {"date": row.date, "robot": int(row.robot),
                            "predicted_mm": round(float(row.predicted_mm), 2)}}
            for row, (x, y) in zip(table.itertuples(), coordinates, strict=True)]


def write_plan_files(table: pd.DataFrame, folder: Path, properties: dict[str, object],
                     georeference: Georeference, grid: FieldGrid,
                     forecast: tuple[np.ndarray, np.ndarray, list[str]],
                     tours: Callable[[Path], None] | None = None) -> None:
    """`plan.csv`, `plan.geojson` or `plan.local.json`, and the forecast GeoTIFFs in `folder`,
    all or none. `forecast` is the horizon's mean and std maps (mm) and their dates; `tours`
    writes the tours' files into the same (staged) folder."""
    local = table[["x_m", "y_m"]].to_numpy(np.float64)
    mapped = georeference.crs_wkt is not None
    if mapped:
        lonlat = np.round(to_wgs84(local, georeference), GEOJSON_DECIMALS)
        table = table.assign(longitude=lonlat[:, 0], latitude=lonlat[:, 1])
    with staged_outputs() as outputs:
        out = outputs.path(folder)
        out.mkdir(parents=True)
        table.to_csv(out / "plan.csv", index=False, float_format="%.8f")
        if mapped:
            write_json({"type": "FeatureCollection", "properties": properties,
                        "features": plan_features(table, lonlat)}, out / "plan.geojson",
                       digits=None)
        else:
            write_json({"type": "FeatureCollection",
                        "properties": {"coordinates": "field metres from the plot corner (x "
                                       "along rows, y along columns), not WGS 84: the field "
                                       "has no CRS", **properties},
                        "features": plan_features(table, local)}, out / "plan.local.json",
                       digits=None)
        mean, std, dates = forecast
        for name, maps in (("forecast_mean.tif", mean), ("forecast_std.tif", std)):
            write_geotiff(out / name, maps, grid, georeference, dates)
        if tours is not None:
            tours(out)
