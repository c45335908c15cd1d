"""Stored forecasters (a trained network's folder, a GP fit's file) as jobs for worker
processes, and the archive they forecast from: a job names its forecaster and heightmaps by
path, and each process opens them once."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

from adapters.gp_store import load_gp
from adapters.networks import load_network
from adapters.tables import Heightmaps, open_heightmaps
from pasture.days import calendar_days
from pasture.forecasting.archive import Archive, OriginForecast, origin_forecasts
from pasture.forecasting.assimilation import Kriging
from pasture.forecasting.gp import GPFieldForecaster
from pasture.forecasting.interface import Forecaster
from pasture.prediction.sequences import climatology_table, frame_soil_water
from pasture.prediction.tiling import Tiling


@dataclass(frozen=True)
class StoredForecaster:
    """A forecaster on disk: `network` (a trained-model folder, with its MC and calibration
    settings) or `gp` (a GP fit, its prior's climatology from the heightmaps it forecasts)."""

    kind: str
    path: Path
    chunk: int | None = None
    tiling: Tiling | None = None
    spread_scale: tuple[float, ...] | None = None
    kriging: Kriging | None = None


@dataclass(frozen=True)
class ForecastJob:
    """One whole-field forecast of a stored forecaster, for a worker process."""

    source: StoredForecaster
    heightmaps: Path
    start: int
    alpha: int
    delta: int
    samples: int
    seed: int


def open_archive(maps: Heightmaps) -> Archive:
    """The heightmaps as the forecasters' inputs and truth."""
    return Archive(maps.heights, calendar_days(maps.index["date"]), maps.grid.square_cell_m,
                   frame_soil_water(maps.index))


def open_forecaster(source: StoredForecaster, maps: Heightmaps) -> Forecaster:
    if source.kind == "network":
        return load_network(source.path, chunk=source.chunk, tiling=source.tiling,
                            spread_scale=source.spread_scale, kriging=source.kriging)
    if source.kind == "gp":
        return GPFieldForecaster(load_gp(source.path), climatology_table(maps.index))
    raise ValueError(f"unknown stored forecaster kind {source.kind!r}: network or gp")


@lru_cache(maxsize=1)
def _job_maps(heightmaps: Path) -> tuple[Heightmaps, Archive]:
    """The heightmaps and their archive, opened once per process."""
    maps = open_heightmaps(heightmaps)
    return maps, open_archive(maps)


@lru_cache(maxsize=4)
def _job_forecaster(source: StoredForecaster, heightmaps: Path) -> Forecaster:
    """Each forecaster once per process (jobs come forecaster by forecaster)."""
    return open_forecaster(source, _job_maps(heightmaps)[0])


def worker_forecaster(source: StoredForecaster, heightmaps: Path) -> tuple[Forecaster, Archive]:
    """The forecaster and archive of a trial worker process, opened once (one torch thread
    each: the workers are the parallelism)."""
    torch.set_num_threads(1)
    return _job_forecaster(source, heightmaps), _job_maps(heightmaps)[1]


def run_forecast_job(job: ForecastJob) -> OriginForecast:
    """The job's forecast, in whichever process runs it."""
    archive = _job_maps(job.heightmaps)[1]
    return next(origin_forecasts(_job_forecaster(job.source, job.heightmaps), archive,
                                 np.array([job.start]), job.alpha, job.delta, job.samples,
                                 job.seed))
