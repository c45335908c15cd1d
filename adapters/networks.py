"""A stored trained model (`adapters.model_store`) as a forecaster (`NetworkForecaster`)."""

from __future__ import annotations

from pathlib import Path

from adapters.model_store import load_trained
from pasture.forecasting.network import NetworkForecaster


def load_network(folder: Path, **settings: object) -> NetworkForecaster:
    """The trained model in `folder` with `NetworkForecaster`'s `settings` (calibration, MC
    chunk, tiling, kriging)."""
    trained = load_trained(folder)
    return NetworkForecaster(trained.module, trained.encoder, **settings)
