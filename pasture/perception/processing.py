"""From a point cloud to a heightmap: crop, fit the ground plane on the mowed perimeter, take
each point's height above it, rasterise per cell (max or a percentile), fill empty cells and
filter (3 x 3 median, then 3 x 3 mean, as the paper).

Points are (n, 3) float arrays of x, y, z in metres; heights come out in metres too. Problems with
the cloud raise `PointCloudError`, which the stage turns into an error naming the file.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np
import pandas as pd
from scipy import ndimage

from pasture.grid import FieldGrid
from pasture.registry import get_ground_fit


class PointCloudError(ValueError):
    """The cloud cannot give a heightmap (empty, non-finite, degenerate ground...)."""


def check_points(points: np.ndarray, what: str = "point cloud") -> np.ndarray:
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise PointCloudError(f"{what}: expected (n, 3) x, y, z coordinates, got {points.shape}")
    if len(points) == 0:
        raise PointCloudError(f"{what} is empty")
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise PointCloudError(f"{what}: {int(bad.sum())} points have NaN or infinite "
                              f"coordinates (first at index {int(np.argmax(bad))})")
    return points


@dataclass(frozen=True)
class Plane:
    """n . p + d = 0 with a unit normal n pointing up (n_z > 0)."""

    normal: tuple[float, float, float]
    offset: float

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of each point above the plane."""
        return np.asarray(points, np.float64) @ np.asarray(self.normal) + self.offset

    @property
    def tilt_deg(self) -> float:
        return float(np.degrees(np.arccos(min(1.0, abs(self.normal[2])))))

    @classmethod
    def through(cls, normal: np.ndarray, point: np.ndarray) -> Plane:
        normal = np.asarray(normal, np.float64)
        normal = normal / np.linalg.norm(normal)
        if normal[2] < 0:
            normal = -normal
        if normal[2] <= 1e-6:
            raise PointCloudError("ground plane fit: the plane is vertical, not a ground")
        return cls(tuple(float(v) for v in normal), float(-normal @ point))


def _require_spread(points: np.ndarray, what: str) -> None:
    if len(points) < 3:
        raise PointCloudError(f"{what}: {len(points)} points, a plane needs at least 3")
    centred = points[:, :2] - points[:, :2].mean(axis=0)
    singular = np.linalg.svd(centred, compute_uv=False)
    if singular[-1] <= 1e-9 * max(singular[0], 1e-12) or singular[-1] < 1e-9:
        raise PointCloudError(f"{what}: the points lie on one line, the ground plane is "
                              "undetermined")


def fit_least_squares(points: np.ndarray) -> Plane:
    """z = a x + b y + c from the centred normal equations (the paper's fit): vertical
    residuals, right for a nearly level ground."""
    points = check_points(points, "perimeter points")
    _require_spread(points, "perimeter points")
    centre = points.mean(axis=0)
    centred = points - centre
    xy = centred[:, :2]
    a, b = np.linalg.solve(xy.T @ xy, xy.T @ centred[:, 2])
    return Plane.through(np.array([-a, -b, 1.0]), centre)


def fit_orthogonal(points: np.ndarray) -> Plane:
    """Total least squares: the normal is the direction of least variance of the centred
    points (perpendicular residuals, unbiased for a tilted ground)."""
    points = check_points(points, "perimeter points")
    _require_spread(points, "perimeter points")
    centre = points.mean(axis=0)
    _, _, vectors = np.linalg.svd(points - centre, full_matrices=False)
    return Plane.through(vectors[-1], centre)


def fit_ransac(points: np.ndarray, threshold_m: float = 0.01, iterations: int = 200,
               seed: int = 0) -> Plane:
    """RANSAC for uneven ground or grass on the perimeter: the plane through 3 random points with
    most points within `threshold_m`, refitted orthogonally on those inliers."""
    points = check_points(points, "perimeter points")
    _require_spread(points, "perimeter points")
    rng = np.random.default_rng(seed)
    best_inliers = np.zeros(len(points), dtype=bool)
    for _ in range(iterations):
        sample = points[rng.choice(len(points), size=3, replace=False)]
        normal = np.cross(sample[1] - sample[0], sample[2] - sample[0])
        length = np.linalg.norm(normal)
        if length < 1e-12 or abs(normal[2]) < 1e-6 * length:
            continue
        normal = normal / length
        inliers = np.abs((points - sample[0]) @ normal) <= threshold_m
        if inliers.sum() > best_inliers.sum():
            best_inliers = inliers
    if best_inliers.sum() < 3:
        raise PointCloudError("ground plane fit (ransac): no three perimeter points agree on a "
                              "plane; raise the threshold")
    return fit_orthogonal(points[best_inliers])



class Ground(Protocol):
    """What heights are measured from: a plane, or a surface of any shape."""

    def height(self, points: np.ndarray) -> np.ndarray: ...

    @property
    def tilt_deg(self) -> float: ...


@dataclass(frozen=True)
class GroundSurface:
    """Uneven ground: heights at the nodes of a regular grid (node (i, j) at origin + (i, j) x
    `node_m`), bilinear between nodes and held at the edge value beyond; heights above it are
    vertical."""

    origin_xy: tuple[float, float]
    node_m: float
    nodes_z: np.ndarray             # (nx, ny), no gaps
    plane: Plane                    # the nodes' orthogonal fit, for the overall tilt

    def height(self, points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, np.float64)
        nx, ny = self.nodes_z.shape
        u = np.clip((points[:, 0] - self.origin_xy[0]) / self.node_m, 0, nx - 1)
        v = np.clip((points[:, 1] - self.origin_xy[1]) / self.node_m, 0, ny - 1)
        i = np.minimum(u.astype(np.int64), max(nx - 2, 0))
        j = np.minimum(v.astype(np.int64), max(ny - 2, 0))
        fu, fv = u - i, v - j
        z = self.nodes_z
        i1, j1 = np.minimum(i + 1, nx - 1), np.minimum(j + 1, ny - 1)
        ground = ((1 - fu) * (1 - fv) * z[i, j] + fu * (1 - fv) * z[i1, j]
                  + (1 - fu) * fv * z[i, j1] + fu * fv * z[i1, j1])
        return points[:, 2] - ground

    @property
    def tilt_deg(self) -> float:
        return self.plane.tilt_deg


def _node_medians(points: np.ndarray, origin: np.ndarray, node_m: float,
                  shape: tuple[int, int]) -> np.ndarray:
    """Median z of the points nearest each node (NaN where none): the 50th percentile per
    cell of a grid whose cells are centred on the nodes."""
    grid = FieldGrid(shape[0], shape[1], shape[0] * node_m, shape[1] * node_m,
                      float(origin[0]) - node_m / 2, float(origin[1]) - node_m / 2)
    return rasterise(grid.cells(points), points[:, 2], grid, 50.0)


def _lowest_per_cell(points: np.ndarray, cell_m: float) -> np.ndarray:
    """The lowest point of each `cell_m` square: what the cloth can rest on under a canopy."""
    cell = np.floor((points[:, :2] - points[:, :2].min(axis=0)) / cell_m).astype(np.int64)
    flat = cell[:, 0] * (cell[:, 1].max() + 1) + cell[:, 1]
    order = np.lexsort((points[:, 2], flat))
    first = np.concatenate([[True], np.diff(flat[order]) != 0])
    return points[order[first]]


def cloth_ground(points: np.ndarray, cloth_resolution_m: float = 0.1,
                 class_threshold_m: float = 0.03, node_m: float = 0.25, rigidness: int = 2,
                 thinning_m: float = 0.05) -> GroundSurface:
    """The cloth simulation filter (Zhang et al. 2016, PyPI `cloth-simulation-filter`): a cloth
    dropped on the inverted cloud settles on the ground. CSF collides each cloth particle with
    its nearest point, so under a dense canopy it is given only the lowest point per
    `thinning_m` cell; the minima it classes as ground give a first surface, and the median of
    every point within `class_threshold_m` of that surface, per `node_m` node, the final one
    (minima alone would sit about two noise sigmas low). CSF prints its progress on file
    descriptor 1; `adapters.quiet.native_stdout_silenced` hides it."""
    import CSF

    points = check_points(points, "ground points")
    lowest = _lowest_per_cell(points, thinning_m)
    csf = CSF.CSF()
    csf.params.bSloopSmooth = False
    csf.params.cloth_resolution = cloth_resolution_m
    csf.params.class_threshold = class_threshold_m
    csf.params.rigidness = rigidness
    csf.setPointCloud(lowest)
    ground, other = CSF.VecInt(), CSF.VecInt()
    csf.do_filtering(ground, other, exportCloth=False)
    found = lowest[np.asarray(ground, dtype=np.int64)]
    if len(found) < 3:
        raise PointCloudError("cloth ground filter: fewer than 3 ground points found")
    _require_spread(found, "ground points")
    origin = points[:, :2].min(axis=0)
    shape = tuple(int(n) for n in np.ceil((points[:, :2].max(axis=0) - origin) / node_m) + 1)
    level = Plane((0.0, 0.0, 1.0), 0.0)
    first = GroundSurface((float(origin[0]), float(origin[1])), node_m,
                          fill_empty(_node_medians(found, origin, node_m, shape)), level)
    near = points[np.abs(first.height(points)) <= class_threshold_m]
    nodes_z = fill_empty(_node_medians(near, origin, node_m, shape))
    ij = np.stack(np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij"), -1)
    nodes = np.column_stack([origin + ij.reshape(-1, 2) * node_m, nodes_z.ravel()])
    return GroundSurface(first.origin_xy, node_m, nodes_z, fit_orthogonal(nodes))


GroundFit = Callable[[np.ndarray, np.ndarray], Ground]
"""(points of the plot and its perimeter, perimeter points) -> the ground heights are taken from."""


def _on_perimeter(fit: Callable[[np.ndarray], Plane]) -> GroundFit:
    return lambda cropped, perimeter: fit(perimeter)


least_squares_ground: GroundFit = _on_perimeter(fit_least_squares)
orthogonal_ground: GroundFit = _on_perimeter(fit_orthogonal)
ransac_ground: GroundFit = _on_perimeter(fit_ransac)


def cloth_ground_fit(cropped: np.ndarray, perimeter: np.ndarray) -> GroundSurface:
    """The cloth simulation on every point of the plot (the perimeter is not used)."""
    return cloth_ground(cropped)


def rasterise(cells: np.ndarray, values: np.ndarray, grid: FieldGrid,
              statistic: str | float, order: np.ndarray | None = None) -> np.ndarray:
    """Per-cell max (`"max"`) or percentile (a number in 0..100, linear interpolation) of the
    values; NaN where a cell has no point. `order`: `np.lexsort((values, cells))` where the
    caller has it (several percentiles of one cloud share the sort, its dearest step)."""
    size = grid.rows * grid.cols
    out = np.full(size, np.nan)
    if len(values) == 0:
        return out.reshape(grid.rows, grid.cols)
    if statistic == "max":
        maxima = np.full(size, -np.inf)
        np.maximum.at(maxima, cells, values)
        out = np.where(np.isfinite(maxima), maxima, np.nan)
        return out.reshape(grid.rows, grid.cols)
    q = float(statistic) / 100.0
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"percentile must be in 0..100, got {statistic}")
    if order is None:
        order = np.lexsort((values, cells))
    sorted_cells, sorted_values = cells[order], values[order]
    counts = np.bincount(sorted_cells, minlength=size)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    occupied = np.flatnonzero(counts)
    rank = q * (counts[occupied] - 1)
    low = np.floor(rank).astype(np.int64)
    high = np.minimum(low + 1, counts[occupied] - 1)
    weight = rank - low
    base = starts[occupied]
    out[occupied] = ((1 - weight) * sorted_values[base + low]
                     + weight * sorted_values[base + high])
    return out.reshape(grid.rows, grid.cols)


def fill_empty(raster: np.ndarray) -> np.ndarray:
    """Empty (NaN) cells take the value of the nearest occupied cell."""
    empty = np.isnan(raster)
    if empty.all():
        raise PointCloudError("no points fall inside the plot: every map cell is empty")
    if not empty.any():
        return raster.copy()
    _, (rows, cols) = ndimage.distance_transform_edt(empty, return_indices=True)
    return raster[rows, cols]


def smooth(raster: np.ndarray) -> np.ndarray:
    """The paper's filter: 3 x 3 median, then 3 x 3 mean (edges replicated)."""
    return ndimage.uniform_filter(ndimage.median_filter(raster, size=3, mode="nearest"),
                                  size=3, mode="nearest")


@dataclass(frozen=True)
class PlotHeights:
    """A flight's plot points as heights above the fitted ground, ready to rasterise."""

    ground: Ground
    cells: np.ndarray               # flat map cell of each kept point
    heights_m: np.ndarray           # heights above the ground of the plot's kept points
    perimeter_xy: np.ndarray        # (n, 2) the perimeter points the ground was fitted on
    perimeter_heights_m: np.ndarray  # their heights above the ground
    plot_points: int                # points in the plot before the ground cut

    @property
    def ground_noise_m(self) -> float:
        """Std of the perimeter heights about the ground (what the ground cut scales by)."""
        return float(np.std(self.perimeter_heights_m))

    @cached_property
    def cell_order(self) -> np.ndarray:
        """The points sorted by cell, then height: what every percentile map reads."""
        return np.lexsort((self.heights_m, self.cells))


@dataclass(frozen=True)
class Heightmap:
    ground: Ground
    point_heights_m: np.ndarray     # heights above the ground of the plot's kept points
    raw_m: np.ndarray               # per-cell statistic, NaN where empty
    processed_m: np.ndarray         # filled, median then mean filtered
    ground_noise_m: float           # std of perimeter heights about the ground


def plot_heights(points: np.ndarray, grid: FieldGrid, *, fit: str, crop_margin_m: float,
                 ground_sigmas: float | None) -> PlotHeights:
    """Crop the cloud to the plot plus `crop_margin_m`, fit the ground plane on the points in
    that margin (the mowed perimeter), or with `fit="cloth"` find the ground surface under the
    whole cropped cloud, and take the plot points' heights above it; plot points lower than
    `ground_sigmas` x the perimeter's spread are ground returns and dropped (None keeps
    them)."""
    points = check_points(points)
    lo_x, lo_y = grid.origin_x_m - crop_margin_m, grid.origin_y_m - crop_margin_m
    hi_x = grid.origin_x_m + grid.extent_x_m + crop_margin_m
    hi_y = grid.origin_y_m + grid.extent_y_m + crop_margin_m
    box = ((points[:, 0] >= lo_x) & (points[:, 0] <= hi_x)
           & (points[:, 1] >= lo_y) & (points[:, 1] <= hi_y))
    cropped = points[box]
    if len(cropped) == 0:
        raise PointCloudError("no points within the plot and its perimeter")
    in_plot = grid.inside(cropped)
    perimeter = cropped[~in_plot]
    if len(perimeter) == 0:
        raise PointCloudError(f"no perimeter points: nothing within {crop_margin_m} m outside "
                              "the plot to fit the ground plane on")
    ground = get_ground_fit(fit)(cropped, perimeter)
    perimeter_heights = ground.height(perimeter)
    ground_noise = float(np.std(perimeter_heights))
    plot_points = cropped[in_plot]
    heights = ground.height(plot_points)
    if len(plot_points) == 0:
        raise PointCloudError("no points inside the plot, only on its perimeter")
    total = len(plot_points)
    if ground_sigmas is not None:
        keep = heights >= ground_sigmas * ground_noise
        if not keep.any():
            raise PointCloudError(
                f"every one of the {total} plot points lies within {ground_sigmas:g} x "
                f"{1000 * ground_noise:.1f} mm of the ground and was removed as ground: the "
                "plot is bare, or perceive.ground_sigmas is too high")
        plot_points, heights = plot_points[keep], heights[keep]
    return PlotHeights(ground, grid.cells(plot_points), heights, perimeter[:, :2].copy(),
                       perimeter_heights, total)


def heightmap(plot: PlotHeights, grid: FieldGrid, statistic: str | float) -> Heightmap:
    """Rasterise with one statistic, fill and filter."""
    raw = rasterise(plot.cells, plot.heights_m, grid, statistic,
                    None if statistic == "max" else plot.cell_order)
    return Heightmap(plot.ground, plot.heights_m, raw, smooth(fill_empty(raw)),
                     plot.ground_noise_m)


def heightmap_from_cloud(points: np.ndarray, grid: FieldGrid, statistic: str | float, *,
                         fit: str, crop_margin_m: float, ground_sigmas: float | None,
                         ) -> Heightmap:
    """The whole processing of one flight's cloud over the plot `grid` (see `plot_heights`)."""
    return heightmap(plot_heights(points, grid, fit=fit, crop_margin_m=crop_margin_m,
                                  ground_sigmas=ground_sigmas), grid,
                     statistic)


def heightmap_errors(measured_mm: list[np.ndarray], truth_mm: list[np.ndarray],
                     ) -> dict[str, float]:
    """RMSE, MAE and bias (mm) of measured heightmaps against the true fields, pooled."""
    errors = np.stack([m - t for m, t in zip(measured_mm, truth_mm, strict=True)])
    return {"rmse_mm": float(np.sqrt(np.mean(errors**2))),
            "mae_mm": float(np.mean(np.abs(errors))), "bias_mm": float(np.mean(errors))}


def growth_errors(percentiles: dict[str, np.ndarray], truth_mean: np.ndarray,
                  days: np.ndarray, deltas: list[int],
                  pooled: bool = False) -> dict[str, dict[str, float]]:
    """100 x sum |measured growth - true growth| / sum |true growth| over flight pairs `delta`
    days apart, per percentile series of point heights (the paper's field comparison);
    `days` are the flights' day numbers, `truth_mean` the true field mean per flight. With
    `pooled`, also over the pairs of all deltas together (key "pooled")."""
    days = np.asarray(days)
    result: dict[str, dict[str, float]] = {}
    for name, series in percentiles.items():
        per_delta, errors, totals = {}, 0.0, 0.0
        for delta in deltas:
            first, second = np.nonzero(days[None, :] - days[:, None] == delta)
            true = truth_mean[second] - truth_mean[first]
            if len(first) and np.abs(true).sum() > 0:
                measured = series[second] - series[first]
                error = np.abs(measured - true).sum()
                per_delta[f"delta_{delta}"] = float(100 * error / np.abs(true).sum())
                errors, totals = errors + error, totals + np.abs(true).sum()
        if pooled and totals > 0:
            per_delta["pooled"] = float(100 * errors / totals)
        result[name] = per_delta
    return result


def growth_percentile_table(percentiles: pd.DataFrame, truth_mean_mm: np.ndarray,
                            days: np.ndarray, deltas: list[int]) -> pd.DataFrame:
    """Growth between flights `delta` days apart per percentile of point heights, beside the
    true growth of the field mean (the paper's turfgrass growth table), one row per pair."""
    rows = []
    for delta in deltas:
        first, second = np.nonzero(days[None, :] - days[:, None] == delta)
        for a, b in zip(first, second, strict=True):
            row = {"pair": f"{percentiles.index[a]} to {percentiles.index[b]}",
                   "true": float(truth_mean_mm[b] - truth_mean_mm[a])}
            row |= {c: float(percentiles[c].iloc[b] - percentiles[c].iloc[a])
                    for c in percentiles.columns}
            rows.append(row)
    return pd.DataFrame(rows).set_index("pair") if rows else pd.DataFrame()
