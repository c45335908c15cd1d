"""MC dropout across forecasts: the evaluate stage's forecasts one at a time (the naive way)
against several forecasts in one batch, per model, on the default sizes (params.yaml).

Prints seconds per forecast for batches of 1 (naive) and of `--batches` forecasts, and the
ratio; K passes (`evaluate.mc_samples`) by `evaluate.mc_chunk`, whole field, random weights
(the cost does not depend on them).
Run: `python bench/evaluate_batching.py [--forecasts 8] [--batches 2 4 8] [--size 100]`.
"""

from __future__ import annotations

import argparse
import time

import torch

from adapters.params import load_params
from pasture.prediction.mc_dropout import forecast_field
from pasture.prediction.models import SequenceShape, build_model
from pasture.registry import MODELS


def per_forecast(model, inputs, future, batch: int, samples: int, chunk: int) -> float:
    """Seconds per forecast over all `inputs` (F, ...) in batches of `batch`."""
    started = time.perf_counter()
    for first in range(0, inputs.shape[0], batch):
        forecast_field(model, inputs[first:first + batch], future[first:first + batch],
                       samples, chunk, None, torch.Generator().manual_seed(first))
    return (time.perf_counter() - started) / inputs.shape[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--forecasts", type=int, default=8)
    parser.add_argument("--batches", type=int, nargs="+", default=[2, 4, 8])
    parser.add_argument("--size", type=int, default=100)
    parser.add_argument("--threads", type=int, default=2)
    arguments = parser.parse_args()
    torch.set_num_threads(arguments.threads)
    params = load_params()
    alpha, settings = params.sequences.alpha, params.evaluate
    shape = SequenceShape(2, 1, alpha, alpha)
    inputs = torch.randn(arguments.forecasts, alpha, 2, arguments.size, arguments.size)
    future = torch.randn(arguments.forecasts, alpha, 1)
    for name in MODELS.names():
        torch.manual_seed(0)
        model = build_model(name, shape, params.train.hyperparameters(name))
        naive = per_forecast(model, inputs, future, 1, settings.mc_samples, settings.mc_chunk)
        line = f"{name}: K = {settings.mc_samples}, chunk {settings.mc_chunk}: " \
               f"one at a time {naive:.3f} s per forecast"
        for batch in arguments.batches:
            batched = per_forecast(model, inputs, future, batch, settings.mc_samples,
                                   settings.mc_chunk)
            line += f"; batch {batch} {batched:.3f} s (x{naive / batched:.2f})"
        deterministic = per_forecast(model, inputs, future, 1, 0, 1)
        print(line + f"; deterministic pass {deterministic:.3f} s")


if __name__ == "__main__":
    main()
