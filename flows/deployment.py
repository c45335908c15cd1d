"""`pasture plan`: a deployment plan for the forecast from a given day.

The trained model of `plan.model` / `plan.delta` forecasts the alpha frames after the alpha
heightmaps ending on `origin` (MC dropout, calibrated spread); the chosen policy plans on it
with the given budget and team. One point per pick with its day and robot, in field metres and,
where the field is on the map (the `perceive` stage's georeference, or `perceive.plot` with a
CRS), in WGS 84 (`plan.geojson`); the forecast as GeoTIFFs on the same spot. Each robot's
picks of a day are routed into a tour within its battery (`flight` in params.yaml):
`tours.json`, and where the field is on the map the ground-station missions per robot and day
(`missions/<date>/robot<r>.plan` and `.waypoints`) and `tours.geojson`. `tours.json` also
says what the batteries cost the plan: the picks dropped and the objective's value before and
after (`routing`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from adapters import catalog
from adapters.georeference import (
    GEOREFERENCE_FILE,
    Georeference,
    field_georeference,
    read_launch_points,
)
from adapters.ground_station import write_tour_files
from adapters.missions import plan_table, read_airframes, read_team, write_plan_files
from adapters.forecast_jobs import open_archive
from adapters.networks import load_network
from adapters.model_store import spread_scale
from adapters.params import FlightParams, Params
from adapters.tables import open_heightmaps
from adapters.settings.planning import build_airframe, build_objectives
from pasture.errors import InputError
from pasture.planning.deployment import Deployment, plan_deployment
from pasture.planning.objectives import Objective
from pasture.registry import get_router
from pasture.planning.problem import Budget, PlanningError, Robots, shared_picks
from pasture.planning.routing import Airframe, DayTour, flown_picks, plan_tours
from pasture.planning.trials import random_team


def write_plan(params: Params, origin: str, days: int, per_day: int, policy: str, w1: float,
               team: Path | None, out: Path, seed: int = 0,
               team_size: int | None = None) -> pd.DataFrame:
    """The plan, its forecast and its tours in `out`. Without a `team` file the team is random
    (plan.robots): `team_size` robots sharing each day's picks, or the paper's team of
    `per_day * days` robots measuring once each."""
    settings, alpha = params.plan, params.sequences.alpha
    if days < 1 or per_day < 1 or (team_size is not None and team_size < 1):
        raise InputError("pasture plan", f"--days {days}, --per-day {per_day} and --robots "
                         f"{team_size} must be at least 1")
    chosen_team = read_team(team) if team else None     # a bad team file fails first
    team_fleet = read_airframes(team, build_airframe(params.flight)) if team else None
    try:
        maps = open_heightmaps(catalog.HEIGHTMAPS)
    except FileNotFoundError as exc:
        raise InputError(str(catalog.HEIGHTMAPS), f"no heightmaps ({Path(exc.filename).name} "
                         "missing); `dvc repro synthesize` makes them") from None
    dates = pd.to_datetime(maps.index["date"])
    matches = np.flatnonzero(dates == pd.Timestamp(origin))
    index_file = str(catalog.HEIGHTMAPS / "index.parquet")
    if len(matches) == 0:
        raise InputError(index_file, f"no heightmap on {origin}; the maps span "
                         f"{dates.min().date()} to {dates.max().date()}")
    last = int(matches[0])
    start = last - settings.delta * (alpha - 1)
    if start < 0 or last + settings.delta * (2 * alpha) > len(dates):
        raise InputError(index_file,
                         f"{origin}: the {alpha} inputs and the horizon do not fit in the maps")
    network = load_network(catalog.TRAINED_MODEL(model=settings.model, delta=settings.delta))
    network = network.configured(spread_scale=spread_scale(catalog.EVALUATE_METRICS,
                                                           settings.model, settings.delta))
    archive = open_archive(maps)
    horizon = network.forecast(archive.inputs(start, alpha, settings.delta, 2 * alpha),
                               settings.mc_samples, seed)
    frames, mean, std = (archive.frames(start, settings.delta, 2 * alpha), horizon.mean_mm,
                         horizon.std_mm)
    rng = np.random.default_rng(seed)
    robots = chosen_team if chosen_team is not None else random_team(
        tuple(settings.robots.noise_mm), tuple(settings.robots.cost), team_size or per_day * days,
        rng, shared_picks(per_day, team_size) if team_size else 1)
    horizon_dates = dates.to_numpy()[frames[alpha:2 * alpha]]
    horizon_days = [str(pd.Timestamp(day).date()) for day in horizon_dates]
    georeference = field_georeference(params.perceive.plot, maps.grid,
                                      catalog.PERCEPTION / GEOREFERENCE_FILE)
    fleet = fleet_airframes(params.flight, team_fleet, len(robots), georeference)
    table, tours, routing = plan_and_route(
        params.flight, fleet, (mean, std, horizon_days), robots, Budget(per_day, days),
        archive.cell_m, policy, build_objectives(settings, w1), rng, "pasture plan")
    points = table[["x_m", "y_m"]].to_numpy(np.float64)
    write_plan_files(table, out, {"origin": origin, "policy": policy, "days": days,
                                  "per_day": per_day}, georeference, maps.grid,
                     (mean, std, horizon_days),
                     lambda folder: write_tour_files(folder, tours, points, fleet.__getitem__,
                                                     params.flight.height_m, georeference,
                                                     routing))
    return table


def fleet_airframes(flight: FlightParams, team_fleet: list[Airframe] | None, robots: int,
                    georeference: Georeference) -> list[Airframe]:
    """Each robot's airframe: the team file's, else the flight section's; launched from the
    flight section's launch points file where it gives one (per robot or for all)."""
    fleet = team_fleet or [build_airframe(flight)] * robots
    if flight.launch_points is None:
        return fleet
    launches = read_launch_points(Path(flight.launch_points), georeference)
    return [replace(airframe, launch_m=launches.get(robot, launches.get(None,
                                                                         airframe.launch_m)))
            for robot, airframe in enumerate(fleet)]


def plan_and_route(flight: FlightParams, fleet: list[Airframe],
                   forecast: tuple[np.ndarray, np.ndarray, list[str]], robots: Robots,
                   budget: Budget, cell_m: float, policy: str,
                   objectives: Mapping[str, Objective], rng: np.random.Generator, source: str,
                   ) -> tuple[pd.DataFrame, list[DayTour], dict[str, object]]:
    """`plan_deployment` on the horizon's forecast (mean and spread maps in mm, and their ISO
    dates) as the mission table (`plan_table`) and its tours (`route_plan`); a forecast, team
    and budget that make no planning instance are an input error of `source`."""
    mean, std, dates = forecast
    try:
        deployment = plan_deployment(mean, std, robots, budget, cell_m, policy, objectives, rng)
    except PlanningError as exc:
        raise InputError(source, str(exc)) from None
    table = plan_table(deployment.plan, mean, std, dates, robots, cell_m)
    return (table, *route_plan(flight, fleet, table, deployment))


def route_plan(flight: FlightParams, fleet: list[Airframe], table: pd.DataFrame,
               deployment: Deployment) -> tuple[list[DayTour], dict[str, object]]:
    """Every robot's tour of every day of a deployment's plan (rows of `table`, the plan's
    picks in order), and what the battery cost the plan: the picks dropped and the objective
    before and after."""
    instance, objective, plan = deployment.instance, deployment.objective, deployment.plan
    fallback = get_router(flight.fallback) if flight.fallback else None
    tours = plan_tours(table["date"].to_numpy(), table["robot"].to_numpy(),
                       table[["x_m", "y_m"]].to_numpy(np.float64), fleet.__getitem__,
                       get_router(flight.router), fallback)
    flown = flown_picks(len(table), tours)
    routing = {"router": flight.router, "fallback": flight.fallback,
               "fallback_tours": sum(tour.fallback is not None for tour in tours),
               "objective": objective.name,
               "picks_planned": int(len(table)), "picks_dropped": int((~flown).sum()),
               "utility_planned": round(float(objective.value(instance, plan)), 6),
               "utility_flown": round(float(objective.value(instance, plan.subset(flown))), 6)}
    return tours, routing


def describe(table: pd.DataFrame) -> str:
    per_day = table.groupby("date").size()
    return json.dumps({"picks": int(len(table)), "days": per_day.to_dict()})
