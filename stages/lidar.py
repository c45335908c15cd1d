"""Stage `lidar`: fly the simulated LiDAR over the simulated pasture on test-year days.

The days flown are the alpha input days of one forecast per stride in `lidar.deltas`, all ending
on `lidar.origin` (for alpha = 15: every 4th day over 57 days, as the paper's worlds, and the
15 consecutive days before the origin the paper could not afford). The pasture (plant positions,
yaw, species, blade shapes, and blade widths calibrated to `lidar.gap_fraction` on the origin
day) is fixed by `lidar.seed`; each day only scales the plants to that day's noise-free field.
Writes one cloud file per day and `flights.parquet` (file, date, frame, points, gap fraction,
triangles); flight times go to the log and MLflow.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from datetime import date
from pathlib import Path

import numpy as np
import pandas as pd

from adapters import catalog
from adapters.fanout import map_items
from adapters.params import Params
from adapters.pointclouds import write_cloud
from adapters.stage import Progress, run
from adapters.settings.lidar import build_scene, build_sensor
from adapters.tables import open_heightmaps, staged_outputs, write_parquet
from adapters.tracking import StageRun
from pasture.errors import InputError
from pasture.perception.lidar import Sensor
from pasture.perception.simulation import SimulatedPasture


def flight_days(index: pd.DataFrame, origin: str, deltas: list[int], alpha: int) -> pd.DataFrame:
    """The index rows of the days flown, in date order: for each delta, the alpha input days of
    the forecast whose last input day is MM-DD `origin` of the first test year."""
    test = index[index["split"] == "test"]
    if test.empty:
        raise InputError(str(catalog.HEIGHTMAPS / "index.parquet"), "no test year to fly over")
    year = int(test["year"].min())
    last = pd.Timestamp(f"{year}-{origin}")
    dates = sorted({last - pd.Timedelta(days=int(delta * k)) for delta in deltas
                    for k in range(alpha)})
    site = test["site"].iloc[0]
    rows = test[(test["site"] == site) & pd.to_datetime(test["date"]).isin(dates)]
    if len(rows) != len(dates):
        raise InputError(str(catalog.HEIGHTMAPS / "index.parquet"),
                         f"lidar flights for deltas {deltas} ending {last.date()} reach back to "
                         f"{min(dates).date()}, outside the test year {year}: move "
                         "lidar.origin later")
    return rows.sort_values("date")


@dataclass(frozen=True)
class FlightJob:
    """One flight for a worker process: its own generator (seeded by the day) keeps the clouds
    the same whatever the number of workers."""
    scene: SimulatedPasture
    field_m: np.ndarray
    sensor: Sensor
    seed: tuple[int, int]
    path: Path
    acquired: date


def fly_and_write(job: FlightJob) -> tuple[dict[str, object], float]:
    """Fly the day, write its cloud; the flight's table row and the seconds the flight took."""
    started = time.perf_counter()
    flown = job.scene.fly(job.field_m, job.sensor, np.random.default_rng(job.seed))
    seconds = time.perf_counter() - started
    write_cloud(flown.points, job.path, acquired=job.acquired)
    return {"points": len(flown.points), "gap_fraction": flown.gap_fraction,
            "triangles": flown.triangles}, seconds


def main(params: Params, tracked: StageRun) -> None:
    settings = params.lidar
    maps = open_heightmaps(catalog.HEIGHTMAPS)
    days = flight_days(maps.index, settings.origin, settings.deltas, params.sequences.alpha)
    sensor = build_sensor(settings)

    def field_of(frame: int) -> np.ndarray:
        return np.asarray(maps.truth[frame], dtype=np.float64) / 1000.0

    scene = build_scene(settings, maps.grid.extent_x_m, maps.grid.extent_y_m,
                        field_of(int(days["frame"].iloc[-1])))
    progress = Progress(len(days), "lidar (flights)")
    with staged_outputs() as outputs:
        folder = outputs.path(catalog.LIDAR)
        folder.mkdir()
        jobs = [FlightJob(scene, field_of(int(day.frame)), sensor,
                          (settings.seed, int(day.frame)),
                          folder / f"{pd.Timestamp(day.date).date()}.{settings.format}",
                          pd.Timestamp(day.date).date())
                for day in days.itertuples()]
        flown = map_items(fly_and_write, jobs, settings.workers, done=progress.advance,
                          spawn=True)   # the calibration above ran open3d here
        seconds = [seconds for _, seconds in flown]
        rows = [{"file": job.path.name, "date": pd.Timestamp(day.date), "frame": int(day.frame)}
                | row for job, day, (row, _) in zip(jobs, days.itertuples(), flown, strict=True)]
        write_parquet(pd.DataFrame(rows), folder / catalog.FLIGHTS_TABLE)
    print(f"lidar: {len(rows)} flights, {np.mean(seconds):.2f} s each", file=sys.stderr)
    tracked.log_metrics({"flights": len(rows), "seconds_per_flight": float(np.mean(seconds)),
                         "points_per_flight": float(np.mean([r["points"] for r in rows]))})


if __name__ == "__main__":
    run(main, tracked="lidar")
