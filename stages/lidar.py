"""Stage `lidar`: fly the simulated LiDAR over the simulated pasture on consecutive test days.

The pasture (plant positions, yaw, species, blade shapes) is fixed by `lidar.seed`; each day
only scales the plants to that day's noise-free field. Writes one cloud file per day and
`flights.parquet` (file, date, frame, points, seconds, gap fraction, triangles).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd

from pasture.errors import InputError
from pasture.perception.lidar import PaperSensor, RayCaster, fly, gap_fraction, grid_poses
from pasture.perception.pasture import DEFAULT_SPECIES, build_pasture, plant_layout
from stages.common import Progress, run
from stages.io import open_heightmaps, staged_outputs, write_parquet
from stages.params import Params
from stages.pointclouds import write_cloud

HEIGHTMAPS = Path("data/processed/heightmaps")
OUTPUT = Path("data/lidar")


def flight_days(index: pd.DataFrame, start: str, days: int) -> pd.DataFrame:
    """The index rows of `days` consecutive days from MM-DD `start` in the first test year."""
    test = index[index["split"] == "test"]
    if test.empty:
        raise InputError(str(HEIGHTMAPS / "index.parquet"), "no test year to fly over")
    year = int(test["year"].min())
    dates = pd.date_range(f"{year}-{start}", periods=days, freq="D")
    rows = test[pd.to_datetime(test["date"]).isin(dates)]
    site = rows["site"].iloc[0] if len(rows) else None
    rows = rows[rows["site"] == site]
    if len(rows) != days:
        raise InputError(str(HEIGHTMAPS / "index.parquet"),
                         f"lidar window {year}-{start} + {days} days is not inside the test "
                         f"year (found {len(rows)} days)")
    return rows


def main(params: Params) -> None:
    settings = params.lidar
    maps = open_heightmaps(HEIGHTMAPS)
    grid = maps.grid
    extent_x, extent_y = float(grid["extent_x_m"]), float(grid["extent_y_m"])
    days = flight_days(maps.index, settings.window_start, settings.window_days)
    layout = plant_layout(settings.plants, extent_x, extent_y, len(DEFAULT_SPECIES),
                          settings.seed)
    sensor = PaperSensor(**settings.sensor.model_dump())
    poses = grid_poses(sensor, extent_x, extent_y)
    rng = np.random.default_rng(settings.seed)
    rows = []
    progress = Progress(len(days), "lidar (flights)")
    with staged_outputs() as outputs:
        folder = outputs.path(OUTPUT)
        folder.mkdir()
        for day in days.itertuples():
            started = time.perf_counter()
            field_m = np.asarray(maps.truth[int(day.frame)], dtype=np.float64) / 1000.0
            mesh, _ = build_pasture(field_m, extent_x, extent_y, layout,
                                    margin_m=settings.margin_m, tilt_deg=settings.tilt_deg,
                                    seed=settings.seed)
            caster = RayCaster(mesh)
            cloud = fly(caster, sensor, poses, rng)
            seconds = time.perf_counter() - started
            name = f"{pd.Timestamp(day.date).date()}.{settings.format}"
            write_cloud(cloud, folder / name, acquired=pd.Timestamp(day.date).date())
            rows.append({"file": name, "date": pd.Timestamp(day.date), "frame": int(day.frame),
                         "points": len(cloud), "seconds": seconds,
                         "gap_fraction": gap_fraction(caster, extent_x, extent_y),
                         "triangles": len(mesh.triangles)})
            progress.advance()
        write_parquet(pd.DataFrame(rows), folder / "flights.parquet",
                      units={"seconds": "s"})


if __name__ == "__main__":
    run(main)
