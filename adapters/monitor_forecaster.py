"""The monitoring flow's forecaster: the model version that the registry's `monitor.alias`
names, loaded as a `BatchForecaster` with its calibrated spread. Apart from
`adapters.model_registry` so that the stages registering and scoring models do not run the
monitoring code."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from adapters.model_registry import registered_name
from adapters.params import Params
from adapters.tracking import configure_tracking
from pasture.errors import InputError
from pasture.grid import FieldGrid
from pasture.monitoring.nowcast import BatchForecaster, Stride


if TYPE_CHECKING:
    from mlflow.entities.model_registry import ModelVersion


@dataclass(frozen=True)
class RegisteredForecaster:
    forecast: BatchForecaster
    stride: Stride
    model: dict[str, str]             # uri, name, version, field


def aliased_version(params: Params) -> ModelVersion:
    """The registry's model version of stride `monitor.delta` holding `monitor.alias` (the
    newest where several models do); a clear error naming what was looked for without it."""
    import mlflow

    settings = params.monitor
    configure_tracking(params.tracking.experiment)
    client = mlflow.MlflowClient()
    holders = []
    for model in params.train.models:
        name = registered_name(model, settings.delta)
        try:
            holders.append(client.get_model_version_by_alias(name, settings.alias))
        except mlflow.exceptions.MlflowException:
            continue
    if not holders:
        raise InputError(f"models:/pasture-*-delta{settings.delta}@{settings.alias}",
                         f"no registered model of stride {settings.delta} has the alias "
                         f"{settings.alias!r} (tracking store {mlflow.get_tracking_uri()}); "
                         "`dvc repro evaluate` sets `champion`, or set monitor.alias")
    return max(holders, key=lambda v: int(v.version))


def registered_forecaster(params: Params) -> RegisteredForecaster:
    """The aliased model (`aliased_version`) as a `BatchForecaster` with its version's
    calibrated spread (tag `spread_scale`; uncalibrated where `evaluate` has not scored it)."""
    import mlflow

    settings = params.monitor
    version = aliased_version(params)
    uri = f"models:/{version.name}@{settings.alias}"
    model = mlflow.pyfunc.load_model(uri)
    config = model.unwrap_python_model().config
    scale = np.asarray(json.loads(version.tags.get("spread_scale", "null"))
                       or [1.0] * config["alpha"], np.float64)[:, None, None]
    base_seed = settings.seed

    def forecast(inputs_mm: np.ndarray, days_of_year: np.ndarray) -> tuple[np.ndarray,
                                                                         np.ndarray]:
        seed = base_seed + int(np.asarray(days_of_year)[:, 0].sum())    # from the dates only
        out = model.predict({"heights_mm": np.asarray(inputs_mm, np.float64),
                             "days_of_year": np.asarray(days_of_year, np.int64)},
                            params={"samples": settings.mc_samples,
                                    "chunk": settings.mc_samples, "seed": seed})
        return out["mean_mm"], out["std_mm"] * scale

    return RegisteredForecaster(forecast, Stride(config["alpha"], config["delta"]),
                                {"uri": uri, "name": version.name, "version": version.version,
                                 "field": f"{config['rows']}x{config['cols']}"})


def on_grid(forecaster: RegisteredForecaster, grid: FieldGrid) -> RegisteredForecaster:
    """`forecaster`, refused where it forecasts another field size than the pasture's grid."""
    rows, cols = grid.shape
    field_shape = forecaster.model.get("field")
    if field_shape is not None and field_shape != f"{rows}x{cols}":
        raise InputError(forecaster.model["uri"], f"forecasts a {field_shape} field; this "
                         f"pasture's grid is {rows}x{cols} (synthesize.grid)")
    return forecaster
