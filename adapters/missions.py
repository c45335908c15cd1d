"""Robot teams in and deployment plans out: a team CSV (`noise_mm`, `cost` per robot), and a
plan as CSV and GeoJSON (points in field metres from the plot corner, not WGS 84)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from adapters.tables import staged_outputs, write_json
from pasture.errors import InputError
from pasture.planning.problem import PlanningError, Robots


def read_team(path: Path) -> Robots:
    try:
        table = pd.read_csv(path)
    except FileNotFoundError:
        raise InputError(str(path), "no such team file") from None
    missing = {"noise_mm", "cost"} - set(table.columns)
    if missing:
        raise InputError(str(path), f"missing columns {sorted(missing)}; expected noise_mm, cost")
    try:
        return Robots(table["noise_mm"].to_numpy(float), table["cost"].to_numpy(float))
    except (PlanningError, ValueError) as exc:
        raise InputError(str(path), str(exc)) from None


def write_plan_files(table: pd.DataFrame, folder: Path, properties: dict[str, object]) -> None:
    """`plan.csv` and `plan.geojson` (one point per pick) in `folder`, both or neither."""
    geojson = {"type": "FeatureCollection",
               "properties": {"coordinates": "field metres from the plot corner, not WGS 84",
                              **properties},
               "features": [{"type": "Feature",
                             "geometry": {"type": "Point", "coordinates": [row.x_m, row.y_m]},
                             "properties": {"date": row.date, "robot": int(row.robot),
                                            "predicted_mm": round(float(row.predicted_mm), 2)}}
                            for row in table.itertuples()]}
    with staged_outputs() as outputs:
        out = outputs.path(folder)
        out.mkdir(parents=True)
        table.to_csv(out / "plan.csv", index=False, float_format="%.4f")
        write_json(geojson, out / "plan.geojson")
