"""Stage `train` (one per delta and model, a DVC matrix): fit a forecaster on the training
years with early stopping on the validation years, tracked in MLflow.

Resumable: a checkpoint is written after every epoch under .state/checkpoints/; a run that was
killed continues from it when started again with the same params and data (the checkpoint
carries a fingerprint of both). The final model is registered in MLflow's registry as a
self-contained pyfunc (adapters/model_registry.py), with a validation sequence as its example.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys

import numpy as np
import pandas as pd
import torch

from adapters import catalog
from adapters.model_registry import register_forecaster
from adapters.model_store import CheckpointFile, load_trained, run_label, save_trained
from adapters.params import Params, ParamsError
from adapters.stage import Progress, run
from adapters.tables import open_heightmaps, staged_outputs, write_csv, write_json
from adapters.tracking import dataset_hash, declared_lineage, stage_run
from adapters.settings.height import build_height_relation
from pasture.history.ensemble import GrowthYears, crop_prior
from pasture.prediction.models import SequenceShape, build_model
from pasture.days import calendar_days
from pasture.history.crop_prior import CropPrior
from pasture.prediction.sequences import (
    FeatureEncoder,
    SequenceSampler,
    frame_soil_water,
    sequence_starts,
)
from pasture.prediction.training import TrainConfig, TrainState, train


def parse_arguments(argv: list[str], params: Params) -> tuple[int, str]:
    parser = argparse.ArgumentParser(prog="python -m stages.train")
    parser.add_argument("--delta", type=int, required=True)
    parser.add_argument("--model", required=True)
    arguments = parser.parse_args(argv)
    if arguments.delta not in params.sequences.deltas:
        raise ParamsError(f"--delta {arguments.delta} is not in sequences.deltas "
                          f"{params.sequences.deltas}")
    if arguments.model not in params.train.models:
        raise ParamsError(f"--model {arguments.model} is not in train.models "
                          f"{params.train.models}")
    return arguments.delta, arguments.model


def member_prior(index: pd.DataFrame, horizon_days: int, params: Params) -> CropPrior:
    """The crop ensemble of the training years (every site's) as the encoder's prior."""
    years = pd.to_datetime(index.loc[index["split"] == "train", "date"]).dt.year.unique()
    growth = [GrowthYears.from_yields(site_yields)
              for _, site_yields in pd.read_parquet(catalog.YIELDS).groupby("site", sort=True)]
    return crop_prior(growth, sorted(int(year) for year in years), horizon_days,
                      build_height_relation(params.height),
                      params.crop_ensemble.soil_water_bandwidth)


def main(params: Params, argv: list[str] | None = None) -> None:
    delta, name = parse_arguments(sys.argv[1:] if argv is None else argv, params)
    loop, sequences = params.train.loop_for(name), params.sequences
    torch.set_num_threads(loop.threads)
    maps = open_heightmaps(catalog.HEIGHTMAPS)
    index = maps.index
    days_of_year = calendar_days(index["date"])
    years = pd.to_datetime(index["date"]).dt.year.to_numpy()
    condition = params.train.condition_for(name, sequences.condition)
    encoder = FeatureEncoder.fit(maps.heights, index, sequences.alpha, delta, condition,
                                 member_prior(index, sequences.alpha * delta, params)
                                 if condition == "crop_ensemble" else None)
    samplers = {
        split: SequenceSampler(maps.heights, days_of_year,
                               sequence_starts(index, split, sequences.alpha, delta), encoder,
                               loop.crop, years if split == "train" else None,
                               frame_soil_water(index))
        for split in ("train", "validation")
    }
    shape = SequenceShape(encoder.input_channels, encoder.future_channels, sequences.alpha,
                          sequences.alpha)
    hyperparameters = params.train.hyperparameters(name)
    torch.manual_seed(loop.seed)  # parameter initialisation draws from torch's global generator
    model = build_model(name, shape, hyperparameters)
    config = TrainConfig(**{key: value for key, value in loop.model_dump().items()
                            if key not in ("crop", "threads")})
    data_hash = dataset_hash(catalog.LOCK_FILE, catalog.HEIGHTMAPS)
    logged = {"model": name, "delta": delta, "sequences": sequences.model_dump(),
              "condition": condition,
              "loop": loop.model_dump(), "hyperparameters": hyperparameters}
    fingerprint = hashlib.sha256(
        json.dumps({**logged, "data": data_hash}, sort_keys=True).encode()).hexdigest()
    checkpoints = CheckpointFile(catalog.CHECKPOINT(model=name, delta=delta))
    resume = checkpoints.load()
    if resume is not None and resume["extra"].get("fingerprint") != fingerprint:
        print(f"{checkpoints.path}: checkpoint of other params or data, starting afresh",
              file=sys.stderr)
        resume = None
    label = run_label(name, delta)
    parameters = sum(p.numel() for p in model.parameters())

    inputs, sections = declared_lineage("train", params.model_dump(mode="json"),
                                        item={"delta": delta, "model": name})
    run_id = resume["extra"]["mlflow_run_id"] if resume is not None else None
    with stage_run(params.tracking.experiment, label,
                   sections | {"model": name, "delta": delta, "parameters": parameters},
                   inputs, catalog.LOCK_FILE, tags={"model": name, "dataset_dvc_md5": data_hash},
                   resume_run_id=run_id) as active:
        if resume is not None:
            print(f"resuming {label} after epoch {resume['state']['epoch']}", file=sys.stderr)
        progress = Progress(config.max_epochs, f"{label} (epochs)")
        if resume is not None:
            progress.advance(resume["state"]["epoch"])

        def log_epoch(state: TrainState) -> None:
            active.log_metrics({"train_loss": state.train_loss[-1],
                                "validation_loss": state.validation_loss[-1]},
                               step=state.epoch)
            progress.advance()

        state, best = train(
            model, samplers["train"], samplers["validation"], config,
            save=checkpoints.save, resume=resume, on_epoch=log_epoch,
            extra={"fingerprint": fingerprint, "mlflow_run_id": active.run_id},
        )
        model.load_state_dict(best)
        if state.epoch < config.max_epochs:
            progress.finish(f"stopped early after epoch {state.epoch} of {config.max_epochs}: "
                            f"no better validation loss for {config.patience} epochs; best "
                            f"epoch {state.best_epoch + 1} (validation loss "
                            f"{state.best_validation:.4g})")
        summary = {
            "best_epoch": state.best_epoch + 1, "epochs": state.epoch,
            "best_validation_loss": state.best_validation, "parameters": parameters,
        }
        folder = catalog.TRAINED_MODEL(model=name, delta=delta)
        metrics_path = catalog.TRAIN_METRICS(model=name, delta=delta)
        curve_path = catalog.TRAIN_SERIES(model=name, delta=delta)
        with staged_outputs() as outputs:
            save_trained(outputs.path(folder), name, shape, hyperparameters, encoder, best,
                         summary)
            write_json(summary, outputs.path(metrics_path))
            write_csv(outputs.path(curve_path), {"epoch": range(1, state.epoch + 1),
                                                 "train_loss": state.train_loss,
                                                 "validation_loss": state.validation_loss})
        active.log_metrics({"best_validation_loss": state.best_validation,
                            "epochs": state.epoch, "best_epoch": state.best_epoch + 1,
                            "seconds": state.seconds,
                            "sequences_per_second": state.sequences_seen
                            / max(state.seconds, 1e-9)})
        for artifact in ("weights.pt", "model.json"):
            active.log_artifacts([folder / artifact], "best_checkpoint")
        validation = samplers["validation"]
        frames = validation.starts[0] + validation.offsets
        register_forecaster(load_trained(folder), folder,
                            np.asarray(maps.heights[frames[:sequences.alpha]])[None],
                            days_of_year[frames][None])
    checkpoints.remove()


if __name__ == "__main__":
    run(main)
