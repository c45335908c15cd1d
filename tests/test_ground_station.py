"""Ground-station mission files of a tour, checked against the formats' documented structure;
the waypoint text is read back with pymavlink, the MAVLink project's own library."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pymavlink import mavutil, mavwp

from adapters.ground_station import Mission, qgc_plan, tour_feature, waypoint_text

LAUNCH = (-93.65, 42.03)                      # longitude, latitude (Ames, Iowa)
PICKS = np.array([[-93.6501, 42.0301], [-93.6499, 42.0302], [-93.6502, 42.03005]])


def mission() -> Mission:
    return Mission(LAUNCH, PICKS, height_m=3.0, hover_s=4.0, speed_m_s=2.5)


def test_the_plan_file_has_qgroundcontrols_structure():
    plan = json.loads(json.dumps(qgc_plan(mission())))        # plain JSON, no NaN
    assert (plan["fileType"], plan["version"], plan["groundStation"]) == (
        "Plan", 1, "QGroundControl")
    body = plan["mission"]
    assert body["version"] == 2 and body["plannedHomePosition"] == [42.03, -93.65, 0.0]
    assert {"firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed"} <= body.keys()
    items = body["items"]
    assert [item["command"] for item in items] == [22, 16, 16, 16, 20]
    assert [item["doJumpId"] for item in items] == [1, 2, 3, 4, 5]
    assert all(item["type"] == "SimpleItem" and len(item["params"]) == 7 for item in items)
    for item, (lon, lat) in zip(items[1:4], PICKS, strict=True):
        hold, *_, latitude, longitude, height = item["params"]
        assert (hold, latitude, longitude, height) == (4.0, lat, lon, 3.0)
        assert item["frame"] == 3 and item["params"][3] is None    # relative height, free yaw
    assert items[0]["params"][4:] == [42.03, -93.65, 3.0]        # take off over the launch
    assert plan["geoFence"]["version"] == 2 and plan["rallyPoints"]["version"] == 2


def test_pymavlink_reads_the_waypoint_file_back(tmp_path):
    path = tmp_path / "robot0.waypoints"
    text = waypoint_text(mission())
    assert text.splitlines()[0] == "QGC WPL 110"
    assert all(len(line.split("\t")) == 12 for line in text.splitlines()[1:])
    path.write_text(text)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == 6                        # home, take-off, 3 picks, RTL
    home, takeoff, *picks, back = (loader.wp(k) for k in range(6))
    assert (home.command, home.frame, home.current) == (16, 0, 1)
    assert (takeoff.command, takeoff.z) == (mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 3.0)
    for item, (lon, lat) in zip(picks, PICKS, strict=True):
        assert item.command == mavutil.mavlink.MAV_CMD_NAV_WAYPOINT
        assert item.frame == mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        assert (item.param1, item.z) == (4.0, 3.0)
        assert (item.x, item.y) == pytest.approx((lat, lon), abs=1e-7)
    assert back.command == mavutil.mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH


def test_the_tour_is_a_closed_rfc_7946_line_from_the_launch():
    feature = tour_feature(mission(), {"robot": 0})
    coordinates = feature["geometry"]["coordinates"]
    assert feature["geometry"]["type"] == "LineString"
    assert coordinates[0] == coordinates[-1] == [-93.65, 42.03]   # longitude first
    assert coordinates[1:-1] == PICKS.tolist()
    assert all(-180 <= lon <= 180 and -90 <= lat <= 90 for lon, lat in coordinates)
