"""One flight's cloud, in the clouds' coordinates, to heightmaps and quality figures: placed in
the plot frame, cut to the plot, heights above the fitted ground, one map per statistic."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pasture.grid import FieldGrid
from pasture.perception.placement import PlotFrame, miss_message
from pasture.perception.processing import (
    Heightmap,
    PlotHeights,
    PointCloudError,
    check_points,
    heightmap,
    plot_heights,
)
from pasture.perception.quality import FlightQuality, QualityGates, flight_quality


@dataclass(frozen=True)
class Flight:
    points: np.ndarray                  # in the plot frame
    plot: PlotHeights
    maps: dict[str, Heightmap]          # by statistic name
    quality: FlightQuality
    failures: list[str]                 # the quality gates it fails


def process_flight(points: np.ndarray, frame: PlotFrame, grid: FieldGrid,
                   statistics: dict[str, str | float], gates: QualityGates, *, fit: str,
                   crop_margin_m: float, ground_sigmas: float | None) -> Flight:
    """Raises `PointCloudError` when the cloud cannot give a map (it misses the plot, the
    ground cannot be fitted, every plot point is ground)."""
    points = check_points(points)
    missed = miss_message(points, frame, grid, crop_margin_m)
    if missed is not None:
        raise PointCloudError(missed)
    local = frame.to_plot(points)
    plot = plot_heights(local, grid, fit=fit, crop_margin_m=crop_margin_m,
                        ground_sigmas=ground_sigmas)
    quality = flight_quality(plot, grid)
    return Flight(local, plot, {name: heightmap(plot, grid, statistic)
                                for name, statistic in statistics.items()},
                  quality, gates.failures(quality))
