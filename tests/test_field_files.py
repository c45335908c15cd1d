"""Files from real fields through the stages: a georeferenced flight lands on its spot, and every
bad file of the corpus (tests/data, see PROVENANCE.md) or generated here ends its stage with exit
code 2 and a one-line message, writing nothing."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from adapters import catalog
from stages import growth, perceive, weather
from tests.field_project import (
    GRID,
    UTM_15N,
    UTM_ORIGIN,
    field_project,  # noqa: F401 (a fixture)
    flight_points,
    run_stage,
    set_params,
    to_map,
    true_fields,
    write_flights,
)

DATA = Path(__file__).parent / "data"


def perceived_rmse(root: Path) -> float:
    return json.loads((root / catalog.PERCEPTION_METRICS).read_text())["heightmap"]["rmse_mm"]


def local_flights() -> dict[str, np.ndarray]:
    truth = true_fields()
    return {f"day{day}.laz": flight_points(truth[day], seed=day, tilt_deg=2.0)
            for day in range(len(truth))}


def test_a_georeferenced_tilted_plot_gives_the_local_rmse_and_lands_on_its_spot(
        field_project, capsys):
    import pyproj
    import rasterio

    root = field_project
    flights = local_flights()
    write_flights(root / "local", flights)
    set_params(root, perceive={"input_dir": "local"})
    assert run_stage(perceive, capsys)[0] == 0
    local_rmse = perceived_rmse(root)
    assert 1.0 < local_rmse < 12.0
    rotation = 33.0
    mapped = {name: to_map(points, UTM_ORIGIN, rotation) for name, points in flights.items()}
    write_flights(root / "utm", mapped, crs_wkt=pyproj.CRS.from_user_input(UTM_15N).to_wkt())
    shutil.rmtree(root / catalog.PERCEPTION)
    set_params(root, perceive={"input_dir": "utm", "plot": {
        "origin_m": list(UTM_ORIGIN), "rotation_deg": rotation, "outline": None, "crs": None}})
    code, err = run_stage(perceive, capsys)
    assert code == 0, err
    assert perceived_rmse(root) == pytest.approx(local_rmse, abs=0.05)
    metrics = json.loads((root / catalog.PERCEPTION_METRICS).read_text())
    assert metrics["crs"] == "WGS 84 / UTM zone 15N"
    assert all(q["passed"] for q in metrics["quality"].values())
    assert metrics["quality"]["day0.laz"]["tilt_deg"] == pytest.approx(2.0, abs=0.05)
    with rasterio.open(root / catalog.PERCEPTION / "geotiff" / "day1.tif") as tif:
        assert tif.crs.to_epsg() == 32615 and tif.shape == (20, 20)
        band = tif.read(1)
        # the top-left pixel is plot cell (row 0, col 19): its centre at plot (0.25, 9.75) m
        x, y = tif.transform @ (0.5, 0.5)
        expected = to_map(np.array([[0.25, 9.75, 0.0]]), UTM_ORIGIN, rotation)[0]
        assert (x, y) == pytest.approx((expected[0], expected[1]), abs=1e-6)
    maps = np.load(root / catalog.PERCEPTION / "heightmaps.npy")
    np.testing.assert_allclose(band, maps[1].T[::-1], rtol=1e-6)
    lon, lat = pyproj.Transformer.from_crs(UTM_15N, "EPSG:4326", always_xy=True).transform(x, y)
    assert -93.7 < lon < -93.5 and 41.9 < lat < 42.1          # central Iowa, not off Africa


def test_an_outline_in_wgs84_places_the_plot_like_origin_and_rotation(field_project, capsys):
    import pyproj

    root = field_project
    rotation = -20.0
    mapped = {name: to_map(points, UTM_ORIGIN, rotation)
              for name, points in local_flights().items()}
    write_flights(root / "utm", mapped, crs_wkt=pyproj.CRS.from_user_input(UTM_15N).to_wkt())
    corners = to_map(np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0], [0, 0, 0.0]]),
                     UTM_ORIGIN, rotation)
    lon, lat = pyproj.Transformer.from_crs(UTM_15N, "EPSG:4326", always_xy=True).transform(
        corners[:, 0], corners[:, 1])
    outline = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {},
               "geometry": {"type": "Polygon", "coordinates": [np.column_stack(
                   [lon, lat]).tolist()]}}]}
    (root / "plot.geojson").write_text(json.dumps(outline))
    set_params(root, perceive={"input_dir": "utm", "plot": {
        "origin_m": [0.0, 0.0], "rotation_deg": 0.0, "outline": "plot.geojson", "crs": None}})
    code, err = run_stage(perceive, capsys)
    assert code == 0, err
    placed = json.loads((root / catalog.PERCEPTION / "georeference.json").read_text())["frame"]
    assert placed["origin_x"] == pytest.approx(UTM_ORIGIN[0], abs=1e-3)
    assert placed["origin_y"] == pytest.approx(UTM_ORIGIN[1], abs=1e-3)
    assert placed["rotation_deg"] == pytest.approx(rotation, abs=1e-4)
    assert perceived_rmse(root) < 12.0


def test_a_flagged_flight_is_kept_and_marked(field_project, capsys):
    root = field_project
    truth = true_fields()
    write_flights(root / "steep", {"day0.laz": flight_points(truth[0], 0, tilt_deg=20.0)})
    set_params(root, perceive={"input_dir": "steep"})
    code, err = run_stage(perceive, capsys)
    assert code == 2 and "flight refused by the quality gates: ground tilt 20.0 deg > 10" in err
    assert not (root / catalog.PERCEPTION).exists()
    set_params(root, perceive={"on_bad_flight": "flag"})
    assert run_stage(perceive, capsys)[0] == 0
    metrics = json.loads((root / catalog.PERCEPTION_METRICS).read_text())
    assert metrics["flagged"] == ["day0.laz"]
    assert metrics["quality"]["day0.laz"]["failed"] == ["ground tilt 20.0 deg > 10"]


def _bare_plot() -> np.ndarray:
    """Bare soil in the plot too: every plot point is a ground return."""
    points = flight_points(np.zeros((GRID.rows, GRID.cols)), seed=3)
    points[GRID.inside(points), 2] = 0.0
    return points


def _line_perimeter() -> np.ndarray:
    """Plot points plus a perimeter that is nearly one line: a 2 cm wide strip on one side."""
    points = flight_points(true_fields()[0], seed=4)
    plot = points[GRID.inside(points)]
    rng = np.random.default_rng(0)
    strip = np.column_stack([rng.uniform(0, 10, 3000), rng.uniform(-0.52, -0.5, 3000),
                             rng.normal(0, 0.004, 3000)])
    return np.vstack([plot, strip])


GENERATED_CLOUDS = {
    "bare.laz": (_bare_plot, "every one of the"),
    "line.laz": (_line_perimeter, "perimeter spread 0.0"),
    "far.laz": (lambda: flight_points(true_fields()[0], 5) + [500.0, 0.0, 0.0],
                "no points within the plot and its 1 m margin: the cloud spans x 498.50..511.50"),
}


@pytest.mark.parametrize("name", sorted(GENERATED_CLOUDS))
def test_generated_bad_flights_are_refused(field_project, capsys, name):
    make, fragment = GENERATED_CLOUDS[name]
    write_flights(field_project / "bad", {name: make()})
    set_params(field_project, perceive={"input_dir": "bad"})
    code, err = run_stage(perceive, capsys)
    assert code == 2 and fragment in err, err
    assert err.count("\n") == 1 and not (field_project / catalog.PERCEPTION).exists()
