"""Where the plot lies in a flight's coordinates: a corner and a rotation, so clouds in map
coordinates (UTM, a national grid) are processed in the plot's own frame, and heightmaps and
plans are put back on the map.

The plot frame: x along the map rows, y along the columns, in metres from the plot corner
(`pasture.grid.FieldGrid`). A cloud point p maps to R(-rotation) (p - origin); z is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pasture.grid import FieldGrid


class PlacementError(ValueError):
    """A plot outline that is not the grid's rectangle."""


@dataclass(frozen=True)
class PlotFrame:
    """The plot corner (`origin_x`, `origin_y`, cloud coordinates, metres) and the angle of the
    plot's x axis, counter-clockwise from the cloud's x axis (degrees)."""

    origin_x: float
    origin_y: float
    rotation_deg: float

    @property
    def _cos_sin(self) -> tuple[float, float]:
        angle = np.radians(self.rotation_deg)
        return float(np.cos(angle)), float(np.sin(angle))

    def to_plot(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) cloud coordinates to the plot frame (a new array)."""
        c, s = self._cos_sin
        dx = points[:, 0] - self.origin_x
        dy = points[:, 1] - self.origin_y
        return np.column_stack([c * dx + s * dy, -s * dx + c * dy, points[:, 2]])

    def to_cloud(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) plot-frame x, y to cloud coordinates."""
        c, s = self._cos_sin
        xy = np.asarray(xy, np.float64)
        return np.column_stack([self.origin_x + c * xy[:, 0] - s * xy[:, 1],
                                self.origin_y + s * xy[:, 0] + c * xy[:, 1]])

    def corners(self, grid: FieldGrid, margin_m: float = 0.0) -> np.ndarray:
        """The plot's four corners (with `margin_m` around it) in cloud coordinates,
        counter-clockwise from the origin corner."""
        lo_x, lo_y = grid.origin_x_m - margin_m, grid.origin_y_m - margin_m
        hi_x = grid.origin_x_m + grid.extent_x_m + margin_m
        hi_y = grid.origin_y_m + grid.extent_y_m + margin_m
        return self.to_cloud(np.array([[lo_x, lo_y], [hi_x, lo_y], [hi_x, hi_y], [lo_x, hi_y]]))

    def raster_transform(self, grid: FieldGrid) -> tuple[float, float, float, float, float, float]:
        """GDAL-order affine (a, b, c, d, e, f: x = a col + b row + c, y = d col + e row + f)
        of `raster_view(grid, map)`: north-up when the rotation is 0."""
        c, s = self._cos_sin
        cx, cy = grid.extent_x_m / grid.rows, grid.extent_y_m / grid.cols
        top = grid.origin_y_m + grid.extent_y_m
        x0, y0 = self.to_cloud(np.array([[grid.origin_x_m, top]]))[0]
        return (c * cx, s * cy, float(x0), s * cx, -c * cy, float(y0))

    @classmethod
    def from_outline(cls, corners: np.ndarray, grid: FieldGrid,
                     tolerance: float = 0.02) -> PlotFrame:
        """The frame of a rectangular outline whose first corner is the plot origin and whose
        corners run counter-clockwise (RFC 7946's exterior ring order): the first edge is the
        plot's x axis. Its sides must match the grid's extents within `tolerance` (relative)
        and meet at a right angle within 1 degree."""
        corners = np.asarray(corners, np.float64)
        if len(corners) > 4 and np.allclose(corners[0], corners[-1]):
            corners = corners[:-1]
        if corners.shape != (4, 2):
            raise PlacementError(f"the plot outline needs 4 corners, got {len(corners)}")
        x_edge, y_edge = corners[1] - corners[0], corners[3] - corners[0]
        cross = x_edge[0] * y_edge[1] - x_edge[1] * y_edge[0]
        if cross <= 0:
            raise PlacementError("the plot outline runs clockwise; list its corners "
                                 "counter-clockwise from the plot origin (RFC 7946)")
        lengths = np.hypot(*x_edge), np.hypot(*y_edge)
        expected = grid.extent_x_m, grid.extent_y_m
        for axis, length, want in zip("xy", lengths, expected, strict=True):
            if abs(length - want) > tolerance * want:
                raise PlacementError(f"the outline's {axis} side is {length:.3f} m; the field "
                                     f"grid's is {want:g} m")
        angle = np.degrees(np.arccos(np.clip(x_edge @ y_edge / (lengths[0] * lengths[1]),
                                             -1, 1)))
        if abs(angle - 90) > 1:
            raise PlacementError(f"the outline's sides meet at {angle:.1f} degrees, not 90")
        rotation = float(np.degrees(np.arctan2(x_edge[1], x_edge[0])))
        unplaced = cls(0.0, 0.0, rotation).to_cloud(np.array([[grid.origin_x_m,
                                                               grid.origin_y_m]]))[0]
        origin = corners[0] - unplaced
        return cls(float(origin[0]), float(origin[1]), rotation)


def raster_view(values: np.ndarray) -> np.ndarray:
    """A (rows along x, cols along y) map as a raster whose rows run down y and columns along x
    (the orientation of `PlotFrame.raster_transform`): transposed, then flipped."""
    return np.asarray(values)[..., ::-1].swapaxes(-1, -2)


def miss_message(points: np.ndarray, frame: PlotFrame, grid: FieldGrid,
                 margin_m: float) -> str | None:
    """Why a cloud (cloud coordinates) misses the plot: both extents, or None when some point
    falls in the plot or its margin."""
    local = frame.to_plot(points)
    inside = ((local[:, 0] >= grid.origin_x_m - margin_m)
              & (local[:, 0] <= grid.origin_x_m + grid.extent_x_m + margin_m)
              & (local[:, 1] >= grid.origin_y_m - margin_m)
              & (local[:, 1] <= grid.origin_y_m + grid.extent_y_m + margin_m))
    if inside.any():
        return None
    corners = frame.corners(grid, margin_m)
    low, high = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
    return (f"no points within the plot and its {margin_m:g} m margin: the cloud spans "
            f"x {low[0]:.2f}..{high[0]:.2f}, y {low[1]:.2f}..{high[1]:.2f}; the plot spans "
            f"x {corners[:, 0].min():.2f}..{corners[:, 0].max():.2f}, "
            f"y {corners[:, 1].min():.2f}..{corners[:, 1].max():.2f} (perceive.plot)")
