"""Paddocks of the independent generator (tests/paddocks.py: not the lidar stage's simulator)
through the `perceive` stage with the default params: uneven ground, a field-like sensor, bare
strips, holes, a paddock of its own size, and clouds in CRSs that would bend the metres."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from adapters import catalog
from adapters.pointclouds import write_cloud
from pasture.grid import FieldGrid
from stages import perceive
from tests.field_project import (
    UTM_ORIGIN,
    field_project,  # noqa: F401 (a fixture)
    run_stage,
    set_params,
    to_map,
)
from tests.paddocks import FIELD_LIKE, GROUNDS, IDEAL, Paddock, flight

PADDOCK = FieldGrid(60, 50, 12.0, 10.0)                   # 0.2 m cells


def perceive_paddocks(root: Path, capsys, clouds: dict[str, np.ndarray], grid: FieldGrid,
                      crs_wkt: str | None = None, **params) -> tuple[int, str]:
    folder = root / "flights"
    folder.mkdir(exist_ok=True)
    for old in folder.iterdir():
        old.unlink()
    for name, points in clouds.items():
        write_cloud(points, folder / name, crs_wkt=crs_wkt)
    cell = grid.cell_size_m[0]
    set_params(root, perceive={"input_dir": folder.name, "grid": {
        "cell_m": cell, "extent_m": [grid.extent_x_m, grid.extent_y_m]}, **params})
    return run_stage(perceive, capsys)


def perceived(root: Path) -> tuple[np.ndarray, dict]:
    maps = np.load(root / catalog.PERCEPTION / "heightmaps.npy")
    return maps, json.loads((root / catalog.PERCEPTION_METRICS).read_text())


@pytest.mark.parametrize(("sensor", "limit_mm"), [(IDEAL, 8.0), (FIELD_LIKE, 25.0)],
                         ids=["ideal", "field_like"])
def test_uneven_paddocks_perceive_within_the_limits_and_pass_every_gate(field_project, capsys,
                                                                         sensor, limit_mm):
    paddocks = {f"{ground}.laz": Paddock(PADDOCK, ground=ground, seed=k)
                for k, ground in enumerate(GROUNDS)}
    clouds = {name: flight(p, sensor, seed=10 + k) for k, (name, p) in
              enumerate(paddocks.items())}
    code, err = perceive_paddocks(field_project, capsys, clouds, PADDOCK)
    assert code == 0, err
    maps, metrics = perceived(field_project)
    assert metrics["statistic"] == "max_denoised" and metrics["flagged"] == []
    assert metrics["grid"] == {"rows": 60, "cols": 50, "extent_m": [12.0, 10.0]}
    for position, (name, paddock) in enumerate(sorted(paddocks.items())):
        error = maps[position] - 1000 * paddock.truth_m()
        rmse = float(np.sqrt(np.mean(error**2)))
        assert rmse <= limit_mm, (name, rmse)
        assert metrics["quality"][name]["bare_share"] == 0.0


def test_a_bare_strip_reads_zero_and_is_masked(field_project, capsys):
    paddock = Paddock(PADDOCK, ground="wavy", bare_strip_x_m=(4.0, 8.0), seed=3)
    clouds = {"ideal.laz": flight(paddock, IDEAL, seed=1),
              "field_like.laz": flight(paddock, FIELD_LIKE, seed=2)}
    assert perceive_paddocks(field_project, capsys, clouds, PADDOCK)[0] == 0
    maps, metrics = perceived(field_project)
    bare = np.load(field_project / catalog.PERCEPTION / "bare.npy")
    strip = paddock.bare_rows()
    inner = slice(strip.start + 1, strip.stop - 1)   # the wind and the trajectory blur the edges
    for position in range(2):
        assert abs(maps[position, inner].mean()) <= 5.0
        assert bare[position, inner].mean() >= 0.95
        assert not bare[position, :strip.start - 1].any()
        assert not bare[position, strip.stop + 1:].any()
    assert 0.2 < metrics["bare_share"] < 0.4


def test_a_hole_is_filled_up_to_the_gap_size_and_a_larger_one_is_a_gate(field_project,
                                                                       capsys):
    small = Paddock(PADDOCK, hole=(4.95, 5.65, 4.95, 5.65), seed=4)      # 3 x 3 cells
    large = Paddock(PADDOCK, hole=(2.95, 6.05, 2.95, 6.05), seed=4)      # 15 x 15
    assert perceive_paddocks(field_project, capsys, {"small.laz": flight(small, IDEAL, 1)},
                             PADDOCK)[0] == 0
    maps, metrics = perceived(field_project)
    filled = np.load(field_project / catalog.PERCEPTION / "filled.npy")[0]
    assert filled.sum() == small.hole_cells().sum() and (filled == small.hole_cells()).all()
    assert np.sqrt(np.mean((maps[0] - 1000 * small.truth_m())[filled] ** 2)) < 20
    code, err = perceive_paddocks(field_project, capsys,
                                  {"large.laz": flight(large, IDEAL, 1)}, PADDOCK)
    assert code == 2 and "largest gap 3.0" in err and "(max_gap_m" in err
    assert perceive_paddocks(field_project, capsys, {"large.laz": flight(large, IDEAL, 1)},
                             PADDOCK, on_bad_flight="flag")[0] == 0
    assert perceived(field_project)[1]["flagged"] == ["large.laz"]


def test_under_flag_no_single_flight_stops_a_run_of_many(field_project, capsys):
    good = Paddock(PADDOCK, seed=5)
    bare = dataclasses.replace(good, bare_strip_x_m=(0.0, 12.0))
    elsewhere = flight(good, IDEAL, 4) + [500.0, 0.0, 0.0]     # flown over another field
    clouds = {"a.laz": flight(good, IDEAL, 1), "b-bare.laz": flight(bare, IDEAL, 2),
              "c-elsewhere.laz": elsewhere, "d.laz": flight(good, IDEAL, 3)}
    code, err = perceive_paddocks(field_project, capsys, clouds, PADDOCK)
    assert code == 2 and "b-bare.laz: flight refused by the quality gates: bare cells 1.00" in err
    code, err = perceive_paddocks(field_project, capsys, clouds, PADDOCK, on_bad_flight="flag")
    assert code == 0, err
    maps, metrics = perceived(field_project)
    assert metrics["flagged"] == ["b-bare.laz"]
    assert list(metrics["refused"]) == ["c-elsewhere.laz"]
    assert metrics["refused"]["c-elsewhere.laz"].startswith("no points within the plot")
    assert maps.shape == (3, 60, 50) and (maps[1] == 0).all()


def test_a_40_by_25_m_paddock_at_a_quarter_metre_perceives_without_synthesize(field_project,
                                                                             capsys):
    grid = FieldGrid(160, 100, 40.0, 25.0)
    paddock = Paddock(grid, ground="wavy", seed=6)
    sparse = dataclasses.replace(IDEAL, pulses_per_m2=1500.0)
    code, err = perceive_paddocks(field_project, capsys, {"big.laz": flight(paddock, sparse, 1)},
                                  grid)
    assert code == 0, err
    maps, metrics = perceived(field_project)
    assert maps.shape == (1, 160, 100) and "prediction" not in metrics
    assert np.sqrt(np.mean((maps[0] - 1000 * paddock.truth_m()) ** 2)) <= 8.0
    import rasterio

    with rasterio.open(field_project / catalog.PERCEPTION / "geotiff" / "big.tif") as tif:
        assert (tif.width, tif.height) == (160, 100)


@pytest.mark.parametrize(("epsg", "named"), [
    (4978, "is geocentric"), (3857, "scales distances by"), (4326, "is geographic")])
def test_clouds_in_crss_that_bend_metres_are_refused_by_name(field_project, capsys, epsg,
                                                             named):
    import pyproj

    crs = pyproj.CRS.from_epsg(epsg)
    points = flight(Paddock(PADDOCK, seed=7), IDEAL, 1)
    origin = {4978: (-400_000.0, -4_700_000.0), 3857: (-10_420_000.0, 5_160_000.0),
              4326: (-93.6, 42.0)}[epsg]
    code, err = perceive_paddocks(field_project, capsys, {"f.laz": to_map(points, origin, 0.0)},
                                  PADDOCK, crs_wkt=crs.to_wkt(), plot={
                                      "origin_m": list(origin), "rotation_deg": 0.0,
                                      "outline": None, "crs": None})
    assert code == 2 and f"the cloud's CRS {crs.name!r} {named}" in err, err
    assert not (field_project / catalog.PERCEPTION).exists()


def test_a_utm_cloud_passes_the_scale_rule(field_project, capsys):
    import pyproj

    points = to_map(flight(Paddock(PADDOCK, seed=8), IDEAL, 1), UTM_ORIGIN, 20.0)
    code, err = perceive_paddocks(
        field_project, capsys, {"f.laz": points}, PADDOCK,
        crs_wkt=pyproj.CRS.from_epsg(32615).to_wkt(),
        plot={"origin_m": list(UTM_ORIGIN), "rotation_deg": 20.0, "outline": None, "crs": None})
    assert code == 0, err


def test_an_empty_cloud_with_a_crs_is_refused_as_empty(field_project, capsys):
    import pyproj

    code, err = perceive_paddocks(field_project, capsys, {"empty.las": np.empty((0, 3))},
                                  PADDOCK, crs_wkt=pyproj.CRS.from_epsg(32615).to_wkt())
    assert code == 2 and "empty.las: point cloud is empty" in err, err
