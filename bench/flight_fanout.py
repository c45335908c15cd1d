"""The lidar and perceive stages past one core: flights on a process pool, reading ahead.

Simulates `--flights` days of the default 25,000-plant scene (the default sensor) as the lidar
stage does, on one worker and then on `--workers` (ratio against one, in this process), and
reads and processes the written clouds as the perceive stage does, one file after another and
then with `BoundedReader.read_ahead` (the next file read while this one is processed).
Run: `python bench/flight_fanout.py [--flights 4] [--workers 2]`.
"""

from __future__ import annotations

import argparse
import datetime
import tempfile
import time
from pathlib import Path

import numpy as np

from adapters.fanout import map_items
from adapters.params import load_params
from adapters.pointclouds import BoundedReader
from adapters.settings.lidar import build_scene, build_sensor
from adapters.settings.perception import build_perception, build_statistics
from pasture.grid import FieldGrid
from pasture.perception.flight import perceive_flight
from pasture.perception.placement import PlotFrame
from stages.lidar import FlightJob, fly_and_write


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--flights", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    arguments = parser.parse_args()
    params = load_params()
    lidar, perceive = params.lidar, params.perceive
    grid = FieldGrid(50, 50, 10.0, 10.0)
    x = np.linspace(0, 2 * np.pi, grid.rows)[:, None]
    field = 0.13 + 0.02 * np.sin(x) * np.cos(np.linspace(0, 2 * np.pi, grid.cols))[None, :]
    scene = build_scene(lidar, 10.0, 10.0, field)
    sensor = build_sensor(lidar)
    with tempfile.TemporaryDirectory() as scratch:
        seconds = {}
        for workers in (1, arguments.workers):
            folder = Path(scratch) / f"workers{workers}"
            folder.mkdir()
            jobs = [FlightJob(scene, field * (1 + 0.05 * day), sensor, (lidar.seed, day),
                              folder / f"{day}.laz", datetime.date(2020, 6, 1 + day))
                    for day in range(arguments.flights)]
            started = time.perf_counter()
            rows = map_items(fly_and_write, jobs, workers, spawn=True)
            seconds[workers] = time.perf_counter() - started
        points = np.mean([row["points"] for row, _ in rows])
        print(f"lidar: {arguments.flights} flights of {points:,.0f} points: one worker "
              f"{seconds[1]:.1f} s, {arguments.workers} workers {seconds[arguments.workers]:.1f} s"
              f" (ratio {seconds[1] / seconds[arguments.workers]:.2f})")
        paths = sorted(folder.glob("*.laz"))
        method, statistics = build_perception(perceive), build_statistics(perceive)

        def process(cloud) -> None:
            perceive_flight(cloud.points, PlotFrame(0.0, 0.0, 0.0), grid, statistics, method,
                            refuse_failed=False)

        with BoundedReader(perceive.read_timeout_s) as reader:
            reader.read(paths[0], perceive.max_las_scale_m, perceive.max_points)  # worker up
            started = time.perf_counter()
            for path in paths:
                process(reader.read(path, perceive.max_las_scale_m, perceive.max_points))
            one_by_one = time.perf_counter() - started
            started = time.perf_counter()
            for _, cloud in reader.read_ahead(paths, perceive.max_las_scale_m,
                                              perceive.max_points):
                process(cloud)
            ahead = time.perf_counter() - started
        print(f"perceive: {len(paths)} clouds read and processed one after another "
              f"{one_by_one:.1f} s, reading ahead {ahead:.1f} s (ratio {one_by_one / ahead:.2f})")


if __name__ == "__main__":
    main()
