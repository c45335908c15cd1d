"""Quality gates of one flight: is its heightmap worth keeping? Each figure says something a
wrong map would show (a tilted or ill-conditioned ground fit, a ground the cloud has no
perimeter for, a plot cut away as ground, a bare plot, a sparse cloud, a hole too large to
fill, a rough ground), and each has a threshold in params. Every reason to refuse a flight
that still gives a map is one of these gates, so `on_bad_flight: flag` can keep it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from pasture.grid import FieldGrid
from pasture.perception.processing import PlotHeights, robust_std


@dataclass(frozen=True)
class FlightQuality:
    tilt_deg: float                 # of the fitted ground
    perimeter_points: int           # points in the margin around the plot
    perimeter_spread: float         # smallest principal std of the perimeter xy / the plot's
    kept_share: float               # plot points kept after the ground cut
    bare_share: float               # map cells read as bare ground
    occupied_share: float           # map cells with at least one return, before filling
    largest_gap_m: float            # widest patch of cells without returns (filled)
    ground_residual_mm: float       # robust spread of perimeter heights about the ground
    ground_noise_mm: float          # the noise the ground cut and `max_denoised` scale by


@dataclass(frozen=True)
class QualityGates:
    max_tilt_deg: float
    min_perimeter_points: int
    min_perimeter_spread: float
    min_kept_share: float
    max_bare_share: float
    min_occupied_share: float
    max_gap_m: float
    max_ground_residual_mm: float

    def failures(self, quality: FlightQuality) -> list[str]:
        """What is wrong with a flight, one phrase per failed gate naming its figure and its
        setting (empty: it passes)."""
        checks = [
            (quality.tilt_deg > self.max_tilt_deg,
             f"ground tilt {quality.tilt_deg:.1f} deg > {self.max_tilt_deg:g} (max_tilt_deg)"),
            (quality.perimeter_points < self.min_perimeter_points,
             f"perimeter points {quality.perimeter_points} < {self.min_perimeter_points} "
             "(min_perimeter_points: fly the mowed ring around the plot)"),
            (quality.perimeter_spread < self.min_perimeter_spread,
             f"perimeter spread {quality.perimeter_spread:.2f} < {self.min_perimeter_spread:g} "
             "(min_perimeter_spread: the ground points nearly lie on a line)"),
            (quality.kept_share < self.min_kept_share,
             f"kept share {quality.kept_share:.3f} < {self.min_kept_share:g} (min_kept_share)"),
            (quality.bare_share > self.max_bare_share,
             f"bare cells {quality.bare_share:.2f} > {self.max_bare_share:g} (max_bare_share: "
             "the plot is bare, or perceive.ground_sigmas is too high)"),
            (quality.occupied_share < self.min_occupied_share,
             f"occupied cells {quality.occupied_share:.2f} < {self.min_occupied_share:g} "
             "(min_occupied_share)"),
            (quality.largest_gap_m > self.max_gap_m,
             f"largest gap {quality.largest_gap_m:.2f} m > {self.max_gap_m:g} (max_gap_m: "
             "cells without returns are filled only across smaller gaps)"),
            (quality.ground_residual_mm > self.max_ground_residual_mm,
             f"ground residual {quality.ground_residual_mm:.1f} mm > "
             f"{self.max_ground_residual_mm:g} (max_ground_residual_mm)"),
        ]
        return [message for failed, message in checks if failed]


def largest_gap_m(empty: np.ndarray, cell_m: float) -> float:
    """The width of the widest patch of empty cells (exact for an odd number of cells across):
    a patch w cells across has its centre (w + 1) / 2 cells from the nearest cell with
    returns. 0 without empty cells."""
    if not empty.any():
        return 0.0
    return float((2 * ndimage.distance_transform_edt(empty).max() - 1) * cell_m)


def flight_quality(plot: PlotHeights, grid: FieldGrid) -> FlightQuality:
    """The gates' figures for one flight's plot heights."""
    perimeter = len(plot.perimeter_xy)
    if perimeter >= 3:
        centred = plot.perimeter_xy - plot.perimeter_xy.mean(axis=0)
        smallest = float(np.linalg.svd(centred, compute_uv=False)[-1] / np.sqrt(perimeter))
    else:
        smallest = 0.0
    plot_std = min(grid.extent_x_m, grid.extent_y_m) / np.sqrt(12)   # uniform over the plot
    empty = plot.returns == 0
    return FlightQuality(
        tilt_deg=float(plot.ground.tilt_deg),
        perimeter_points=perimeter,
        perimeter_spread=smallest / plot_std,
        kept_share=len(plot.heights_m) / plot.plot_points,
        bare_share=float(plot.bare.mean()),
        occupied_share=float(1 - empty.mean()),
        largest_gap_m=largest_gap_m(empty, min(grid.cell_size_m)),
        ground_residual_mm=1000 * robust_std(plot.perimeter_heights_m),
        ground_noise_mm=1000 * plot.ground_noise_m,
    )
