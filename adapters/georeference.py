"""Putting the field on the map: the plot's placement in the clouds' CRS (from params or a
GeoJSON outline), the CRS checks, GeoTIFF heightmaps and WGS 84 coordinates for plans.

The placement found by `perceive` is written beside its heightmaps (`georeference.json`), so
`pasture plan` puts plans on the same spot; with no CRS anywhere, everything stays in local
metres and files say so in their names.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from adapters.params import PerceiveParams, PlotParams
from pasture.errors import InputError
from pasture.grid import FieldGrid
from pasture.perception.placement import PlacementError, PlotFrame, raster_view

GEOREFERENCE_FILE = "georeference.json"


@dataclass(frozen=True)
class Georeference:
    """The plot frame in CRS coordinates and the CRS (WKT; None: local metres)."""

    frame: PlotFrame
    crs_wkt: str | None

    def to_json(self) -> dict[str, object]:
        return {"frame": asdict(self.frame), "crs_wkt": self.crs_wkt}

    @classmethod
    def from_json(cls, data: dict) -> Georeference:
        return cls(PlotFrame(**data["frame"]), data["crs_wkt"])

    @property
    def crs_name(self) -> str | None:
        return None if self.crs_wkt is None else _crs(self.crs_wkt, "").name

    def same_place(self, other: Georeference) -> bool:
        """The same frame in the same CRS, however each file spells its CRS."""
        if self.frame != other.frame or (self.crs_wkt is None) != (other.crs_wkt is None):
            return False
        return self.crs_wkt is None or _crs(self.crs_wkt, "").equals(
            _crs(other.crs_wkt, ""), ignore_axis_order=True)


def _crs(text: str, source: str):
    import pyproj

    try:
        return pyproj.CRS.from_user_input(text)
    except pyproj.exceptions.CRSError as exc:
        raise InputError(source, f"not a CRS pyproj knows ({' '.join(str(exc).split())})") \
            from None


def _horizontal(crs):
    """The horizontal part of a compound CRS (the CRS itself otherwise)."""
    if not crs.is_compound:
        return crs
    return next((sub for sub in crs.sub_crs_list if not sub.is_vertical), crs)


MAX_SCALE_DISTORTION = 0.001
"""A CRS whose scale at the plot is further than this from 1 shrinks or stretches the plot."""


def check_metric_crs(crs_wkt: str, source: str) -> None:
    """Heights and cells are metres on the ground: only projected CRSs in metres. Geographic
    CRSs (degrees), geocentric ones (X, Y, Z through the Earth's centre: no up) and axes in
    other units (feet) would scale or tilt every height silently."""
    crs = _crs(crs_wkt, source)
    horizontal = _horizontal(crs)
    if horizontal.is_geocentric:
        raise InputError(source, f"the cloud's CRS {crs.name!r} is geocentric (X, Y, Z from the "
                         "Earth's centre, no vertical axis); reproject the cloud to a projected "
                         "CRS in metres (e.g. UTM)")
    if horizontal.is_geographic:
        raise InputError(source, f"the cloud's CRS {crs.name!r} is geographic (degrees); "
                         "reproject the cloud to a projected CRS in metres (e.g. UTM)")
    units = {axis.unit_name for sub in (crs.sub_crs_list or [crs]) for axis in sub.axis_info}
    other = sorted(unit for unit in units if unit not in ("metre", "meter"))
    if other:
        raise InputError(source, f"the cloud's CRS {crs.name!r} has axes in {', '.join(other)}; "
                         "heights and the grid are metres: reproject the cloud to metres")


def cloud_centre(points: np.ndarray) -> tuple[float, float] | None:
    """The middle of a cloud's x, y extent: where its CRS's scale is checked (None for an empty
    cloud, which perception refuses)."""
    if len(points) == 0:
        return None
    low, high = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
    return float((low[0] + high[0]) / 2), float((low[1] + high[1]) / 2)


def check_scale_at(crs_wkt: str, xy: tuple[float, float], source: str) -> None:
    """Refuse a projected CRS whose scale at the plot (`xy` in it) distorts distances by more
    than `MAX_SCALE_DISTORTION`: Web Mercator shrinks a 10 m plot by cos(latitude) there."""
    import pyproj

    crs = _crs(crs_wkt, source)
    horizontal = _horizontal(crs)
    if horizontal.is_geographic or horizontal.is_geocentric:
        return
    try:
        lon, lat = pyproj.Transformer.from_crs(horizontal, horizontal.geodetic_crs,
                                               always_xy=True).transform(*xy)
        factors = pyproj.Proj(horizontal).get_factors(lon, lat)
    except (pyproj.exceptions.ProjError, pyproj.exceptions.CRSError):
        return                              # an engineering (local) CRS: metres as they are
    scales = factors.meridional_scale, factors.parallel_scale
    if not all(np.isfinite(scales)):
        raise InputError(source, f"the cloud's CRS {crs.name!r} has no finite scale at the "
                         f"plot (x {xy[0]:.1f}, y {xy[1]:.1f}): is the plot where the cloud is?")
    worst = max(abs(k - 1) for k in scales)
    if worst > MAX_SCALE_DISTORTION:
        raise InputError(source, f"the cloud's CRS {crs.name!r} scales distances by "
                         f"{max(scales, key=lambda k: abs(k - 1)):.4f} at the plot (lon "
                         f"{lon:.4f}, lat {lat:.4f}), more than {100 * MAX_SCALE_DISTORTION:g}% "
                         "from true metres; reproject the cloud to a conformal CRS for the "
                         "place (its UTM zone)")


def resolve(plot: PlotParams, grid: FieldGrid, cloud_crs: str | None,
            source: str, cloud_xy: tuple[float, float] | None = None) -> Georeference:
    """The plot's placement for a cloud with CRS `cloud_crs` (None: the file carries none),
    whose CRS scale is checked where the cloud lies (`cloud_xy`, its centre)."""
    crs_wkt = cloud_crs
    if plot.crs is not None:
        stated = _crs(plot.crs, "params.yaml perceive.plot.crs")
        if cloud_crs is not None and not stated.equals(_crs(cloud_crs, source),
                                                       ignore_axis_order=True):
            raise InputError(source, f"the cloud's CRS {_crs(cloud_crs, source).name!r} is not "
                             f"perceive.plot.crs {stated.name!r}")
        crs_wkt = crs_wkt or stated.to_wkt()
    if crs_wkt is not None:
        check_metric_crs(crs_wkt, source)
    if plot.outline is None:
        placed = Georeference(PlotFrame(plot.origin_m[0], plot.origin_m[1], plot.rotation_deg),
                              crs_wkt)
    else:
        corners = read_outline(Path(plot.outline), crs_wkt)
        try:
            placed = Georeference(PlotFrame.from_outline(corners, grid), crs_wkt)
        except PlacementError as exc:
            raise InputError(plot.outline, str(exc)) from None
    if crs_wkt is not None and cloud_xy is not None:
        check_scale_at(crs_wkt, cloud_xy, source)
    return placed


def paddock_grid(settings: PerceiveParams, field: FieldGrid, crs_wkt: str | None,
                 source: str) -> FieldGrid:
    """The grid flights are perceived on: `perceive.grid` (its extent, or the sides of the plot
    outline in the clouds' CRS `crs_wkt`), else the synthesised `field`'s."""
    chosen = settings.grid
    if chosen is None:
        return field
    if chosen.extent_m is not None:
        extent = chosen.extent_m
    else:       # a measured outline: the whole cells nearest its sides
        corners = read_outline(Path(settings.plot.outline), crs_wkt)
        corners = corners[:-1] if np.allclose(corners[0], corners[-1]) else corners
        extent = [chosen.cell_m * max(1, round(float(np.hypot(*side)) / chosen.cell_m))
                  for side in (corners[1] - corners[0], corners[3] - corners[0])]
    cells = [e / chosen.cell_m for e in extent]
    if any(abs(n - round(n)) > 1e-6 * max(n, 1) or round(n) < 1 for n in cells):
        raise InputError("params.yaml perceive.grid", f"the paddock's sides {extent[0]:g} m x "
                         f"{extent[1]:g} m ({source}) are not whole numbers of "
                         f"{chosen.cell_m:g} m cells; choose cell_m to divide both")
    return FieldGrid(round(cells[0]), round(cells[1]), float(extent[0]), float(extent[1]))


def _read_geojson(path: Path, what: str) -> tuple[list[dict], str | None]:
    """A GeoJSON file's features (a bare geometry counts as one) and the CRS a legacy `crs`
    member names (None: RFC 7946's WGS 84)."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(str(path), f"no such {what}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(str(path), f"not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise InputError(str(path), f"not a GeoJSON object; expected a {what}")
    features = [f for f in data.get("features", [data]) if isinstance(f, dict)]
    named = data.get("crs", {}).get("properties", {}).get("name")
    return features, named


def _transform(path: Path, xy: np.ndarray, named: str | None, target_crs: str) -> np.ndarray:
    import pyproj

    source_crs = _crs(named, str(path)) if named else pyproj.CRS.from_epsg(4326)
    transformer = pyproj.Transformer.from_crs(source_crs, _crs(target_crs, str(path)),
                                              always_xy=True)
    x, y = transformer.transform(xy[:, 0], xy[:, 1])
    return np.column_stack([x, y])


def read_outline(path: Path, target_crs: str | None) -> np.ndarray:
    """The exterior ring of the one Polygon in a GeoJSON file, in `target_crs`. RFC 7946 files
    are WGS 84 longitude/latitude; a legacy `crs` member names another CRS."""
    features, named = _read_geojson(path, "plot outline (perceive.plot.outline)")
    geometries = [f.get("geometry", f) for f in features]
    polygons = [g for g in geometries if isinstance(g, dict) and g.get("type") == "Polygon"]
    if len(polygons) != 1:
        raise InputError(str(path), f"expected one Polygon (the plot), found {len(polygons)}")
    ring = np.asarray(polygons[0]["coordinates"][0], np.float64)[:, :2]
    if target_crs is None:
        if named is None:
            raise InputError(str(path), "the outline is WGS 84 (RFC 7946) but the clouds carry "
                             "no CRS; set perceive.plot.crs to the clouds' CRS")
        return ring
    return _transform(path, ring, named, target_crs)


def read_launch_points(path: Path, georeference: Georeference) -> dict[int | None, tuple[float,
                                                                                     float]]:
    """Launch points from a GeoJSON file of Point features, in plot metres: a Point with a
    `robot` property (a whole number) is that robot's, one without is every other robot's.
    Coordinates are WGS 84 (RFC 7946) or in the CRS a legacy `crs` member names."""
    features, named = _read_geojson(path, "launch points file (flight.launch_points)")
    if georeference.crs_wkt is None:
        raise InputError(str(path), "the field has no CRS, so map coordinates cannot be placed "
                         "on it; give flight.launch_m in plot metres instead")
    launches: dict[int | None, tuple[float, float]] = {}
    for number, feature in enumerate(features, start=1):
        geometry = feature.get("geometry", feature)
        if not isinstance(geometry, dict) or geometry.get("type") != "Point":
            kind = geometry.get("type") if isinstance(geometry, dict) else None
            raise InputError(str(path), f"feature {number}: a {kind} geometry; expected Points "
                             "(launch points)")
        robot = (feature.get("properties") or {}).get("robot")
        if robot is not None and (not isinstance(robot, int) or isinstance(robot, bool)
                                  or robot < 0):
            raise InputError(str(path), f"feature {number}: property robot {robot!r} is not a "
                             "robot number (a whole number >= 0)")
        if robot in launches:
            whose = "every robot" if robot is None else f"robot {robot}"
            raise InputError(str(path), f"feature {number}: a second launch point for {whose}")
        xy = np.asarray(geometry["coordinates"], np.float64)[None, :2]
        mapped = _transform(path, xy, named, georeference.crs_wkt)
        plot = georeference.frame.to_plot(np.column_stack([mapped, [0.0]]))[0]
        launches[robot] = (round(float(plot[0]), 3), round(float(plot[1]), 3))
    if not launches:
        raise InputError(str(path), "no launch points; expected Point features")
    return launches


def to_wgs84(xy: np.ndarray, georeference: Georeference) -> np.ndarray:
    """Plot-frame metres to WGS 84 longitude, latitude (RFC 7946 order)."""
    import pyproj

    if georeference.crs_wkt is None:
        raise ValueError("no CRS: the plot is in local metres")
    mapped = georeference.frame.to_cloud(xy)
    transformer = pyproj.Transformer.from_crs(pyproj.CRS.from_wkt(georeference.crs_wkt),
                                              pyproj.CRS.from_epsg(4326), always_xy=True)
    lon, lat = transformer.transform(mapped[:, 0], mapped[:, 1])
    return np.column_stack([lon, lat])


def write_geotiff(path: Path, bands: np.ndarray, grid: FieldGrid, georeference: Georeference,
                  descriptions: list[str]) -> None:
    """(k, rows, cols) maps in mm as a k-band float32 GeoTIFF on the plot's spot: the CRS and
    the affine transform of the plot frame (north-up when the rotation is 0)."""
    import rasterio
    from affine import Affine

    bands = np.asarray(bands, np.float32)
    raster = raster_view(bands)
    profile = {"driver": "GTiff", "width": raster.shape[2], "height": raster.shape[1],
               "count": raster.shape[0], "dtype": "float32", "nodata": np.nan,
               "transform": Affine(*georeference.frame.raster_transform(grid)),
               "crs": georeference.crs_wkt, "compress": "deflate"}
    with rasterio.Env(GTIFF_SRS_SOURCE="EPSG"), rasterio.open(path, "w", **profile) as out:
        out.write(raster)
        for band, text in enumerate(descriptions, start=1):
            out.set_band_description(band, text)
        out.update_tags(units="mm")


def field_georeference(plot: PlotParams, grid: FieldGrid, perceived: Path) -> Georeference:
    """Where the field is: the placement the last `perceive` run found (`perceived`, its
    georeference.json), else `perceive.plot` as params give it."""
    if perceived.exists():
        return Georeference.from_json(json.loads(perceived.read_text()))
    return resolve(plot, grid, None, "params.yaml perceive.plot")
