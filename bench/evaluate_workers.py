"""The evaluate stage's model forecasts on worker processes: one process of `--threads` torch
threads (the naive way) against `--workers` processes of one thread each, per trained model,
on the test starts the stage forecasts from (after `dvc repro train`).

Prints seconds per forecast both ways and the ratio, for the MC dropout forecast (K passes,
`evaluate.mc_samples` by `evaluate.mc_chunk`) and the deterministic pass, each forecast a
`ForecastJob` as the stage runs it. Run: `python bench/evaluate_workers.py [--forecasts 24]
[--workers 2] [--delta 1]`.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import torch

from adapters import catalog
from adapters.fanout import stream_items
from adapters.forecast_jobs import ForecastJob, run_forecast_job
from adapters.model_store import single_torch_thread
from adapters.params import load_params
from adapters.tables import open_heightmaps
from pasture.prediction.sequences import sequence_starts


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
    parser.add_argument("--delta", type=int, default=1)
    arguments = parser.parse_args()
    torch.set_num_threads(arguments.threads)
    params = load_params()
    settings = params.evaluate
    index = open_heightmaps(catalog.HEIGHTMAPS).index
    starts = sequence_starts(index, "test", params.sequences.alpha, arguments.delta)[
        ::settings.forecast_every_days][:arguments.forecasts]
    with ProcessPoolExecutor(arguments.workers, initializer=single_torch_thread) as pool:
        for name in params.train.models:
            folder = catalog.TRAINED_MODEL(model=name, delta=arguments.delta)
            line = f"{name} delta {arguments.delta}:"
            for label, samples, chunk in (
                    (f"MC K = {settings.mc_samples}, chunk {settings.mc_chunk}",
                     settings.mc_samples, settings.mc_chunk), ("deterministic", 0, 1)):
                jobs = [ForecastJob(folder, catalog.HEIGHTMAPS, int(start), samples, chunk,
                                    None, settings.seed) for start in starts]
                per_forecast(jobs[:2], None)                           # load once, warm up
                naive = per_forecast(jobs, None)
                per_forecast(jobs[:2 * arguments.workers], pool)
                pooled = per_forecast(jobs, pool)
                line += (f" {label}: one process of {arguments.threads} threads {naive:.3f} s "
                         f"per forecast, {arguments.workers} workers of one thread "
                         f"{pooled:.3f} s (x{naive / pooled:.2f});")
            print(line.rstrip(";"))


if __name__ == "__main__":
    main()
