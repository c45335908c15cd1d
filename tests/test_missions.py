"""Plans out: RFC 7946 GeoJSON in WGS 84 where the field has a CRS, local metres (not named
.geojson) where it has none, and the forecast maps as GeoTIFFs on the plot's spot."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from adapters.georeference import Georeference
from adapters.missions import write_plan_files
from adapters.settings.planning import build_airframe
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


def test_a_mapped_plan_gets_a_mission_per_robot_and_day_within_its_battery(tmp_path):
    import pyproj

    from adapters.ground_station import write_tour_files
    from pasture.planning.routing import Airframe, plan_tours
    from pasture.registry import get_router

    georeference = Georeference(PlotFrame(*UTM_ORIGIN, 30.0),
                                pyproj.CRS.from_user_input(UTM_15N).to_wkt())
    table = pd.DataFrame({"date": ["2020-06-02"] * 4 + ["2020-06-03"],
                          "robot": [0, 0, 1, 0, 0],
                          "x_m": [9.0, 1.0, 5.0, 9.0, 2.0], "y_m": [4.0, 1.0, 2.0, 1.0, 2.0]})
    points = table[["x_m", "y_m"]].to_numpy()
    airframe = Airframe(1.0, 2.0, 25.0, (0.0, 0.0))   # 25 s: day one needs 28.3 s for all 3
    tours = plan_tours(table["date"].to_numpy(), table["robot"].to_numpy(), points,
                       lambda _robot: airframe, get_router("exact"))
    assert [(t.date, t.robot) for t in tours] == [("2020-06-02", 0), ("2020-06-02", 1),
                                                  ("2020-06-03", 0)]
    first = tours[0]
    assert first.dropped == (3,)                           # the last chosen pick goes first
    assert sorted(first.picks) == [0, 1] and first.duration_s <= 25.0
    tours_dir = tmp_path / "plan"
    write_plan_files(table.assign(predicted_mm=100.0), tours_dir, {}, georeference, GRID,
                     forecast(), lambda out: write_tour_files(out, tours, points,
                                                               lambda _robot: airframe, 3.0,
                                                               georeference, {"router": "x"}))
    written = json.loads((tours_dir / "tours.json").read_text())
    assert written["routing"] == {"router": "x"}
    summary = written["tours"]
    assert [entry["dropped"] for entry in summary] == [[3], [], []]
    assert summary[0]["launch_m"] == [0.0, 0.0]
    assert all(entry["duration_s"] <= entry["battery_s"] for entry in summary)
    plan = json.loads((tours_dir / "missions/2020-06-02/robot0.plan").read_text())
    assert [item["command"] for item in plan["mission"]["items"]] == [22, 16, 16, 20]
    lines = json.loads((tours_dir / "tours.geojson").read_text())["features"]
    assert len(lines) == 3 and lines[0]["geometry"]["type"] == "LineString"
    waypoint_lonlat = [item["params"][5:3:-1] for item in plan["mission"]["items"][1:3]]
    np.testing.assert_allclose(lines[0]["geometry"]["coordinates"][1:3], waypoint_lonlat,
                               atol=1e-8)
    assert (tours_dir / "missions/2020-06-03/robot0.waypoints").read_text().startswith(
        "QGC WPL 110")
    # a robot whose every pick is out of its battery's reach stays on the ground
    short = Airframe(1.0, 2.0, 5.0, (0.0, 0.0))
    grounded = plan_tours(np.array(["2020-06-02"]), np.array([0]), np.array([[9.0, 4.0]]),
                          lambda _robot: short, get_router("exact"))
    write_tour_files(tmp_path, grounded, np.array([[9.0, 4.0]]), lambda _robot: short, 3.0,
                     georeference, {})
    assert json.loads((tmp_path / "tours.json").read_text())["tours"][0]["dropped"] == [0]
    assert not (tmp_path / "missions").exists()
    assert json.loads((tmp_path / "tours.geojson").read_text())["features"] == []


def test_a_team_file_may_give_each_robot_its_own_airframe(tmp_path):
    from adapters.missions import read_airframes, read_team
    from pasture.errors import InputError
    from pasture.planning.routing import Airframe

    default = Airframe(3.0, 5.0, 900.0, (-2.0, -2.0))
    team = tmp_path / "team.csv"
    team.write_text("noise_mm,cost,speed_m_s,battery_s\n2.0,1.0,6.0,300\n4.0,0.5,1.5,1200\n")
    assert len(read_team(team)) == 2
    fast, slow = read_airframes(team, default)
    assert (fast.speed_m_s, fast.battery_s, fast.hover_s) == (6.0, 300.0, 5.0)
    assert (slow.speed_m_s, slow.battery_s, slow.launch_m) == (1.5, 1200.0, (-2.0, -2.0))
    plain = tmp_path / "plain.csv"
    plain.write_text("noise_mm,cost\n2.0,1.0\n")
    assert read_airframes(plain, default) == [default]
    bad = tmp_path / "bad.csv"
    bad.write_text("noise_mm,cost,battery_s\n2.0,1.0,300\n2.0,1.0,lots\n")
    with pytest.raises(InputError, match=r"bad.csv:3: column battery_s: 'lots' is not a number"):
        read_airframes(bad, default)
    zero = tmp_path / "zero.csv"
    zero.write_text("noise_mm,cost,speed_m_s\n2.0,1.0,0\n")
    with pytest.raises(InputError, match=r"zero.csv.*speed > 0"):
        read_airframes(zero, default)


def test_a_team_file_may_let_each_robot_measure_several_picks_a_day(tmp_path):
    from adapters.missions import read_team
    from pasture.errors import InputError

    team = tmp_path / "team.csv"
    team.write_text("noise_mm,cost,picks_per_day\n2.0,1.0,8\n4.0,0.5,3\n")
    assert read_team(team).capacity.tolist() == [8, 3]
    plain = tmp_path / "plain.csv"
    plain.write_text("noise_mm,cost\n2.0,1.0\n")
    assert read_team(plain).capacity.tolist() == [1]
    for value in ("2.5", "0", "many"):
        bad = tmp_path / "bad.csv"
        bad.write_text(f"noise_mm,cost,picks_per_day\n2.0,1.0,1\n2.0,1.0,{value}\n")
        with pytest.raises(InputError, match=rf"bad.csv:3: column picks_per_day: '{value}' is "
                                             "not a whole number >= 1"):
            read_team(bad)


def test_launch_points_on_the_map_become_plot_metres_per_robot(tmp_path):
    import pyproj

    from adapters.georeference import read_launch_points, to_wgs84
    from pasture.errors import InputError

    georeference = Georeference(PlotFrame(*UTM_ORIGIN, 30.0),
                                pyproj.CRS.from_user_input(UTM_15N).to_wkt())
    everyone, second = to_wgs84(np.array([[-3.0, -1.5], [12.0, 6.0]]), georeference)
    points = tmp_path / "launch.geojson"
    points.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": list(everyone)},
         "properties": {}},
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": list(second)},
         "properties": {"robot": 2}}]}))
    launches = read_launch_points(points, georeference)
    assert launches == {None: pytest.approx((-3.0, -1.5), abs=1e-3),
                        2: pytest.approx((12.0, 6.0), abs=1e-3)}
    with pytest.raises(InputError, match="the field has no CRS"):
        read_launch_points(points, Georeference(PlotFrame(0, 0, 0), None))
    line = tmp_path / "line.geojson"
    line.write_text(json.dumps({"type": "LineString", "coordinates": [list(everyone)] * 2}))
    with pytest.raises(InputError, match="line.geojson: feature 1: a LineString geometry"):
        read_launch_points(line, georeference)
    twice = tmp_path / "twice.geojson"
    twice.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": list(second)},
         "properties": {"robot": 1}}] * 2}))
    with pytest.raises(InputError, match="feature 2: a second launch point for robot 1"):
        read_launch_points(twice, georeference)


def test_routing_reports_the_picks_a_battery_drops_and_the_utility_left(tmp_path):
    from adapters.params import load_params
    from flows.deployment import route_plan
    from adapters.missions import plan_table
    from pasture.planning.deployment import Deployment
    from pasture.planning.objectives import VarianceReduction
    from pasture.registry import get_policy
    from pasture.planning.problem import Budget, Instance, Robots
    from pasture.planning.routing import flown_picks

    rng = np.random.default_rng(3)
    variance = rng.uniform(10, 400, (4, 20, 10))
    team = Robots(np.full(2, 3.0), np.ones(2), np.array([4, 4]))
    instance = Instance(np.full_like(variance, 100.0), variance, team, Budget(8, 2), 0.5)
    objective = VarianceReduction(footprint_m=1.0, tau_days=2.0, reference_mm=10.0,
                                  emphasis_days=None)
    plan = get_policy("intermittent_submodular").plan(instance, objective, rng)
    assert len(plan) == 16 and np.bincount(plan.robot).max() == 8
    dates = ["2020-06-02", "2020-06-03", "2020-06-04", "2020-06-05"]
    table = plan_table(plan, instance.mean_mm, np.sqrt(variance), dates, team, 0.5)
    flight = load_params().flight.model_copy(update={"router": "exact", "battery_s": 16.0,
                                                     "speed_m_s": 2.0, "hover_s": 2.0})
    tours, routing = route_plan(flight, [build_airframe(flight)] * 2, table,
                                Deployment(instance, objective, plan))
    flown = flown_picks(len(table), tours)
    assert routing["picks_dropped"] == sum(len(t.dropped) for t in tours) == (~flown).sum() > 0
    assert all(len(t.picks) + len(t.dropped) == 4 and t.duration_s <= 16.0 for t in tours)
    assert routing["utility_planned"] == pytest.approx(objective.value(instance, plan), abs=1e-6)
    assert routing["utility_flown"] == pytest.approx(
        objective.value(instance, plan.subset(flown)), abs=1e-6)
    assert routing["utility_flown"] < routing["utility_planned"]
