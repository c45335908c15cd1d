"""Plans out: RFC 7946 GeoJSON in WGS 84 where the field has a CRS, local metres (not named
.geojson) where it has none, and the forecast maps as GeoTIFFs on the plot's spot."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from adapters.georeference import Georeference
from adapters.missions import write_plan_files
from pasture.grid import FieldGrid
from pasture.perception.placement import PlotFrame
from tests.field_project import UTM_15N, UTM_ORIGIN, to_map

GRID = FieldGrid(20, 10, 10.0, 5.0)


def plan_table() -> pd.DataFrame:
    return pd.DataFrame({"date": ["2020-06-02", "2020-06-03"], "robot": [0, 1],
                         "x_m": [0.25, 9.75], "y_m": [0.25, 4.75], "predicted_mm": [101.0, 99.5]})


def forecast() -> tuple[np.ndarray, np.ndarray, list[str]]:
    mean = np.arange(2 * 20 * 10, dtype=float).reshape(2, 20, 10)
    return mean, np.ones_like(mean), ["2020-06-02", "2020-06-03"]


def test_a_plan_on_a_mapped_field_is_wgs84_geojson(tmp_path):
    import pyproj
    import rasterio

    rotation = 30.0
    georeference = Georeference(PlotFrame(*UTM_ORIGIN, rotation),
                                pyproj.CRS.from_user_input(UTM_15N).to_wkt())
    write_plan_files(plan_table(), tmp_path / "plan", {"policy": "intermittent"}, georeference,
                     GRID, forecast())
    data = json.loads((tmp_path / "plan/plan.geojson").read_text())
    assert data["type"] == "FeatureCollection" and "crs" not in data      # RFC 7946: WGS 84
    mapped = to_map(np.array([[0.25, 0.25, 0], [9.75, 4.75, 0]]), UTM_ORIGIN, rotation)
    lon, lat = pyproj.Transformer.from_crs(UTM_15N, "EPSG:4326", always_xy=True).transform(
        mapped[:, 0], mapped[:, 1])
    coordinates = [f["geometry"]["coordinates"] for f in data["features"]]
    np.testing.assert_allclose(coordinates, np.column_stack([lon, lat]), atol=1e-8)
    assert -94 < coordinates[0][0] < -93 and 41.9 < coordinates[0][1] < 42.1
    table = pd.read_csv(tmp_path / "plan/plan.csv")
    np.testing.assert_allclose(table[["longitude", "latitude"]], coordinates, atol=1e-8)
    with rasterio.open(tmp_path / "plan/forecast_mean.tif") as tif:
        assert tif.crs.to_epsg() == 32615 and tif.count == 2 and tif.shape == (10, 20)
        assert tif.descriptions == ("2020-06-02", "2020-06-03")
        # the pixel at raster (row 9, col 0) is plot cell (0, 0), by the plot's corner
        assert tif.read(2)[9, 0] == forecast()[0][1, 0, 0]
        x, y = tif.transform @ (0.5, 9.5)
        corner = to_map(np.array([[0.25, 0.25, 0]]), UTM_ORIGIN, rotation)[0]
        assert (x, y) == pytest.approx((corner[0], corner[1]), abs=1e-6)


def test_a_plan_on_a_field_without_crs_stays_in_local_metres(tmp_path):
    write_plan_files(plan_table(), tmp_path / "plan", {}, Georeference(PlotFrame(0, 0, 0), None),
                     GRID, forecast())
    assert sorted(p.name for p in (tmp_path / "plan").iterdir()) == [
        "forecast_mean.tif", "forecast_std.tif", "plan.csv", "plan.local.json"]
    data = json.loads((tmp_path / "plan/plan.local.json").read_text())
    assert "not WGS 84" in data["properties"]["coordinates"]
    assert [f["geometry"]["coordinates"] for f in data["features"]] == [[0.25, 0.25],
                                                                       [9.75, 4.75]]
