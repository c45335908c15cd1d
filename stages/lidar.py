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

import numpy as np
import pandas as pd

from adapters import catalog
from adapters.params import Params
from adapters.pointclouds import write_cloud
from adapters.stage import Progress, run
from adapters.tables import open_heightmaps, staged_outputs, write_parquet
from adapters.tracking import StageRun
from pasture.errors import InputError
from pasture.perception.lidar import get_sensor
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


def main(params: Params, tracked: StageRun) -> None:
    settings = params.lidar
    maps = open_heightmaps(catalog.HEIGHTMAPS)
    extent_x, extent_y = maps.grid.extent_x_m, maps.grid.extent_y_m
    days = flight_days(maps.index, settings.origin, settings.deltas, params.sequences.alpha)
    sensor_settings = settings.sensor.model_dump(exclude={"mode"})
    sensor = get_sensor(settings.sensor.mode)(**sensor_settings)

    def field_of(frame: int) -> np.ndarray:
        return np.asarray(maps.truth[frame], dtype=np.float64) / 1000.0

    try:
        scene = SimulatedPasture.build(
            settings.plants, extent_x, extent_y, settings.seed, settings.ring, settings.margin_m,
            settings.tilt_deg, settings.ring_height_m, settings.gap_fraction,
            field_of(int(days["frame"].iloc[-1])))
    except ValueError as exc:
        raise InputError("params.yaml", f"lidar.gap_fraction: {exc}") from None
    rng = np.random.default_rng(settings.seed)
    rows, seconds = [], []
    progress = Progress(len(days), "lidar (flights)")
    with staged_outputs() as outputs:
        folder = outputs.path(catalog.LIDAR)
        folder.mkdir()
        for day in days.itertuples():
            started = time.perf_counter()
            flown = scene.fly(field_of(int(day.frame)), sensor, rng)
            cloud = flown.points
            seconds.append(time.perf_counter() - started)
            name = f"{pd.Timestamp(day.date).date()}.{settings.format}"
            write_cloud(cloud, folder / name, acquired=pd.Timestamp(day.date).date())
            rows.append({"file": name, "date": pd.Timestamp(day.date), "frame": int(day.frame),
                         "points": len(cloud), "gap_fraction": flown.gap_fraction,
                         "triangles": flown.triangles})
            progress.advance()
        write_parquet(pd.DataFrame(rows), folder / catalog.FLIGHTS_TABLE)
    print(f"lidar: {len(rows)} flights, {np.mean(seconds):.2f} s each", file=sys.stderr)
    tracked.log_metrics({"flights": len(rows), "seconds_per_flight": float(np.mean(seconds)),
                         "points_per_flight": float(np.mean([r["points"] for r in rows]))})


if __name__ == "__main__":
    run(main, tracked="lidar")
