"""Files from real fields through the stages: a georeferenced flight lands on its spot, and every
bad file of the corpus (tests/data, see PROVENANCE.md) or generated here ends its stage with exit
code 2 and a one-line message, writing nothing."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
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
    assert metrics["quality"]["day0.laz"]["tilt_deg"] == pytest.approx(2.0, abs=0.1)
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
    assert code == 2 and "flight refused by the quality gates: ground tilt 20." in err
    assert "deg > 10 (max_tilt_deg)" in err
    assert not (root / catalog.PERCEPTION).exists()
    set_params(root, perceive={"on_bad_flight": "flag"})
    assert run_stage(perceive, capsys)[0] == 0
    metrics = json.loads((root / catalog.PERCEPTION_METRICS).read_text())
    assert metrics["flagged"] == ["day0.laz"]
    [failed] = metrics["quality"]["day0.laz"]["failed"]
    assert failed.startswith("ground tilt 20.") and failed.endswith("> 10 (max_tilt_deg)")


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
    "bare.laz": (_bare_plot, "bare cells 1.00 > 0.5 (max_bare_share: the plot is bare"),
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


# every real cloud of the corpus through `perceive` on the default 10 m plot at (0, 0)
REAL_CLOUD_OUTCOMES = {
    "las/1_4_w_evlr.laz": "has axes in US survey foot; heights and the grid are metres",
    "las/autzen.las": "LAS scale 0.01 foot (0.003048 m) is coarser than the 0.001 m allowed",
    "las/file_with_both_wkt_and_geotiff_vlrs.las": "'NAD83_2011_Nebraska_ft' has axes in US",
    "las/simple1_3.las": "no points within the plot and its 1 m margin: the cloud spans x "
                         "-235434.52..-234935.84, y 5800843.14..5800946.25; the plot spans x "
                         "-1.00..11.00",
    "las/simple1_4.las": "'Geographic Coordinate System' is geographic (degrees)",
    "las/test1_4.las": "'NAD83(HARN) / New Mexico Central (ftUS)' has axes in US survey foot",
    "las/vegetation_1_3.las": "no points within the plot and its 1 m margin: the cloud spans x "
                              "-98451.21..-98447.45",
    "ply/open3d_test_sample_ascii.ply": "cloth ground points: the points lie on one line",
    "ply/pdal_simple_text.ply": "perimeter points 1 < 100 (min_perimeter_points",
    "ply/pdal_text_extradim.ply": "no points within the plot",
    "ply/trimesh_metadata.ply": "cloth ground filter: fewer than 3 ground points found",
}
SCALE_REFUSED = ["extrabytes.las", "plane.laz", "simple.copc.laz", "simple.las", "simple.laz",
                 "simple1_1.las", "unregistered_extra_bytes.las"]
REAL_CLOUD_OUTCOMES |= {f"las/{name}": "LAS scale 0.01 m is coarser" for name in SCALE_REFUSED}


def run_one_cloud(root: Path, relative: str, capsys, **perceive_params) -> tuple[int, str]:
    folder = root / ("in-" + relative.replace("/", "-").replace(".", "-"))
    folder.mkdir()
    shutil.copy(DATA / relative, folder / Path(relative).name)
    set_params(root, perceive={"input_dir": folder.name, **perceive_params})
    return run_stage(perceive, capsys)


def test_every_real_cloud_is_read_or_refused_with_its_reason(field_project, capsys):
    assert sorted(REAL_CLOUD_OUTCOMES) == sorted(
        f"{p.parent.name}/{p.name}" for p in [*DATA.glob("las/*"), *DATA.glob("ply/*")])
    for relative, fragment in sorted(REAL_CLOUD_OUTCOMES.items()):
        code, err = run_one_cloud(field_project, relative, capsys)
        assert code == 2 and fragment in err, (relative, err)
        assert err.startswith("error: ") and err.count("\n") == 1
    assert not (field_project / catalog.PERCEPTION).exists()


def test_real_clouds_placed_on_a_plot_inside_them(field_project, capsys):
    """Placed where they have points, at their 1 cm scale: a flat plane is all ground; a
    vegetation cloud has no bare perimeter, so its ground fit is refused by the gates."""
    from pasture.grid import FieldGrid
    from tests.field_project import write_heightmaps

    write_heightmaps(field_project, FieldGrid(10, 10, 1.0, 1.0))
    plot = {"origin_m": [1423215.14, 4189097.1], "rotation_deg": 0.0, "outline": None,
            "crs": None}
    code, err = run_one_cloud(field_project, "las/plane.laz", capsys, max_las_scale_m=0.01,
                              crop_margin_m=0.5, plot=plot)
    assert code == 2 and "bare cells 1.00 > 0.5 (max_bare_share" in err
    write_heightmaps(field_project, FieldGrid(20, 40, 2.0, 4.0))
    plot["origin_m"] = [-98450.3, -55974.4]
    code, err = run_one_cloud(field_project, "las/vegetation_1_3.las", capsys,
                              max_las_scale_m=0.01, crop_margin_m=0.5, plot=plot,
                              ground_sigmas=None)
    assert code == 2 and "refused by the quality gates: " in err and "ground residual" in err


def test_a_cloud_crs_that_contradicts_params_is_refused(field_project, capsys):
    import pyproj

    write_flights(field_project / "utm", {"day0.laz": to_map(
        flight_points(true_fields()[0], 0), UTM_ORIGIN, 0.0)},
        crs_wkt=pyproj.CRS.from_user_input(UTM_15N).to_wkt())
    set_params(field_project, perceive={"input_dir": "utm", "plot": {
        "origin_m": list(UTM_ORIGIN), "rotation_deg": 0.0, "outline": None,
        "crs": "EPSG:32614"}})
    code, err = run_stage(perceive, capsys)
    assert code == 2 and "the cloud's CRS 'WGS 84 / UTM zone 15N' is not perceive.plot.crs " \
                         "'WGS 84 / UTM zone 14N'" in err


# --- weather: the real .met corpus and bad files through the `weather` stage --------------------
REAL_MET = {  # file: (first date, latitude, estimated columns, ignored columns)
    "daymet_ames_test.met": ("2000-01-01", 42.03534, [], []),
    "hamilton.met": ("2020-01-01", -37.6486, [], ["code"]),
    "iem_ia0200.met": ("1989-01-01", 42.0, ["vp"], []),
    "merredin_ppd.met": ("1975-01-01", -31.4769, ["vp"], []),
    "roma.met": ("2020-01-01", -26.5477, [], ["code"]),
    "weaana_demo3.met": ("2020-03-03", -33.05, ["vp"], []),
}


def test_every_real_weather_file_goes_through_the_weather_stage(field_project, capsys):
    import pandas as pd

    folder = field_project / "weather"
    shutil.copytree(DATA / "weather", folder)
    (folder / "roma.met").rename(folder / "roma.MET")           # the extension in any case
    set_params(field_project, weather={"input_dir": "weather"})
    code, err = run_stage(weather, capsys)
    assert code == 0, err
    metrics = json.loads((field_project / catalog.WEATHER_METRICS).read_text())
    assert metrics["sites"] == sorted(Path(name).stem for name in REAL_MET)
    table = pd.read_parquet(field_project / catalog.WEATHER)
    for name, (first, latitude, estimated, ignored) in REAL_MET.items():
        site = metrics["per_site"][Path(name).stem]
        assert (site["latitude"], site["estimated"], site["ignored_columns"]) == (
            latitude, estimated, ignored), name
        days = table[table["site"] == Path(name).stem]
        assert len(days) == 100 and str(days["date"].iloc[0].date()) == first
        assert days[["radn", "maxt", "mint", "rain", "vp"]].notna().all().all()
    assert metrics["per_site"]["iem_ia0200"]["longitude"] is None     # absent: null, not NaN
    assert metrics["per_site"]["hamilton"]["absent"] == ["wind", "swe"]


def bad_met(name: str) -> str:
    """A real file made bad in one way: its text with one change."""
    hamilton = (DATA / "weather" / "hamilton.met").read_text().splitlines()
    first_row = next(i for i, line in enumerate(hamilton) if line.startswith("2020   1 "))
    changes = {
        "fahrenheit.met": lambda lines: [line.replace("(oC)  (oC)", "(oF)  (oF)")
                                         for line in lines],
        "inverted.met": lambda lines: lines[:first_row] + [
            "2020   1   29.9   4.9  26.5   0.0   7.1  10.7 400020"] + lines[first_row + 1:],
        "repeated.met": lambda lines: lines[:first_row + 1] + lines[first_row:],
        # the column names in the other order, as the FAO grassland files have them
        "transposed.met": lambda lines: [line.replace("maxt   mint", "mint   maxt")
                                         for line in lines],
        "short-row.met": lambda lines: lines[:first_row] + ["2020 1 29.9"]
                                        + lines[first_row + 1:],
        "no-rain.met": lambda lines: [line.replace(" rain", " rian") for line in lines],
    }
    return "\n".join(changes[name](hamilton)) + "\n"


BAD_MET = {
    "fahrenheit.met": "column 'maxt': unit (oF) is not degC or one of its spellings",
    "inverted.met": "1 day-level defects: line 24 (2020-01-01): mint 26.5 > maxt 4.9",
    "repeated.met": "1 day-level defects: line 25 (2020-01-01): date 2020-01-01 repeats",
    "transposed.met": "maxt is below mint on 100 of 100 days: the maxt and mint columns look "
                      "swapped; set weather.repair: swap",
    "short-row.met": "expected 9 values (year day radn maxt mint rain evap vp code), got 3",
    "no-rain.met": "missing required columns ['rain']",
    "binary.met": "not a UTF-8 text file",
}


@pytest.mark.parametrize("name", sorted(BAD_MET))
def test_bad_weather_files_end_the_stage_with_one_line(field_project, capsys, name):
    folder = field_project / "bad-weather"
    folder.mkdir()
    if name == "binary.met":
        (folder / name).write_bytes(bytes(range(256)))
    else:
        (folder / name).write_text(bad_met(name))
    set_params(field_project, weather={"input_dir": "bad-weather"})
    code, err = run_stage(weather, capsys)
    assert code == 2 and BAD_MET[name] in err, err
    assert err.count("\n") == 1 and not (field_project / catalog.WEATHER).exists()


def test_fill_refuses_transposed_columns_rather_than_inventing_temperatures(field_project,
                                                                              capsys):
    folder = field_project / "transposed"
    folder.mkdir()
    (folder / "transposed.met").write_text(bad_met("transposed.met"))
    set_params(field_project, weather={"input_dir": "transposed", "repair": "fill"})
    code, err = run_stage(weather, capsys)
    assert code == 2 and BAD_MET["transposed.met"] in err and err.count("\n") == 1, err
    set_params(field_project, weather={"input_dir": "transposed", "repair": "swap"})
    assert run_stage(weather, capsys)[0] == 0
    table = pd.read_parquet(field_project / catalog.WEATHER)
    assert (table["maxt"] > table["mint"]).all() and table["repaired"].all()
    metrics = json.loads((field_project / catalog.WEATHER_METRICS).read_text())
    assert metrics["per_site"]["transposed"]["repaired"] == [
        {"action": "swapped", "days": 100, "first": "2020-01-01", "last": "2020-04-09",
         "line": 24, "problem": "mint > maxt"}]


def test_repair_lets_a_defective_file_through_and_lists_the_days(field_project, capsys):
    folder = field_project / "repairable"
    folder.mkdir()
    (folder / "inverted.met").write_text(bad_met("inverted.met"))
    set_params(field_project, weather={"input_dir": "repairable", "repair": "swap"})
    assert run_stage(weather, capsys)[0] == 0
    metrics = json.loads((field_project / catalog.WEATHER_METRICS).read_text())
    assert metrics["repaired_days"] == 1
    assert metrics["per_site"]["inverted"]["repaired"] == [
        {"action": "swapped", "days": 1, "first": "2020-01-01", "last": "2020-01-01",
         "line": 24, "problem": "mint > maxt"}]


# --- APSIM outputs through the `growth` stage ---------------------------------------------------
BAD_APSIM = {
    "apsimngpy-maize-harvest.db": "a median 3",
    "corrupt.db": "not a readable APSIM DataStore (sqlite: file is not a database)",
    "garbage.csv": "not a readable CSV export",
    "missing.db": "APSIM output not found",
}


@pytest.mark.parametrize("name", sorted(BAD_APSIM))
def test_bad_apsim_outputs_end_the_growth_stage_with_one_line(field_project, capsys, name):
    path = field_project / name
    if name == "apsimngpy-maize-harvest.db":
        shutil.copy(DATA / "apsim" / name, path)
    elif name == "corrupt.db":
        path.write_bytes(b"\x00" * 4096)
    elif name == "garbage.csv":
        path.write_bytes(bytes(range(256)) * 3)
    columns = {"date": "Clock.Today", "green_dm_kg_ha": "Maize.AboveGround.Wt",
               "harvested_kg_ha": None, "lai": None, "soil_water": None,
               "site": "SimulationName"}
    set_params(field_project, growth={"backend": "apsim", "apsim": {
        "path": name, "table": "Report", "checkpoint": "Current", "columns": columns}})
    code, err = run_stage(growth, capsys)
    assert code == 2 and BAD_APSIM[name] in err, err
    assert err.count("\n") == 1 and not (field_project / catalog.YIELDS).exists()


def test_flights_of_one_run_share_one_crs(field_project, capsys):
    import pyproj

    folder = field_project / "mixed"
    points = to_map(flight_points(true_fields()[0], 0), UTM_ORIGIN, 0.0)
    write_flights(folder, {"day0.laz": points}, crs_wkt=pyproj.CRS.from_epsg(32615).to_wkt())
    write_flights(field_project / "other", {"day1.laz": points},
                  crs_wkt=pyproj.CRS.from_epsg(32614).to_wkt())
    shutil.copy(field_project / "other" / "day1.laz", folder / "day1.laz")
    set_params(field_project, perceive={"input_dir": "mixed", "plot": {
        "origin_m": list(UTM_ORIGIN), "rotation_deg": 0.0, "outline": None, "crs": None}})
    code, err = run_stage(perceive, capsys)
    assert code == 2 and "day1.laz: its CRS differs from the first flight's" in err


def test_a_farm_table_is_set_beside_an_apsim_report_s_harvests(field_project, capsys):
    from tests.test_growth import write_apsim_db

    write_apsim_db(field_project / "farm.db")          # a harvest on 2009-04-06 in each run
    folder = field_project / catalog.MANAGEMENT_DIR
    folder.mkdir(parents=True)
    (folder / "farm.csv").write_text("date,event,residual_kg_ha\n2009-04-05,mow,1000\n"
                                     "2009-04-09,graze,1100\n")
    columns = {"date": "Clock.Today", "green_dm_kg_ha": "AGPTallFescue.AboveGroundLiveWt",
               "harvested_kg_ha": "AGPTallFescue.HarvestedWt", "lai": None,
               "soil_water": None, "site": "SimulationName"}
    set_params(field_project, growth={
        "backend": "apsim", "management": "data/raw/management/farm.csv",
        "apsim": {"path": "farm.db", "table": "Report", "checkpoint": "Current",
                  "columns": columns}})
    code, err = run_stage(growth, capsys)
    assert code == 0, err
    metrics = json.loads((field_project / catalog.GROWTH_METRICS).read_text())
    assert metrics["management_table"] == "data/raw/management/farm.csv"
    assert metrics["apsim"]["management_beside_harvests"] == {
        "years": [2009], "events_with_a_harvest": 1, "events_without": ["2009-04-09"],
        "harvests_without_an_event": []}
    (folder / "farm.csv").write_text("date,event,residual_kg_ha\n2010-05-01,mow,1000\n")
    code, err = run_stage(growth, capsys)
    assert code == 2 and "farm.csv: years [2010] are not in the growth run (2009-2009)" in err
    assert err.count("\n") == 1
