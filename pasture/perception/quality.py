"""Quality gates of one flight: is its heightmap worth keeping? Each figure says something a
wrong map would show (a tilted or ill-conditioned ground fit, a plot cut away as ground, a
sparse cloud, a rough ground), and each has a threshold in params."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pasture.grid import FieldGrid
from pasture.perception.processing import PlotHeights


@dataclass(frozen=True)
class FlightQuality:
    tilt_deg: float                 # of the fitted ground
    perimeter_spread: float         # smallest principal std of the perimeter xy / the plot's
    kept_share: float               # plot points kept after the ground cut
    occupied_share: float           # map cells with at least one kept point, before filling
    ground_residual_mm: float       # robust spread of perimeter heights about the ground


@dataclass(frozen=True)
class QualityGates:
    max_tilt_deg: float
    min_perimeter_spread: float
    min_kept_share: float
    min_occupied_share: float
    max_ground_residual_mm: float

    def failures(self, quality: FlightQuality) -> list[str]:
        """What is wrong with a flight, one phrase per failed gate (empty: it passes)."""
        checks = [
            (quality.tilt_deg > self.max_tilt_deg,
             f"ground tilt {quality.tilt_deg:.1f} deg > {self.max_tilt_deg:g}"),
            (quality.perimeter_spread < self.min_perimeter_spread,
             f"perimeter spread {quality.perimeter_spread:.2f} < {self.min_perimeter_spread:g} "
             "(the ground points nearly lie on a line)"),
            (quality.kept_share < self.min_kept_share,
             f"kept share {quality.kept_share:.3f} < {self.min_kept_share:g}"),
            (quality.occupied_share < self.min_occupied_share,
             f"occupied cells {quality.occupied_share:.2f} < {self.min_occupied_share:g}"),
            (quality.ground_residual_mm > self.max_ground_residual_mm,
             f"ground residual {quality.ground_residual_mm:.1f} mm > "
             f"{self.max_ground_residual_mm:g}"),
        ]
        return [message for failed, message in checks if failed]


def robust_std(values: np.ndarray) -> float:
    """1.4826 x the median absolute deviation: the std of the bulk of the values (exact for a
    normal sample), blind to the canopy that overhangs the perimeter as the grass grows (which
    inflates the plain std several-fold) but not to a ground the fit misses."""
    return float(1.4826 * np.median(np.abs(values - np.median(values))))


def flight_quality(plot: PlotHeights, grid: FieldGrid) -> FlightQuality:
    """The gates' figures for one flight's plot heights."""
    centred = plot.perimeter_xy - plot.perimeter_xy.mean(axis=0)
    smallest = float(np.linalg.svd(centred, compute_uv=False)[-1] / np.sqrt(len(centred)))
    plot_std = min(grid.extent_x_m, grid.extent_y_m) / np.sqrt(12)   # uniform over the plot
    return FlightQuality(
        tilt_deg=float(plot.ground.tilt_deg),
        perimeter_spread=smallest / plot_std,
        kept_share=len(plot.heights_m) / plot.plot_points,
        occupied_share=np.unique(plot.cells).size / (grid.rows * grid.cols),
        ground_residual_mm=1000 * robust_std(plot.perimeter_heights_m),
    )
