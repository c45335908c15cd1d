"""The field grid every concern shares: synthesised maps, rasterised point clouds and plans.

Maps are (rows, cols) arrays with x along the first axis and y along the second; cell (i, j)
covers [origin_x + i dx, origin_x + (i + 1) dx) x [origin_y + j dy, origin_y + (j + 1) dy) and
has its centre half a cell further in. A local plot starts at its corner (origin 0, 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FieldGrid:
    rows: int
    cols: int
    extent_x_m: float
    extent_y_m: float
    origin_x_m: float = 0.0
    origin_y_m: float = 0.0

    def __post_init__(self) -> None:
        if self.rows < 1 or self.cols < 1 or self.extent_x_m <= 0 or self.extent_y_m <= 0:
            raise ValueError(f"grid: expected rows, cols >= 1 and positive extents, got {self}")

    @property
    def shape(self) -> tuple[int, int]:
        return self.rows, self.cols

    @property
    def cell_size_m(self) -> tuple[float, float]:
        return self.extent_x_m / self.rows, self.extent_y_m / self.cols

    @property
    def square_cell_m(self) -> float:
        """The side of a square cell; planning measures distances in cells, so it needs one."""
        dx, dy = self.cell_size_m
        if not np.isclose(dx, dy, rtol=1e-9):
            raise ValueError(f"grid cells are {dx:g} m x {dy:g} m; planning needs square cells "
                             "(make extent_x_m / rows equal extent_y_m / cols)")
        return dx

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """x of each row and y of each column (metres)."""
        dx, dy = self.cell_size_m
        return (self.origin_x_m + (np.arange(self.rows) + 0.5) * dx,
                self.origin_y_m + (np.arange(self.cols) + 0.5) * dy)

    def inside(self, points: np.ndarray) -> np.ndarray:
        """Which of the (n, >= 2) points lie on the grid."""
        x, y = points[:, 0], points[:, 1]
        return ((x >= self.origin_x_m) & (x < self.origin_x_m + self.extent_x_m)
                & (y >= self.origin_y_m) & (y < self.origin_y_m + self.extent_y_m))

    def cells(self, points: np.ndarray) -> np.ndarray:
        """Flat cell index (i * cols + j) of points, clipped onto the grid."""
        i = np.floor((points[:, 0] - self.origin_x_m) / self.extent_x_m * self.rows)
        j = np.floor((points[:, 1] - self.origin_y_m) / self.extent_y_m * self.cols)
        i = np.clip(i.astype(np.int64), 0, self.rows - 1)
        j = np.clip(j.astype(np.int64), 0, self.cols - 1)
        return i * self.cols + j
