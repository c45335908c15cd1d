"""From a point cloud to a heightmap: crop, find the ground (a surface under the whole cloud by
default, or a plane fitted on the mowed perimeter for flat plots), take each point's height
above it, rasterise per cell (max, max less the sensor's noise, or a percentile), read cells
whose returns are all ground as bare (0), fill cells with no returns at all from their
neighbours and filter (3 x 3 median, then 3 x 3 mean, as the paper).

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
from scipy.special import log_ndtr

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
        raise PointCloudError(f"{what}: the points lie on one line, the ground under them "
                              "is undetermined")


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
    lowest = np.full(int(flat.max()) + 1, np.inf)
    np.minimum.at(lowest, flat, points[:, 2])
    at = np.flatnonzero(points[:, 2] == lowest[flat])
    _, first = np.unique(flat[at], return_index=True)      # ties: the first point
    return points[at[first]]


RECENTRING_PASSES = 3
"""Medians of the points near the surface, each pass centred on the last: the cloth rests on
minima, about two noise sigmas low, which a 3 cm VLP-16 noise puts outside one window."""


@dataclass(frozen=True)
class ClothSettings:
    """The cloth simulation filter's settings (`perceive.cloth`)."""

    resolution_m: float         # cloth particle spacing
    rigidness: int              # 1 steep, 2 rolling, 3 flat terrain
    class_threshold_m: float    # points this close to the cloth are ground
    iterations: int             # cloth settling steps
    node_m: float               # spacing of the fitted ground surface's nodes
    thinning_m: float           # the cloth rests on the lowest point of each such square


def cloth_ground(points: np.ndarray, settings: ClothSettings) -> GroundSurface:
    """The cloth simulation filter (Zhang et al. 2016, PyPI `cloth-simulation-filter`): a cloth
    dropped on the inverted cloud settles on the ground. CSF collides each cloth particle with
    its nearest point, so under a dense canopy it is given only the lowest point per
    `thinning_m` cell; the minima it classes as ground give a first surface, and the median of
    every point within `class_threshold_m` of that surface, per `node_m` node, the final one
    (minima alone would sit about two noise sigmas low). CSF prints its progress on file
    descriptor 1; `adapters.quiet.native_stdout_silenced` hides it."""
    import CSF

    points = check_points(points, "ground points")
    lowest = _lowest_per_cell(points, settings.thinning_m)
    csf = CSF.CSF()
    csf.params.bSloopSmooth = False
    csf.params.cloth_resolution = settings.resolution_m
    csf.params.class_threshold = settings.class_threshold_m
    csf.params.rigidness = settings.rigidness
    csf.params.interations = settings.iterations    # sic: CSF's spelling
    csf.setPointCloud(lowest)
    ground, other = CSF.VecInt(), CSF.VecInt()
    csf.do_filtering(ground, other, exportCloth=False)
    found = lowest[np.asarray(ground, dtype=np.int64)]
    if len(found) < 3:
        raise PointCloudError("cloth ground filter: fewer than 3 ground points found")
    _require_spread(found, "cloth ground points")
    node_m = settings.node_m
    origin = points[:, :2].min(axis=0)
    shape = tuple(int(n) for n in np.ceil((points[:, :2].max(axis=0) - origin) / node_m) + 1)
    level = Plane((0.0, 0.0, 1.0), 0.0)
    first = GroundSurface((float(origin[0]), float(origin[1])), node_m,
                          fill_empty(_node_medians(found, origin, node_m, shape)), level)
    surface = first
    for _ in range(RECENTRING_PASSES):
        near = points[np.abs(surface.height(points)) <= settings.class_threshold_m]
        surface = GroundSurface(first.origin_xy, node_m,
                                fill_empty(_node_medians(near, origin, node_m, shape)), level)
    nodes_z = surface.nodes_z
    ij = np.stack(np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij"), -1)
    nodes = np.column_stack([origin + ij.reshape(-1, 2) * node_m, nodes_z.ravel()])
    return GroundSurface(first.origin_xy, node_m, nodes_z, fit_orthogonal(nodes))


GroundFit = Callable[[np.ndarray, np.ndarray, ClothSettings], Ground]
"""(points of the plot and its perimeter, perimeter points, the cloth's settings) -> the ground
heights are taken from."""


def _on_perimeter(fit: Callable[[np.ndarray], Plane]) -> GroundFit:
    def on_perimeter(cropped: np.ndarray, perimeter: np.ndarray, cloth: ClothSettings) -> Plane:
        if len(perimeter) < 3:
            raise PointCloudError(f"{len(perimeter)} perimeter points: a plane fit needs at "
                                  "least 3 in the margin around the plot (perceive.crop_margin_m)"
                                  "; perceive.fit: cloth needs none")
        return fit(perimeter)
    return on_perimeter


least_squares_ground: GroundFit = _on_perimeter(fit_least_squares)
orthogonal_ground: GroundFit = _on_perimeter(fit_orthogonal)
ransac_ground: GroundFit = _on_perimeter(fit_ransac)


def cloth_ground_fit(cropped: np.ndarray, perimeter: np.ndarray,
                     cloth: ClothSettings) -> GroundSurface:
    """The cloth simulation on every point of the plot (the perimeter is not used)."""
    return cloth_ground(cropped, cloth)


def cell_value_order(cells: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The order sorting by cell, then value: `np.lexsort((values, cells))` in one float sort
    of cell + the value scaled into [0, 1) (about 5 times faster; for grids of up to a million
    cells only values within 1e-10 of their range of each other may swap, reading the same)."""
    if len(values) == 0:
        return np.zeros(0, np.int64)
    low = float(values.min())
    span = (float(values.max()) - low) * (1 + 1e-6) + 1e-300
    return np.argsort(cells + (values - low) / span)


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
        order = cell_value_order(cells, values)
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


def smooth(raster: np.ndarray, bare: np.ndarray | None = None) -> np.ndarray:
    """The paper's filter: 3 x 3 median, then 3 x 3 mean (edges replicated). Bare cells (0 in
    `raster`) take part in the median, which keeps a straight edge where it is, but not in the
    mean, which would blur the grass beside a bare patch; they stay 0."""
    median = ndimage.median_filter(raster, size=3, mode="nearest")
    if bare is None or not bare.any():
        return ndimage.uniform_filter(median, size=3, mode="nearest")
    weight = (~bare).astype(np.float64)
    total = ndimage.uniform_filter(median * weight, size=3, mode="nearest")
    share = ndimage.uniform_filter(weight, size=3, mode="nearest")
    return np.where(bare, 0.0, total / np.maximum(share, 1e-12))


def majority(mask: np.ndarray) -> np.ndarray:
    """Cells where most of the 3 x 3 neighbourhood is in `mask`: drops a lone cell and fills
    a lone gap, and leaves a straight edge where it is."""
    return ndimage.median_filter(mask.astype(np.uint8), size=3, mode="nearest").astype(bool)


def ground_noise(perimeter_heights_m: np.ndarray, plot_heights_m: np.ndarray) -> float:
    """The spread of ground returns about the ground, what the sensor's noise looks like: the
    robust std of the perimeter's heights, or where the plot has no perimeter of 30 points,
    the root mean square of the plot heights below the ground (nothing grows below it, so
    those are ground returns pushed down by noise: a half-normal sample)."""
    if len(perimeter_heights_m) >= 30:
        return robust_std(perimeter_heights_m)
    below = plot_heights_m[plot_heights_m < 0]
    return float(np.sqrt(np.mean(below**2))) if len(below) else 0.0


def robust_std(values: np.ndarray) -> float:
    """1.4826 x the median absolute deviation: the std of the bulk of the values (exact for a
    normal sample), blind to the canopy that overhangs the perimeter as the grass grows (which
    inflates the plain std several-fold) but not to a ground the fit misses."""
    values = np.asarray(values, np.float64)
    if len(values) == 0:
        return 0.0
    return float(1.4826 * np.median(np.abs(values - np.median(values))))


@dataclass(frozen=True)
class PlotHeights:
    """A flight's plot points as heights above the fitted ground, ready to rasterise."""

    ground: Ground
    cells: np.ndarray               # flat map cell of each canopy point (above the ground cut)
    heights_m: np.ndarray           # their heights above the ground
    returns: np.ndarray             # (rows, cols) returns per cell, ground ones included
    bare: np.ndarray                # (rows, cols) cells whose returns are all ground
    perimeter_xy: np.ndarray        # (n, 2) the points around the plot
    perimeter_heights_m: np.ndarray  # their heights above the ground
    ground_noise_m: float           # spread of ground returns about the ground (`ground_noise`)
    plot_points: int                # points in the plot before the ground cut

    @cached_property
    def cell_order(self) -> np.ndarray:
        """The points sorted by cell, then height: what every percentile map reads."""
        return cell_value_order(self.cells, self.heights_m)


@dataclass(frozen=True)
class Heightmap:
    raw_m: np.ndarray               # per-cell statistic, 0 where bare, NaN where no returns
    processed_m: np.ndarray         # filled, median then mean filtered, 0 where bare
    bare: np.ndarray                # (rows, cols) cells read as bare ground
    filled: np.ndarray              # (rows, cols) cells with no returns, filled from neighbours


def plot_heights(points: np.ndarray, grid: FieldGrid, *, fit: str, crop_margin_m: float,
                 ground_sigmas: float | None, bare_sigmas: float,
                 cloth: ClothSettings) -> PlotHeights:
    """Crop the cloud to the plot plus `crop_margin_m`, find the ground (`fit`: a plane on the
    points in that margin, the mowed perimeter, or with `cloth` a surface under the whole
    cropped cloud) and take the plot points' heights above it. Plot points less than
    `ground_sigmas` x the ground noise above the ground are ground returns and dropped (None
    keeps them). A cell is bare when its highest return is less than `bare_sigmas` noise
    sigmas above the highest that the ground noise alone reaches over its returns (the
    maximum of a few hundred noise draws varies by about 0.4 sigma)."""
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
    perimeter, plot_points = cropped[~in_plot], cropped[in_plot]
    if len(plot_points) == 0:
        raise PointCloudError("no points inside the plot, only on its perimeter")
    ground = get_ground_fit(fit)(cropped, perimeter, cloth)
    perimeter_heights = ground.height(perimeter)
    heights = ground.height(plot_points)
    noise = ground_noise(perimeter_heights, heights)
    cells = grid.cells(plot_points)
    returns = np.bincount(cells, minlength=grid.rows * grid.cols).reshape(grid.shape)
    excess = rasterise(cells, heights, grid, "max") - noise * expected_normal_maximum(returns)
    low = (returns > 0) & (excess < bare_sigmas * noise + 1e-9)      # 1e-9: rounding
    faint = (returns > 0) & (excess < 2 * bare_sigmas * noise + 1e-9)
    bare = majority(low) & (low | faint)
    keep = (heights >= ground_sigmas * noise if ground_sigmas is not None
            else np.ones(len(heights), bool))
    return PlotHeights(ground, cells[keep], heights[keep], returns, bare,
                       perimeter[:, :2].copy(), perimeter_heights, noise, len(plot_points))


def expected_normal_maximum(n: np.ndarray) -> np.ndarray:
    """E[max of n standard normal draws], by quadrature of x n phi(x) Phi(x)^(n-1) once per
    distinct n; 0 for n < 2 (the maximum of one draw is the draw)."""
    n = np.asarray(n, np.int64)
    distinct, where = np.unique(n, return_inverse=True)
    x = np.linspace(-9.0, 9.0, 3601)
    log_cdf, log_pdf = log_ndtr(x), -0.5 * x**2 - 0.5 * np.log(2 * np.pi)
    means = np.array([0.0 if k < 2 else float(np.trapezoid(
        x * np.exp(np.log(k) + log_pdf + (k - 1) * log_cdf), x)) for k in distinct])
    return means[where].reshape(n.shape)


def heightmap(plot: PlotHeights, grid: FieldGrid, statistic: str | float) -> Heightmap:
    """Rasterise with one statistic, read bare cells as 0, fill cells without returns and
    filter. `max_denoised` is the per-cell maximum less the maximum that the ground noise alone
    would reach over the cell's returns: the sensor's range noise lifts the maximum of a few
    hundred returns by about three noise sigmas."""
    if statistic == "max_denoised":
        raw = (rasterise(plot.cells, plot.heights_m, grid, "max")
               - plot.ground_noise_m * expected_normal_maximum(plot.returns))
    else:
        raw = rasterise(plot.cells, plot.heights_m, grid, statistic,
                        None if statistic == "max" else plot.cell_order)
    raw[plot.bare] = 0.0
    empty = plot.returns == 0
    raw[empty] = np.nan
    processed = smooth(fill_empty(raw), plot.bare)
    return Heightmap(raw, processed, plot.bare.copy(), empty)


def heightmap_from_cloud(points: np.ndarray, grid: FieldGrid, statistic: str | float, *,
                         fit: str, crop_margin_m: float, ground_sigmas: float | None,
                         bare_sigmas: float, cloth: ClothSettings) -> Heightmap:
    """The whole processing of one flight's cloud over the plot `grid` (see `plot_heights`)."""
    return heightmap(plot_heights(points, grid, fit=fit, crop_margin_m=crop_margin_m,
                                  ground_sigmas=ground_sigmas, bare_sigmas=bare_sigmas,
                                  cloth=cloth), grid, statistic)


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
