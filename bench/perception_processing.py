"""Point-cloud processing speed: 5 M points of a 10 m plot to a filtered 100 x 100 heightmap.

Prints seconds for the whole processing (crop, perimeter plane fit, heights, per-cell 99th
percentile, fill, 3 x 3 median + mean) and, as the baseline in the same process, one `np.sort`
of the same number of values (the ordering any per-cell percentile cannot avoid). Then the same
with the cloth simulation filter's ground surface (`fit="cloth"`) instead of the plane.
Run: `python bench/perception_processing.py [--points 5000000]`.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from adapters.params import load_params
from adapters.settings.perception import build_perception
from pasture.grid import FieldGrid
from adapters.quiet import native_stdout_silenced
from pasture.perception.processing import heightmap, heightmap_from_cloud, plot_heights

SETTINGS = build_perception(load_params().perceive)
PROCESSING = {"fit": "least_squares", "crop_margin_m": 1.0, "ground_sigmas": 4.0,  # the paper's
              "bare_sigmas": SETTINGS.bare_sigmas, "cloth": SETTINGS.cloth}


def synthetic_cloud(n: int, rng: np.random.Generator) -> np.ndarray:
    """Canopy points over the plot (heights 0.05-0.25 m) and mowed ground around it."""
    xy = rng.uniform(-1.0, 11.0, (n, 2))
    inside = (xy >= 0).all(axis=1) & (xy < 10).all(axis=1)
    canopy = 0.15 + 0.05 * np.sin(xy[:, 0]) * np.cos(xy[:, 1])
    z = np.where(inside & (rng.random(n) < 0.8), canopy * rng.random(n) ** 0.3, 0.0)
    return np.column_stack([xy, z + rng.normal(0, 0.004, n)])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=5_000_000)
    arguments = parser.parse_args()
    cloud = synthetic_cloud(arguments.points, np.random.default_rng(0))
    grid = FieldGrid(100, 100, 10.0, 10.0)
    started = time.perf_counter()
    plot = plot_heights(cloud, grid, **PROCESSING)
    result = heightmap(plot, grid, 99.0)
    processing = time.perf_counter() - started
    started = time.perf_counter()
    np.sort(cloud[:, 2])
    baseline = time.perf_counter() - started
    print(f"{arguments.points:,} points -> {grid.rows} x {grid.cols} heightmap "
          f"(99th percentile, filled, median + mean)")
    print(f"processing: {processing:6.2f} s   np.sort baseline: {baseline:6.2f} s   "
          f"ratio {processing / baseline:5.1f}")
    print(f"plane tilt {plot.ground.tilt_deg:.4f} deg, ground noise "
          f"{plot.ground_noise_m * 1000:.2f} mm, mean map height "
          f"{result.processed_m.mean() * 1000:.1f} mm")
    started = time.perf_counter()
    with native_stdout_silenced():
        cloth = heightmap_from_cloud(cloud, grid, 99.0, **(PROCESSING | {"fit": "cloth"}))
    seconds = time.perf_counter() - started
    difference = np.abs(cloth.processed_m - result.processed_m).max() * 1000
    print(f"cloth ground: {seconds:6.2f} s (ratio {seconds / processing:4.1f} to the plane), "
          f"max map difference to the plane's {difference:.2f} mm on this flat ground")


if __name__ == "__main__":
    main()
