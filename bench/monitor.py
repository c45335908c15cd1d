"""A morning of the monitoring flow at the paper's size, in one process: one new flight of a
simulated 10 m x 10 m pasture (25,000 plants, the paper's sensor: about 4.7 M points) taken to
the next forecast and mission.

A seeded SimVP of the default sizes is registered as `champion` of stride 1 in a throw-away
MLflow store; the pasture first ingests `--history` mornings of one flight each, then the
measured morning: seconds per step (ingest with perception, assimilate, forecast, plan, export,
publish) and in all, against the 60 s target. Baseline in the same process: what re-running
the batch way costs each morning (perceiving every flight of the season so far, then the
forecast), against the flow's incremental ingest. The last line is one JSON object.
Run: `python bench/monitor.py [--history 3]`.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from adapters import catalog
from adapters.model_registry import register_forecaster
from adapters.model_store import load_trained, save_trained
from adapters.monitor_store import MonitorStore
from adapters.params import load_params
from adapters.pointclouds import read_cloud, write_cloud
from adapters.tracking import configure_tracking
from adapters.settings.lidar import build_scene, build_sensor
from adapters.settings.perception import build_perception
from flows.monitor import STEPS, MonitorRun
from pasture.perception.flight import perceive_flight
from pasture.perception.placement import PlotFrame
from pasture.prediction.models import SequenceShape, build_model
from pasture.prediction.sequences import FeatureEncoder

FIRST = datetime.date(2020, 6, 1)


def field_m(day: int, rows: int, cols: int) -> np.ndarray:
    x = np.linspace(0, np.pi, rows)[:, None]
    y = np.linspace(0, np.pi, cols)[None, :]
    return (0.12 + 0.03 * np.sin(x) * np.cos(y) + 0.002 * day)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--history", type=int, default=3, help="mornings ingested before")
    args = parser.parse_args()
    params = load_params()
    grid, alpha = params.synthesize.grid, params.sequences.alpha
    torch.set_num_threads(params.train.loop.threads)
    scratch = Path(tempfile.mkdtemp(prefix="bench-monitor-"))
    os.environ["MLFLOW_TRACKING_URI"] = f"sqlite:///{scratch}/mlflow.db"
    os.environ["PASTURE_MLFLOW_ARTIFACT_ROOT"] = str(scratch / "mlruns")
    configure_tracking(params.tracking.experiment)
    import mlflow

    climatology = tuple(120.0 + 30.0 * np.sin(np.arange(365) / 58.0))
    encoder = FeatureEncoder(alpha, 1, 120.0, 25.0, climatology, "climatology")
    shape = SequenceShape(encoder.input_channels, encoder.future_channels, alpha, alpha)
    hyperparameters = params.train.simvp.model_dump(exclude={"loop"})
    torch.manual_seed(0)
    module = build_model("simvp", shape, hyperparameters)
    folder = scratch / "simvp-delta1"
    save_trained(folder, "simvp", shape, hyperparameters, encoder, module.state_dict(), {})
    example = np.full((1, alpha, grid.rows, grid.cols), 120.0)
    with mlflow.start_run():
        name, version = register_forecaster(load_trained(folder), folder, example,
                                            np.arange(150, 150 + 2 * alpha)[None])
    mlflow.MlflowClient().set_registered_model_alias(name, "champion", version)

    scene = build_scene(params.lidar, grid.extent_x_m, grid.extent_y_m,
                        field_m(0, grid.rows, grid.cols))
    sensor = build_sensor(params.lidar)
    flights = scratch / "flights"
    flights.mkdir()
    paths, points = [], 0
    for morning in range(args.history + 1):
        day = FIRST + datetime.timedelta(days=3 * morning)
        flown = scene.fly(field_m(3 * morning, grid.rows, grid.cols), sensor,
                          np.random.default_rng(morning))
        paths.append(flights / f"{day.isoformat()}.laz")
        write_cloud(flown.points, paths[-1], acquired=day)
        points = len(flown.points)

    pasture = scratch / "monitor" / "bench"
    inbox = pasture / catalog.MONITOR_INBOX
    inbox.mkdir(parents=True)
    seconds: dict[str, float] = {}
    for morning, path in enumerate(paths):
        (inbox / path.name).write_bytes(path.read_bytes())
        day = FIRST + datetime.timedelta(days=3 * morning)
        with MonitorStore.open(pasture) as store:
            run = MonitorRun("bench", day, params, Path("."), store, inbox, log=lambda _: None)
            started = time.perf_counter()
            for step in STEPS:
                began = time.perf_counter()
                getattr(run, step)(False) if step == "publish" else getattr(run, step)()
                if morning == len(paths) - 1:
                    seconds[step] = time.perf_counter() - began
            if morning == 0:
                cold = time.perf_counter() - started
    total = sum(seconds.values())

    settings = params.perceive
    started = time.perf_counter()
    for path in paths:                      # the batch way: every flight again each morning
        cloud = read_cloud(path, settings.max_las_scale_m, settings.max_points)
        perceive_flight(cloud.points, PlotFrame(0.0, 0.0, 0.0), run.grid, {"p99.5": 99.5},
                        build_perception(settings), refuse_failed=False)
    batch = time.perf_counter() - started + seconds["forecast"]
    for step, value in seconds.items():
        print(f"{step:11s} {value:7.2f} s")
    print(f"morning run {total:7.2f} s (target 60 s: {total / 60:.2f} of it); first morning "
          f"(model loaded) {cold:.2f} s; {points / 1e6:.2f} M points")
    print(f"batch way   {batch:7.2f} s (perceive all {len(paths)} flights + forecast): "
          f"{batch / (seconds['ingest'] + seconds['forecast']):.2f}x the flow's ingest + "
          "forecast")
    print(json.dumps({"points": points, "steps_s": {k: round(v, 3) for k, v in
                                                     seconds.items()},
                      "morning_s": round(total, 3), "first_morning_s": round(cold, 3),
                      "batch_way_s": round(batch, 3), "flights": len(paths)}))


if __name__ == "__main__":
    main()
