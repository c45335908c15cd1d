"""One closed-loop season (a site's year, one seed) as jobs for worker processes: each opens
the heightmaps and the trained network itself, plays its part of the season (`SeasonJob`:
the calibration, the schedules, or the hindsight oracle; `pasture.monitoring`) and returns the
traces.

Every season forecasts with one torch thread whichever runner plays it, so the same params
give the same seasons on one worker or many.
"""

from __future__ import annotations

import json
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from adapters.crop_tables import open_frame_ensemble
from adapters.model_store import spread_scale
from adapters.networks import load_network
from adapters.params import Params
from adapters.quiet import native_stdout_silenced
from adapters.settings.lidar import build_scene, build_sensor
from adapters.settings.perception import build_perception
from adapters.settings.planning import build_kriging, build_objectives
from adapters.tables import open_heightmaps
from pasture.days import DAYS_IN_YEAR, calendar_days
from pasture.errors import InputError
from pasture.forecasting.assimilation import Measurements
from pasture.grid import FieldGrid
from pasture.monitoring.hindsight import hindsight_days, hindsight_errors
from pasture.monitoring.nowcast import Stride, network_forecaster, network_mean_forecaster
from pasture.monitoring.season import (
    GivenDays,
    GrowthOutlook,
    Measure,
    SeasonSetup,
    SeasonTrace,
    Variant,
    lattice_plan,
    play_season,
    variants,
)
from pasture.perception.flight import Refusal, perceive_flight, statistic_name
from pasture.perception.placement import PlotFrame
from pasture.planning.problem import Plan, Robots
from pasture.planning.update import footprint_values, simulate_measurements
from pasture.registry import TRIGGERS
from pasture.prediction.sequences import frame_soil_water

ORACLE = "oracle"
PACED = "adaptive_paced"          # adaptive's backbone without triggers
CALIBRATION, SCHEDULES = "calibration", "schedules"


@dataclass(frozen=True)
class SeasonSources:
    """What a season reads (the stage names them: its DVC deps)."""

    heightmaps: Path
    model: Path                        # the trained network's folder
    evaluation: Path                   # metrics/evaluate.json: the spread's calibration
    perception: Path                   # metrics/perception.json: the best statistic
    crop_ensemble: Path                # the crop_ensemble stage's table (the growth trigger)
    height_history: Path               # the height stage's table (the ensemble's origins)


@dataclass(frozen=True)
class SeasonJob:
    """One season's part: `calibration` plays adaptive alone, uncalibrated and without
    triggers (a validation year); `schedules` plays every schedule and adaptive without each
    trigger; `oracle` makes the hindsight table and plays the oracle's days."""

    params: Params
    sources: SeasonSources
    site: str
    year: int
    seed: int
    part: str
    spread_factor: float = 1.0


@dataclass(frozen=True)
class PlayedSeason:
    job: SeasonJob
    traces: dict[str, SeasonTrace]     # the part's schedules
    dates: list[str]                   # the season's days (ISO)
    lidar: dict[str, list[float]]      # adaptive's LiDAR flights: map error, points


def season_jobs(params: Params, sources: SeasonSources, split: str, part: str,
                spread_factor: float = 1.0) -> list[SeasonJob]:
    """`part` of every `split` year of every site, with each of `season.seeds` (calibration:
    the first seed)."""
    index = open_heightmaps(sources.heightmaps).index
    years = index[index["split"] == split]
    if years.empty:
        raise InputError(str(sources.heightmaps / "index.parquet"),
                         f"no {split} year to play the season in")
    pairs = years[["site", "year"]].drop_duplicates().sort_values(["site", "year"])
    seeds = params.season.seeds[:1] if part == CALIBRATION else params.season.seeds
    return [SeasonJob(params, sources, str(site), int(year), seed, part, spread_factor)
            for site, year in pairs.itertuples(index=False) for seed in seeds]


def job_cost(job: SeasonJob) -> float:
    """A part's work, in fields forecast a day (the pool starts the dearest first)."""
    if job.part == CALIBRATION:
        return 1.0
    if job.part == ORACLE:
        return 2.0 + job.params.season.oracle_max_gap_days / job.params.season.mc_samples
    return float(sum(len(variants(name)) for name in job.params.season.schedules)
                 + len(trigger_variants(job.params.season.triggers)))


def trigger_variants(default: list[str]) -> dict[str, Variant]:
    """Adaptive with the other sets of triggers than its default's (`registry.TRIGGERS`):
    none (`adaptive_paced`, the backbone alone), each alone and all together
    (`adaptive_with_<names>`), so each trigger is measured alone and together."""
    sets = ([frozenset()] + [frozenset([name]) for name in TRIGGERS]
            + [frozenset(TRIGGERS)])
    return {(f"adaptive_with_{'_'.join(sorted(chosen))}" if chosen else PACED):
            Variant("adaptive", triggers=chosen)
            for chosen in sets if chosen != frozenset(default)}


def management_days(params: Params, year: int, dates: pd.DatetimeIndex) -> frozenset[int]:
    """Season days (index into `dates`) of the farm's recorded cuts or grazings:
    `season.management_dates`, else the growth model's mowing calendar (lingra)."""
    recorded = params.season.management_dates
    if recorded is None:
        recorded = (params.growth.lingra.mowing.dates if params.growth.backend == "lingra"
                    else [])
    days = {pd.Timestamp(f"{year}-{day}") for day in recorded}
    return frozenset(k for k, date in enumerate(dates) if date in days)


def season_frames(index: pd.DataFrame, site: str, year: int, start: str, end: str,
                  survey_days: int, source: Path) -> np.ndarray:
    """Frames of `year`'s season at `site`, after `survey_days` days that must exist too, all
    consecutive days."""
    first, last = pd.Timestamp(f"{year}-{start}"), pd.Timestamp(f"{year}-{end}")
    if last < first:
        raise InputError("params.yaml", f"season.end {end} is before season.start {start}")
    rows = index[(index["site"] == site)
                 & pd.to_datetime(index["date"]).between(first - pd.Timedelta(days=survey_days),
                                                         last)]
    expected = (last - first).days + 1 + survey_days
    if len(rows) != expected or not (np.diff(rows["frame"].to_numpy()) == 1).all():
        raise InputError(str(source / "index.parquet"), f"the season "
                         f"{first.date()}..{last.date()} and the {survey_days} days before it "
                         f"are not all daily maps of {site}")
    return rows["frame"].to_numpy()


def season_soil_water(index: pd.DataFrame, span: slice) -> np.ndarray:
    """The growth model's soil water on each calendar day (1..365 at 0..364) of the season's
    frames; days outside them NaN (the crop prior's members then weigh the same)."""
    by_day = np.full(DAYS_IN_YEAR, np.nan)
    by_day[calendar_days(index["date"].iloc[span]) - 1] = frame_soil_water(index)[span]
    return by_day


def play_season_job(job: SeasonJob) -> PlayedSeason:
    """The part of the season `job` names (`SeasonJob`)."""
    params, settings = job.params, job.params.season
    torch.set_num_threads(1)
    stride = Stride(params.sequences.alpha, settings.delta)
    survey = stride.delta * (stride.alpha - 1) + 1
    sources = job.sources
    maps = open_heightmaps(sources.heightmaps)
    frames = season_frames(maps.index, job.site, job.year, settings.start, settings.end, survey,
                           sources.heightmaps)
    days = len(frames) - survey
    span = slice(int(frames[0]), int(frames[-1]) + 1)
    heights = np.asarray(maps.heights[span], np.float64)
    dates = pd.DatetimeIndex(pd.to_datetime(maps.index["date"].to_numpy()[span]))
    calendar = calendar_days(pd.date_range(   # past the season: the last forecasts' days
        dates[0], periods=len(dates) + SeasonSetup.forecast_lead + stride.horizon_days))
    network = load_network(sources.model, chunk=settings.mc_chunk, spread_scale=spread_scale(
        sources.evaluation, settings.model, settings.delta))
    water = season_soil_water(maps.index, span)
    forecaster = network_forecaster(network, settings.mc_samples,
                                    torch.Generator().manual_seed(job.seed), water)
    plan, grid = params.plan, maps.grid
    robots = Robots(np.full(settings.per_day, settings.robot_noise_mm), np.ones(settings.per_day))
    calibrating = job.part == CALIBRATION
    setup = SeasonSetup(days, settings.per_day, settings.budget_days or days // 7, robots,
                        grid.square_cell_m, build_kriging(settings.kriging),
                        settings.policy, build_objectives(plan, plan.paper.w1[0]),
                        spread_factor=job.spread_factor,
                        triggers=frozenset() if calibrating else frozenset(settings.triggers),
                        management_days=management_days(params, job.year, dates[survey:]),
                        growth=GrowthOutlook.of(open_frame_ensemble(
                            maps.index.iloc[span], sources.crop_ensemble,
                            sources.height_history), survey, days),
                        growth_trigger_mm=settings.growth_trigger_mm)
    calibration_mm = maps.truth[_lidar_origin_frame(maps.index, params.lidar.origin,
                                                    sources.heightmaps)]
    measure, lidar_log = _measure(params, sources, job.seed, heights, maps.truth[span], grid,
                                  survey,
                                  robots, np.asarray(calibration_mm, np.float64) / 1000.0,
                                  lidar_flights=0 if calibrating else settings.lidar_flights)
    names, extra = settings.schedules, trigger_variants(settings.triggers)
    if calibrating:
        names, extra = ["adaptive"], {}
    elif job.part == ORACLE:
        errors = hindsight_errors(
            heights, calendar, survey, stride, forecaster, network_mean_forecaster(network, water),
            days, lattice_plan(heights.shape[1:], setup.per_day),
            lambda day, picks: measure(ORACLE, day, picks),
            setup.kriging, setup.cell_m,
            settings.robot_noise_mm, settings.oracle_max_gap_days)
        names = []
        extra = {ORACLE: Variant(GivenDays, frozenset(hindsight_days(errors, setup.total_days)))}
    traces = play_season(heights, calendar, survey, stride, forecaster, names, setup, measure,
                         settings.robot_noise_mm, job.seed, extra)
    return PlayedSeason(job, traces, list(dates[survey:].strftime("%Y-%m-%d")), lidar_log)


def _lidar_origin_frame(index: pd.DataFrame, origin: str, source: Path) -> int:
    """The frame the `lidar` stage calibrates its pasture on (`lidar.origin` of the first test
    year), so the season flies the same simulated pasture."""
    test = index[index["split"] == "test"]
    day = pd.Timestamp(f"{int(test['year'].min())}-{origin}")
    rows = test[(test["site"] == test["site"].iloc[0]) & (pd.to_datetime(test["date"]) == day)]
    if rows.empty:
        raise InputError(str(source / "index.parquet"), f"no map on lidar.origin "
                         f"{day.date()} to calibrate the simulated pasture on")
    return int(rows["frame"].iloc[0])


def _measure(params: Params, sources: SeasonSources, seed: int, heights: np.ndarray,
             truth_mm: np.ndarray,
             grid: FieldGrid, survey: int, robots: Robots, calibration_m: np.ndarray,
             lidar_flights: int) -> tuple[Measure, dict[str, list[float]]]:
    """The season's `Measure`: the synthesised field with robot noise (drawn per schedule and
    day, so one schedule's choices never shift another's noise), except adaptive's first
    `lidar_flights` flights, read off a perceived simulated LiDAR flight."""
    update, lidar = params.plan.update, params.lidar
    statistic = _best_statistic(params.perceive.statistics, sources.perception)
    method = build_perception(params.perceive)
    log: dict[str, list[float]] = {"error_mm": [], "points": []}
    scene, sensor = None, build_sensor(lidar)

    def measure(schedule: str, day: int, picks: Plan) -> Measurements:
        nonlocal scene
        frame = survey + day
        if schedule != "adaptive" or len(log["points"]) >= lidar_flights:
            noise = np.random.default_rng([seed, zlib.crc32(schedule.encode()), day])
            return simulate_measurements(picks, heights[frame][None], robots,
                                         update.footprint_cells, noise)
        field_m = np.asarray(truth_mm[frame], np.float64) / 1000.0
        if scene is None:                    # the lidar stage's pasture, calibrated alike
            scene = build_scene(lidar, grid.extent_x_m, grid.extent_y_m, calibration_m)
        flown = scene.fly(field_m, sensor, np.random.default_rng([lidar.seed, day]))
        with native_stdout_silenced():       # the cloth filter's C++ progress lines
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


def _best_statistic(statistics: list, perception: Path) -> str | float:
    """The per-cell statistic the perceive stage found best (metrics/perception.json)."""
    chosen = json.loads(perception.read_text())["statistic"]
    for statistic in statistics:
        if statistic_name(statistic) == chosen:
            return statistic
    raise InputError(str(perception), f"statistic {chosen!r} is not one of "
                     f"perceive.statistics {statistics}")
