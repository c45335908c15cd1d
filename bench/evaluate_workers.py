"""The evaluate stage's model forecasts on worker processes: one process of `--threads` torch
threads (the naive way) against `--workers` processes of one thread each, per model, on the
default sizes (params.yaml).

Prints seconds per forecast both ways and the ratio, for the MC dropout forecast (K passes,
`evaluate.mc_samples` by `evaluate.mc_chunk`) and the deterministic pass; whole field, random
weights and heights (the cost does not depend on them), stored and read back as the stage's
`ForecastJob`s read theirs. Run: `python bench/evaluate_workers.py [--forecasts 24]
[--workers 2] [--size 100]`.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from adapters.fanout import stream_items
from adapters.model_store import ForecastJob, run_forecast_job, save_trained, single_torch_thread
from adapters.params import load_params
from adapters.tables import grid_metadata, write_parquet
from pasture.grid import FieldGrid
from pasture.prediction.registry import MODELS, SequenceShape, build_model
from pasture.prediction.sequences import FeatureEncoder


def write_maps(folder: Path, frames: int, size: int) -> None:
    """A heightmaps folder of random fields, as `synthesize` writes one."""
    folder.mkdir()
    dates = pd.date_range("2020-04-01", periods=frames, freq="D")
    heights = np.random.default_rng(0).uniform(40, 140, (frames, size, size)).astype(np.float32)
    write_parquet(pd.DataFrame({"frame": np.arange(frames), "date": dates, "split": "test",
                                "site": "bench"}), folder / "index.parquet",
                  metadata={"grid": grid_metadata(FieldGrid(size, size, 10.0, 10.0))})
    np.save(folder / "heights.npy", heights)
    np.save(folder / "truth.npy", heights)


def per_forecast(jobs: list[ForecastJob], executor: ProcessPoolExecutor | None) -> float:
    """Seconds per forecast of `jobs`, in this process or on `executor`."""
    started = time.perf_counter()
    for _ in stream_items(run_forecast_job, jobs, executor, ahead=8):
        pass
    return (time.perf_counter() - started) / len(jobs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--forecasts", type=int, default=24)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--size", type=int, default=100)
    arguments = parser.parse_args()
    torch.set_num_threads(arguments.threads)
    params = load_params()
    alpha, settings = params.sequences.alpha, params.evaluate
    shape = SequenceShape(2, 1, alpha, alpha)
    encoder = FeatureEncoder(alpha, 1, 80.0, 40.0, tuple(80.0 for _ in range(365)),
                             "climatology")
    with tempfile.TemporaryDirectory() as scratch:
        maps = Path(scratch) / "maps"
        write_maps(maps, 2 * alpha + arguments.forecasts, arguments.size)
        with ProcessPoolExecutor(arguments.workers, initializer=single_torch_thread) as pool:
            for name in MODELS.names():
                torch.manual_seed(0)
                hyperparameters = params.train.hyperparameters(name)
                model = build_model(name, shape, hyperparameters)
                folder = Path(scratch) / name
                save_trained(folder, name, shape, hyperparameters, encoder, model.state_dict(),
                             {})
                line = f"{name}:"
                for label, samples, chunk in (
                        (f"MC K = {settings.mc_samples}, chunk {settings.mc_chunk}",
                         settings.mc_samples, settings.mc_chunk), ("deterministic", 0, 1)):
                    jobs = [ForecastJob(folder, maps, start, samples, chunk, None, 1)
                            for start in range(arguments.forecasts)]
                    per_forecast(jobs[:2], None)                       # load once, warm up
                    naive = per_forecast(jobs, None)
                    per_forecast(jobs[:2 * arguments.workers], pool)
                    pooled = per_forecast(jobs, pool)
                    line += (f" {label}: one process of {arguments.threads} threads "
                             f"{naive:.3f} s per forecast, {arguments.workers} workers of one "
                             f"thread {pooled:.3f} s (x{naive / pooled:.2f});")
                print(line.rstrip(";"))


if __name__ == "__main__":
    main()
