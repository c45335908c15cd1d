"""Stage `season`: the closed-loop season. The simulated team monitors the first test year's
season (`season.start` to `season.end`) day by day under each schedule of `season.schedules`
(`pasture.monitoring.season`), forecasting with the trained `season.model` at `season.delta`
(MC dropout, the spread calibrated by `evaluate`), measuring only what a schedule flies and
kriging it in as the `plan` stage does (`plan.update`).

Measurements read the synthesised field with each robot's noise; adaptive's first
`season.lidar_flights` flights instead fly the simulated LiDAR over the true field (the
`lidar` stage's pasture: its params, calibrated on `lidar.origin`) and read the picks off the
heightmap `perceive` would make of it (its ground fit, quality gates and best statistic). The
budgeted schedules get `season.budget_days` deployment days (null: as many as every_7_days
flies).

Writes metrics/season.json (per schedule: nowcast_rmse_mm, forecast7_rmse_mm,
deployment_days, measurements), its headline, the daily errors (plots/series/season/) and the
season figure (plots/season/).
"""

from __future__ import annotations

import json
import sys
import time
import zlib

import numpy as np
import pandas as pd
import torch

from adapters import catalog
from adapters.figures import season_figure
from adapters.model_store import spread_scale
from adapters.networks import load_network
from adapters.params import Params
from adapters.stage import run
from adapters.tables import open_heightmaps, staged_outputs, write_json
from adapters.tracking import StageRun, flat_metrics
from adapters.settings.lidar import build_scene, build_sensor
from adapters.settings.perception import build_perception
from adapters.settings.planning import build_objectives
from pasture.errors import InputError
from pasture.monitoring.nowcast import Stride, network_forecaster
from pasture.grid import FieldGrid
from pasture.monitoring.season import Measure, SeasonSetup, play_season
from pasture.perception.flight import Refusal, perceive_flight, statistic_name
from pasture.perception.placement import PlotFrame
from pasture.planning.problem import Plan, Robots
from pasture.forecasting.assimilation import Measurements
from pasture.planning.update import footprint_values, simulate_measurements
from pasture.days import DAYS_IN_YEAR, calendar_days
from pasture.prediction.sequences import frame_soil_water


def season_frames(index: pd.DataFrame, start: str, end: str, survey_days: int) -> np.ndarray:
    """Frames of the first test year's season, after `survey_days` days that must exist too,
    all consecutive days of one site."""
    source = str(catalog.HEIGHTMAPS / "index.parquet")
    test = index[index["split"] == "test"]
    if test.empty:
        raise InputError(source, "no test year to play the season in")
    year, site = int(test["year"].min()), test["site"].iloc[0]
    first, last = pd.Timestamp(f"{year}-{start}"), pd.Timestamp(f"{year}-{end}")
    if last < first:
        raise InputError("params.yaml", f"season.end {end} is before season.start {start}")
    rows = index[(index["site"] == site)
                 & pd.to_datetime(index["date"]).between(first - pd.Timedelta(days=survey_days),
                                                         last)]
    expected = (last - first).days + 1 + survey_days
    if len(rows) != expected or not (np.diff(rows["frame"].to_numpy()) == 1).all():
        raise InputError(source, f"the season {first.date()}..{last.date()} and the "
                         f"{survey_days} days before it are not all daily maps of {site}")
    return rows["frame"].to_numpy()


def season_soil_water(index: pd.DataFrame, span: slice) -> np.ndarray:
    """The growth model's soil water on each calendar day (1..365 at 0..364) of the season's
    frames; days outside them NaN (the crop prior's members then weigh the same)."""
    by_day = np.full(DAYS_IN_YEAR, np.nan)
    by_day[calendar_days(index["date"].iloc[span]) - 1] = frame_soil_water(index)[span]
    return by_day


def main(params: Params, tracked: StageRun) -> None:
    settings, alpha = params.season, params.sequences.alpha
    stride = Stride(alpha, settings.delta)
    survey = stride.delta * (alpha - 1) + 1
    maps = open_heightmaps(catalog.HEIGHTMAPS)
    frames = season_frames(maps.index, settings.start, settings.end, survey)
    season = frames[survey:]
    # the whole span plus the forecast horizon where the maps have it (scores stop at the end)
    span = slice(int(frames[0]), int(season[-1]) + 1)
    heights = np.asarray(maps.heights[span], np.float64)
    truth_mm = maps.truth[span]
    dates = pd.DatetimeIndex(pd.to_datetime(maps.index["date"].to_numpy()[span]))
    calendar = calendar_days(pd.date_range(   # past the season: the last forecasts' days
        dates[0], periods=len(dates) + SeasonSetup.forecast_lead + stride.horizon_days))
    network = load_network(
        catalog.TRAINED_MODEL(model=settings.model, delta=settings.delta),
        chunk=settings.mc_chunk,
        spread_scale=spread_scale(catalog.EVALUATE_METRICS, settings.model, settings.delta))
    torch.set_num_threads(params.train.loop.threads)
    forecaster = network_forecaster(network, settings.mc_samples,
                                    torch.Generator().manual_seed(settings.seed),
                                    season_soil_water(maps.index, span))
    plan, grid = params.plan, maps.grid
    budget = settings.budget_days or len(season) // 7
    robots = Robots(np.full(settings.per_day, settings.robot_noise_mm), np.ones(settings.per_day))
    setup = SeasonSetup(len(season), settings.per_day, budget, robots, grid.square_cell_m,
                        plan.update.length_m, plan.update.tau_days, settings.policy,
                        build_objectives(plan, plan.paper.w1[0]), settings.level_share)
    calibration_mm = maps.truth[_lidar_origin_frame(maps.index, params.lidar.origin)]
    measure, lidar_log = _measure(params, heights, truth_mm, grid, survey, robots,
                                  np.asarray(calibration_mm, np.float64) / 1000.0)
    started = time.perf_counter()
    traces = play_season(heights, calendar, survey, stride, forecaster, settings.schedules,
                         setup, measure, settings.robot_noise_mm, settings.seed)
    seconds = time.perf_counter() - started
    season_dates = dates[survey:]
    metrics = {name: trace.summary() for name, trace in traces.items()}
    adaptive, fixed = metrics["adaptive"], metrics["every_7_days"]
    headline = {"rmse_mm": adaptive["nowcast_rmse_mm"],        # shared names: a screen wide
                "days_saved": round(fixed["deployment_days"] - adaptive["deployment_days"], 3)}
    with staged_outputs() as outputs:
        write_json(metrics, outputs.path(catalog.SEASON_METRICS))
        write_json(headline, outputs.path(catalog.SEASON_HEADLINE))
        series = outputs.path(catalog.SEASON_SERIES)
        series.mkdir()
        for name, trace in traces.items():     # phase 0 of a fixed schedule
            pd.DataFrame({"date": season_dates.strftime("%Y-%m-%d"),
                          "nowcast_rmse_mm": np.round(trace.nowcast_rmse_mm[0], 4),
                          "flown": trace.flown[0]}).to_csv(series / f"{name}.csv", index=False)
        figures = outputs.path(catalog.SEASON_FIGURES)
        figures.mkdir()
        season_figure(season_dates, traces, figures / "season.png")
    print(f"season: {len(season)} days x {len(traces)} schedules in {seconds:.1f} s; "
          f"{json.dumps(headline)}", file=sys.stderr)
    tracked.log_metrics(flat_metrics(metrics) | headline | {"seconds": seconds}
                        | flat_metrics({"lidar": lidar_log}))
    tracked.log_artifacts([catalog.SEASON_METRICS, catalog.SEASON_FIGURES / "season.png"])


def _lidar_origin_frame(index: pd.DataFrame, origin: str) -> int:
    """The frame the `lidar` stage calibrates its pasture on (`lidar.origin` of the first test
    year), so the season flies the same simulated pasture."""
    test = index[index["split"] == "test"]
    day = pd.Timestamp(f"{int(test['year'].min())}-{origin}")
    rows = test[(test["site"] == test["site"].iloc[0]) & (pd.to_datetime(test["date"]) == day)]
    if rows.empty:
        raise InputError(str(catalog.HEIGHTMAPS / "index.parquet"), f"no map on lidar.origin "
                         f"{day.date()} to calibrate the simulated pasture on")
    return int(rows["frame"].iloc[0])


def _measure(params: Params, heights: np.ndarray, truth_mm: np.ndarray, grid: FieldGrid,
             survey: int, robots: Robots, calibration_m: np.ndarray,
             ) -> tuple[Measure, dict[str, list[float]]]:
    """The season's `Measure`: the synthesised field with robot noise (drawn per schedule and
    day, so one schedule's choices never shift another's noise), except adaptive's first
    `season.lidar_flights` flights, read off a perceived simulated LiDAR flight."""
    settings, update, lidar = params.season, params.plan.update, params.lidar
    statistic = _best_statistic(params.perceive.statistics)
    method = build_perception(params.perceive)
    log: dict[str, list[float]] = {"error_mm": [], "points": []}
    scene, sensor = None, build_sensor(lidar)

    def measure(schedule: str, day: int, picks: Plan) -> Measurements:
        nonlocal scene
        frame = survey + day
        if schedule != "adaptive" or len(log["points"]) >= settings.lidar_flights:
            noise = np.random.default_rng([settings.seed, zlib.crc32(schedule.encode()), day])
            return simulate_measurements(picks, heights[frame][None], robots,
                                         update.footprint_cells, noise)
        field_m = np.asarray(truth_mm[frame], np.float64) / 1000.0
        if scene is None:                    # the lidar stage's pasture, calibrated alike
            scene = build_scene(lidar, grid.extent_x_m, grid.extent_y_m, calibration_m)
        flown = scene.fly(field_m, sensor, np.random.default_rng([lidar.seed, day]))
        flight = perceive_flight(flown.points, PlotFrame(0.0, 0.0, 0.0), grid,
                                 {"statistic": statistic}, method, refuse_failed=False)
        if isinstance(flight, Refusal):
            raise InputError(f"season day {day}", f"the simulated flight: {flight.reason}")
        perceived = flight.maps["statistic"].processed_m * 1000
        log["error_mm"].append(float(np.sqrt(np.mean((perceived - heights[frame]) ** 2))))
        log["points"].append(float(len(flown.points)))
        return Measurements(picks.day, picks.row, picks.col,
                            footprint_values(picks, perceived[None], update.footprint_cells),
                            robots.noise_mm[picks.robot])

    return measure, log


def _best_statistic(statistics: list) -> str | float:
    """The per-cell statistic the perceive stage found best (metrics/perception.json)."""
    chosen = json.loads(catalog.PERCEPTION_METRICS.read_text())["statistic"]
    for statistic in statistics:
        if statistic_name(statistic) == chosen:
            return statistic
    raise InputError(str(catalog.PERCEPTION_METRICS), f"statistic {chosen!r} is not one of "
                     f"perceive.statistics {statistics}")


if __name__ == "__main__":
    run(main, tracked="season")
