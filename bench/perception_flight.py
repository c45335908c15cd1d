"""Scene build and `paper`-mode flight over the full 25,000-plant 10 m plot.

Prints seconds and peak memory for building the grass mesh and its ray-casting BVH, for the
flight (34 x 34 poses x the default sensor's beams), the canopy gap fraction, and heightmap errors of the
processed cloud per statistic against the field. Baseline in the same process: casting the same
rays at the bare ground plane alone (the cost of the rays without the grass).
Then a `vlp16` flight (pushbroom, lawnmower lanes 1 m apart at 1 m/s) over the same mesh.
Run: `python bench/perception_flight.py`.
"""

from __future__ import annotations

import resource
import time

import numpy as np

from pasture.perception.lidar import (
    PaperSensor,
    RayCaster,
    Vlp16Sensor,
    fly,
    gap_fraction,
    grid_poses,
    lawnmower_path,
    path_length,
)
from adapters.params import Vlp16SensorParams, load_params
from adapters.settings.perception import build_perception
from pasture.grid import FieldGrid
from pasture.perception.pasture import Mesh, build_pasture, plant_layout
from adapters.quiet import native_stdout_silenced
from pasture.perception.processing import heightmap_from_cloud

SETTINGS = build_perception(load_params().perceive)
PROCESSING = {"fit": "least_squares", "crop_margin_m": 1.0, "ground_sigmas": 4.0,  # the paper's
              "bare_sigmas": SETTINGS.bare_sigmas, "cloth": SETTINGS.cloth}


def main() -> None:
    rows = cols = 100
    x = np.linspace(0, 2 * np.pi, rows)[:, None]
    y = np.linspace(0, 2 * np.pi, cols)[None, :]
    field = 0.13 + 0.02 * np.sin(x) * np.cos(y)            # metres, the relief of the GMM maps
    started = time.perf_counter()
    layout = plant_layout(25_000, 10.0, 10.0, 5, seed=1)
    mesh, _ = build_pasture(field, 10.0, 10.0, layout)
    caster = RayCaster(mesh)
    built = time.perf_counter() - started
    sensor = PaperSensor(**load_params().lidar.sensor.model_dump(exclude={"mode"}))
    poses = grid_poses(sensor, 10.0, 10.0)
    started = time.perf_counter()
    cloud = fly(caster, sensor, 10.0, 10.0, np.random.default_rng(0))
    flown = time.perf_counter() - started
    bare = RayCaster(Mesh(mesh.vertices[:4], mesh.triangles[:2], 2))
    started = time.perf_counter()
    fly(bare, sensor, 10.0, 10.0, np.random.default_rng(0))
    baseline = time.perf_counter() - started
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
    print(f"{len(mesh.triangles):,} triangles; build {built:.2f} s; flight of "
          f"{len(poses)} poses, {len(cloud):,} points: {flown:.2f} s "
          f"(bare ground {baseline:.2f} s, ratio {flown / baseline:.1f}); "
          f"build + flight {built + flown:.2f} s; peak RSS {peak_gb:.2f} GB")
    print(f"gap fraction {gap_fraction(caster, 10.0, 10.0):.3f}")
    vlp16 = Vlp16Sensor(**Vlp16SensorParams(mode="vlp16").model_dump(exclude={"mode"}))
    seconds_flown = path_length(lawnmower_path(10.0, 10.0, vlp16.lane_spacing_m,
                                               vlp16.overshoot_m)) / vlp16.speed_m_s
    started = time.perf_counter()
    vlp16_cloud = fly(caster, vlp16, 10.0, 10.0, np.random.default_rng(0))
    print(f"vlp16: {seconds_flown:.0f} s of flight, {seconds_flown * vlp16.points_per_second:,.0f}"
          f" firings x channels, {len(vlp16_cloud):,} returns: "
          f"{time.perf_counter() - started:.2f} s to cast")
    grid = FieldGrid(rows, cols, 10.0, 10.0)
    for statistic in ("max", 99.5, 99.0, 95.0):
        started = time.perf_counter()
        result = heightmap_from_cloud(cloud, grid, statistic, **PROCESSING)
        error = (result.processed_m - field) * 1000
        print(f"paper {statistic!s:>5}: RMSE {np.sqrt(np.mean(error**2)):6.2f} mm, bias "
              f"{error.mean():6.2f} mm, processing {time.perf_counter() - started:.2f} s")
    with native_stdout_silenced():
        cloth = heightmap_from_cloud(cloud, grid, "max", **(PROCESSING | {"fit": "cloth"}))
    error = (cloth.processed_m - field) * 1000
    print(f"paper   max, cloth ground: RMSE {np.sqrt(np.mean(error**2)):6.2f} mm, bias "
          f"{error.mean():6.2f} mm")
    vlp16_map = heightmap_from_cloud(vlp16_cloud, grid, "max", **PROCESSING)
    error = (vlp16_map.processed_m - field) * 1000
    print(f"vlp16   max: RMSE {np.sqrt(np.mean(error**2)):6.2f} mm, bias {error.mean():6.2f} mm")


if __name__ == "__main__":
    main()
