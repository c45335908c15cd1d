"""`pasture plan`: a deployment plan for the forecast from a given day, as CSV and GeoJSON.

The trained model of `plan.model` / `plan.delta` forecasts the alpha frames after the alpha
heightmaps ending on `origin` (MC dropout, calibrated spread); the chosen policy plans on it
with the given budget and team. Points are in field coordinates (metres from the plot's corner,
x along rows, y along columns; not WGS 84), one per pick with its day and robot.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from pasture.errors import InputError
from pasture.planning.policies import POLICIES
from pasture.planning.problem import Budget, Instance, PlanningError, Robots
from stages.io import open_heightmaps, staged_outputs, write_json
from stages.params import Params
from stages.plan import HEIGHTMAPS, spread_scale
from stages.trials import (
    POLICY_FUNCTION,
    POLICY_OBJECTIVE,
    TrialSpec,
    cell_size_m,
    horizon_forecast,
    objectives,
    random_team,
)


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


def write_plan(params: Params, origin: str, days: int, per_day: int, policy: str, w1: float,
               team: Path | None, out: Path, seed: int = 0) -> pd.DataFrame:
    settings, alpha = params.plan, params.sequences.alpha
    maps = open_heightmaps(HEIGHTMAPS)
    dates = pd.to_datetime(maps.index["date"])
    matches = np.flatnonzero(dates == pd.Timestamp(origin))
    if len(matches) == 0:
        raise InputError(str(HEIGHTMAPS / "index.parquet"), f"no heightmap on {origin}")
    last = int(matches[0])
    start = last - settings.delta * (alpha - 1)
    if start < 0 or last + settings.delta * (2 * alpha) > len(dates):
        raise InputError(str(HEIGHTMAPS / "index.parquet"),
                         f"{origin}: the {alpha} inputs and the horizon do not fit in the maps")
    spec = TrialSpec(0, start, days, per_day, seed, settings, spread_scale(settings))
    frames, mean, std = horizon_forecast(spec)
    rng = np.random.default_rng(seed)
    robots = read_team(team) if team else random_team(settings, per_day * days, rng)
    cell_m = cell_size_m(mean)
    try:
        instance = Instance(mean, std**2, robots, Budget(per_day, days), cell_m)
    except PlanningError as exc:
        raise InputError("pasture plan", str(exc)) from None
    chosen = objectives(settings, w1)[POLICY_OBJECTIVE[policy]]
    plan = POLICIES[POLICY_FUNCTION.get(policy, policy)](instance, chosen, rng)
    horizon_dates = dates.to_numpy()[frames[alpha:2 * alpha]]
    table = pd.DataFrame({
        "date": pd.to_datetime(horizon_dates[plan.day]).strftime("%Y-%m-%d"),
        "horizon_day": plan.day + 1, "robot": plan.robot,
        "x_m": (plan.row + 0.5) * cell_m, "y_m": (plan.col + 0.5) * cell_m,
        "row": plan.row, "col": plan.col,
        "predicted_mm": mean[plan.day, plan.row, plan.col],
        "predicted_std_mm": std[plan.day, plan.row, plan.col],
        "robot_noise_mm": robots.noise_mm[plan.robot], "robot_cost": robots.cost[plan.robot]})
    geojson = {"type": "FeatureCollection",
               "properties": {"coordinates": "field metres from the plot corner, not WGS 84",
                              "origin": origin, "policy": policy, "days": days,
                              "per_day": per_day},
               "features": [{"type": "Feature",
                             "geometry": {"type": "Point", "coordinates": [row.x_m, row.y_m]},
                             "properties": {"date": row.date, "robot": int(row.robot),
                                            "predicted_mm": round(float(row.predicted_mm), 2)}}
                            for row in table.itertuples()]}
    with staged_outputs() as outputs:
        folder = outputs.path(out)
        folder.mkdir(parents=True)
        table.to_csv(folder / "plan.csv", index=False, float_format="%.4f")
        write_json(geojson, folder / "plan.geojson")
    return table


def describe(table: pd.DataFrame) -> str:
    per_day = table.groupby("date").size()
    return json.dumps({"picks": int(len(table)), "days": per_day.to_dict()})
