"""The registered pyfunc forecaster against the project's own module, in one process.

For each model of `train.models` at the default sizes (seeded weights; training does not change
the cost) on a rows x cols field with alpha frames: seconds to export and register it
(`register_forecaster`, a throw-away MLflow store; and the export alone with a free batch
size against the fixed one it uses), to load it with `mlflow.pyfunc.load_model`
(the config only: each exported program loads on its first use, `first_deterministic_s` and
`first_mc<K>_s`, against `eager_load_s`, loading both up front as the pyfunc first did), and
per forecast after that, deterministic and with K MC dropout passes, beside the project's
`NetworkForecaster.forecast` on the same input (ratio = pyfunc / project; the largest difference of
the means, mm). The last line is one JSON object of these figures.
Run: `python bench/pyfunc.py [--samples 10] [--size 100]`.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from adapters.model_registry import EXPORT_BATCH, register_forecaster
from adapters.model_store import load_trained, save_trained
from adapters.params import load_params
from adapters.tracking import configure_tracking
from pasture.forecasting.interface import Inputs
from pasture.forecasting.network import NetworkForecaster
from pasture.prediction.models import SequenceShape, build_model
from pasture.history.crop_prior import CropPrior
from pasture.prediction.sequences import FeatureEncoder


def timed(function):
    started = time.perf_counter()
    value = function()
    return value, time.perf_counter() - started


def export_seconds(module: torch.nn.Module, encoder: FeatureEncoder, heights: np.ndarray,
                   days: np.ndarray) -> tuple[float, float]:
    """Seconds to export the deterministic program with a free batch size (as versions were
    first registered) and for the fixed EXPORT_BATCH rows `register_forecaster` now uses."""
    inputs, future = encoder.encode(heights[:1].repeat(EXPORT_BATCH, axis=0),
                                    days[:1].repeat(EXPORT_BATCH, axis=0))
    module.eval()
    batch = torch.export.Dim("batch", min=1, max=65536)
    pair = (torch.cat([inputs, inputs]), torch.cat([future, future]))
    _, free_s = timed(lambda: torch.export.export(module, pair, strict=False,
                                                  dynamic_shapes=({0: batch}, {0: batch})))
    _, fixed_s = timed(lambda: torch.export.export(module, (inputs, future), strict=False))
    return free_s, fixed_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10)
    parser.add_argument("--size", type=int, default=100)
    parser.add_argument("--threads", type=int, default=2)
    arguments = parser.parse_args()
    torch.set_num_threads(arguments.threads)
    import mlflow

    params = load_params()
    alpha, size, samples = params.sequences.alpha, arguments.size, arguments.samples
    rng = np.random.default_rng(0)
    heights = 80.0 + 30.0 * rng.random((1, alpha, size, size))
    days = np.arange(150, 150 + 2 * alpha)[None]
    climatology = tuple(60.0 + 30.0 * np.sin(np.arange(365) / 58.0))
    prior = None
    if params.sequences.condition == "crop_ensemble":   # 4 members growing 0..60 kg/ha a day
        dry_matter = np.linspace(0.0, 8000.0, 513)
        prior = CropPrior(rng.uniform(0.0, 60.0, (4, 365 + alpha)), (2001, 2002, 2003, 2004),
                          (190,), 1500.0, dry_matter, 25.0 + dry_matter / 40.0)
    encoder = FeatureEncoder(alpha, 1, 80.0, 25.0, climatology, params.sequences.condition,
                             prior)
    shape = SequenceShape(encoder.input_channels, encoder.future_channels, alpha, alpha)
    figures = {}
    with tempfile.TemporaryDirectory() as scratch:
        os.environ["MLFLOW_TRACKING_URI"] = f"sqlite:///{scratch}/mlflow.db"
        os.environ["PASTURE_MLFLOW_ARTIFACT_ROOT"] = f"{scratch}/mlruns"
        configure_tracking("bench-pyfunc")
        for name in params.train.models:
            hyper = params.train.hyperparameters(name)
            torch.manual_seed(0)
            module = build_model(name, shape, hyper)
            folder = Path(scratch) / name
            save_trained(folder, name, shape, hyper, encoder, module.state_dict(), {})
            trained = load_trained(folder)
            export_free_s, export_fixed_s = export_seconds(trained.module, encoder, heights, days)
            with mlflow.start_run():
                (registered, version), export_s = timed(
                    lambda: register_forecaster(trained, folder, heights, days))
            model, load_s = timed(lambda: mlflow.pyfunc.load_model(
                f"models:/{registered}/{version}"))
            inputs = {"heights_mm": heights, "days_of_year": days}
            mc_params = {"samples": samples, "chunk": params.evaluate.mc_chunk}
            _, first_plain_s = timed(lambda: model.predict(inputs, params={"samples": 0}))
            _, first_mc_s = timed(lambda: model.predict(inputs, params=mc_params))
            _, eager_s = timed(lambda: [torch.export.load(path).module() for path in
                                        model.unwrap_python_model().files.values()])
            plain, plain_s = timed(lambda: model.predict(inputs, params={"samples": 0}))
            mc, mc_s = timed(lambda: model.predict(inputs, params=mc_params))
            network = NetworkForecaster(trained.module, encoder, chunk=params.evaluate.mc_chunk)
            inputs_here = Inputs(heights[0], days[0], 1.0)
            own, own_plain_s = timed(lambda: network.forecast(inputs_here, 0, 0).mean_mm)
            _, own_mc_s = timed(lambda: network.forecast(inputs_here, samples, 0))
            figures[name] = {
                "register_s": round(export_s, 2), "load_s": round(load_s, 2),
                "export_free_batch_s": round(export_free_s, 2),
                "export_fixed_batch_s": round(export_fixed_s, 2),
                "export_ratio": round(export_free_s / export_fixed_s, 2),
                "first_deterministic_s": round(first_plain_s, 2),
                f"first_mc{samples}_s": round(first_mc_s, 2), "eager_load_s": round(eager_s, 2),
                "deterministic_s": round(plain_s, 3), "project_deterministic_s":
                round(own_plain_s, 3), "deterministic_ratio": round(plain_s / own_plain_s, 2),
                f"mc{samples}_s": round(mc_s, 3), f"project_mc{samples}_s": round(own_mc_s, 3),
                "mc_ratio": round(mc_s / own_mc_s, 2),
                "max_mean_difference_mm": float(np.abs(plain["mean_mm"][0] - own).max())}
            print(f"{name}: register {export_s:.1f} s, load {load_s:.2f} s (both programs "
                  f"up front: {eager_s:.1f} s; first deterministic forecast {first_plain_s:.1f} "
                  f"s, first MC {first_mc_s:.1f} s)")
            print(f"{name}: export with a free batch size {export_free_s:.1f} s, with the "
                  f"fixed one registered {export_fixed_s:.1f} s "
                  f"(x{export_free_s / export_fixed_s:.2f})")
            print(f"{name}: deterministic "
                  f"{plain_s:.3f} s (project {own_plain_s:.3f} s, x{plain_s / own_plain_s:.2f});"
                  f" K={samples} {mc_s:.2f} s (project {own_mc_s:.2f} s, "
                  f"x{mc_s / own_mc_s:.2f})")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
