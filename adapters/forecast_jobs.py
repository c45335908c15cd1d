"""A stored model's or GP's forecasts as jobs for worker processes (`ForecastJob`,
`GPForecastJob`), and the world a trial worker plans in: the jobs name their model, fit and
heightmaps by folder, and each process opens them once."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

from adapters.gp_store import load_gp
from adapters.model_store import load_trained
from adapters.tables import Heightmaps, open_heightmaps
from pasture.days import calendar_days
from pasture.evaluation.forecasts import Forecast, World, gp_forecasts, model_forecasts
from pasture.gp.forecast import GPForecaster
from pasture.prediction.sequences import frame_soil_water
from pasture.prediction.tiling import Tiling


def worker_world(folder: Path, heightmaps: Path) -> World:
    """`load_world` once per trial worker process (one torch thread each: the workers are
    the parallelism)."""
    torch.set_num_threads(1)
    return _job_world(folder, heightmaps)


@dataclass(frozen=True)
class ForecastJob:
    """One whole-field forecast of a stored model (`model_forecasts`' arguments), to run in a
    worker process: the model and heightmaps travel as their folders."""

    model: Path
    heightmaps: Path
    start: int
    samples: int
    chunk: int
    tiling: Tiling | None
    seed: int


@dataclass(frozen=True)
class GPForecastJob:
    """One whole-field forecast of a fitted GP (`gp_forecasts`' arguments) for a worker."""

    fit: Path
    heightmaps: Path
    start: int
    alpha: int
    delta: int
    seed: int
    climatology_mm: np.ndarray


@lru_cache(maxsize=1)
def _job_maps(heightmaps: Path) -> tuple[Heightmaps, np.ndarray]:
    """The heightmaps and their calendar days, opened once per process."""
    maps = open_heightmaps(heightmaps)
    return maps, calendar_days(maps.index["date"])


@lru_cache(maxsize=1)
def _job_world(folder: Path, heightmaps: Path) -> World:
    """`load_world` once per process and model (jobs come model by model)."""
    return load_world(folder, _job_maps(heightmaps)[0])


@lru_cache(maxsize=4)
def _job_gp(fit: Path) -> GPForecaster:
    return load_gp(fit)


def run_forecast_job(job: ForecastJob) -> Forecast:
    """The job's forecast, in whichever process runs it."""
    world = _job_world(job.model, job.heightmaps)
    return next(model_forecasts(world.module, world.encoder, world.heights_mm, world.days_of_year,
                                np.array([job.start]), job.samples, job.chunk, job.tiling,
                                job.seed, world.soil_water))


def run_gp_forecast_job(job: GPForecastJob) -> Forecast:
    """The GP job's forecast, in whichever process runs it."""
    maps, days_of_year = _job_maps(job.heightmaps)
    return next(gp_forecasts(_job_gp(job.fit), job.climatology_mm, maps.heights, days_of_year,
                             np.array([job.start]), job.alpha, job.delta, job.seed))


def load_world(folder: Path, maps: Heightmaps) -> World:
    """The trained model in `folder` with the heightmaps it plans and is scored on."""
    trained = load_trained(folder)
    return World(trained.module, trained.encoder, maps.heights,
                 calendar_days(maps.index["date"]), maps.grid.square_cell_m,
                 frame_soil_water(maps.index))
