"""The trained-model store (`catalog.TRAINED_MODEL` folders): weights and what rebuilds them,
training checkpoints, the spread calibration `evaluate` recorded for each model, the fitted
Gaussian-process forecasters (`catalog.GP_FIT` files: kernel, hyperparameters, fit report), and
a stored model's or GP's forecasts as jobs for worker processes (`ForecastJob`,
`GPForecastJob`).

`weights.pt` holds only tensors and loads with `torch.load(..., weights_only=True)`; the
architecture, its hyperparameters and the feature encoder are plain JSON beside it.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
from threadpoolctl import threadpool_limits
from torch import nn

from adapters.tables import Heightmaps, open_heightmaps
from pasture.errors import InputError
from pasture.evaluation.forecasts import Forecast, gp_forecasts, model_forecasts
from pasture.gp.forecast import GPForecaster
from pasture.gp.kernels import get_kernel
from pasture.gp.regression import FitReport
from pasture.prediction.registry import SequenceShape, build_model
from pasture.planning.trials import World
from pasture.prediction.sequences import FeatureEncoder, calendar_days, frame_soil_water
from pasture.prediction.tiling import Tiling

def run_label(model: str, delta: int) -> str:
    """The DVC stage name of a training run (matrix stage `train`)."""
    return f"train@{delta}-{model}"


@dataclass(frozen=True)
class TrainedModel:
    name: str
    module: nn.Module
    encoder: FeatureEncoder
    description: dict


def save_trained(folder: Path, name: str, shape: SequenceShape, hyperparameters: dict,
                 encoder: FeatureEncoder, weights: dict[str, torch.Tensor],
                 summary: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    torch.save(weights, folder / "weights.pt")
    description = {"model": name, "shape": shape.__dict__, "hyperparameters": hyperparameters,
                   "encoder": encoder.as_dict(), "training": summary}
    (folder / "model.json").write_text(json.dumps(description, indent=2, sort_keys=True) + "\n")


def load_trained(folder: Path) -> TrainedModel:
    """Rebuild a trained model from its folder (the output of one `train` stage)."""
    try:
        description = json.loads((folder / "model.json").read_text())
        weights = torch.load(folder / "weights.pt", weights_only=True)
    except FileNotFoundError as exc:
        raise InputError(str(folder), f"no trained model here ({Path(exc.filename).name} "
                         "missing); `dvc repro` trains it") from None
    shape = SequenceShape(**description["shape"])
    module = build_model(description["model"], shape, description["hyperparameters"])
    module.load_state_dict(weights)
    return TrainedModel(description["model"], module,
                        FeatureEncoder.from_dict(description["encoder"]), description)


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


def single_torch_thread() -> None:
    """A forecast worker's initializer: one torch and one BLAS thread, for the workers are the
    parallelism (two workers of two BLAS threads each on two cores slow the GP's algebra)."""
    torch.set_num_threads(1)
    threadpool_limits(1)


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


class CheckpointFile:
    """The last checkpoint of a training run, replaced atomically after every epoch."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def load(self) -> dict | None:
        if not self.path.exists():
            return None
        return torch.load(self.path, weights_only=True)

    def save(self, checkpoint: dict) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        temporary = self.path.with_name(self.path.name + f".tmp-{os.getpid()}")
        torch.save(checkpoint, temporary)
        os.replace(temporary, self.path)

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def spread_scale(evaluation: Path, model: str, delta: int) -> tuple[float, ...]:
    """The per-lead spread factors `evaluate` calibrated for `model` at `delta`."""
    try:
        scores = json.loads(evaluation.read_text())
        return tuple(scores[f"delta_{delta}"][model]["spread_scale"])
    except (FileNotFoundError, KeyError) as exc:
        raise InputError(str(evaluation), f"no spread_scale for {model} at delta {delta} "
                         f"({exc}); `dvc repro evaluate` writes it") from None


def save_gp(path: Path, forecaster: GPForecaster, options: dict[str, str],
            report: FitReport) -> None:
    description = {"kernel": forecaster.kernel.name, "options": options,
                   "theta": forecaster.theta, "prior": forecaster.prior,
                   "points": forecaster.points, "delta": forecaster.delta,
                   "cell_m": forecaster.cell_m, "fit": report.to_json()}
    path.write_text(json.dumps(description, indent=2, sort_keys=True) + "\n")


def load_gp(path: Path) -> GPForecaster:
    """The fitted GP forecaster of one `gp_fit` output file."""
    try:
        d = json.loads(path.read_text())
        return GPForecaster(get_kernel(d["kernel"], **d["options"]), d["theta"], d["prior"],
                            int(d["points"]), int(d["delta"]), float(d["cell_m"]))
    except FileNotFoundError:
        raise InputError(str(path), "no fitted GP here; `dvc repro gp_fit` fits it") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(str(path), f"not a fitted GP description ({exc})") from None
