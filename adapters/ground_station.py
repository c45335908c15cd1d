"""A robot's tour of a day as the files ground stations load: QGroundControl's `.plan` JSON,
the MAVLink waypoint text format (`QGC WPL 110`, which QGroundControl, Mission Planner and
MAVProxy read) and an RFC 7946 GeoJSON LineString in WGS 84 (for QGIS and web maps).

Every mission is take-off at the launch point to the flight height, one waypoint per pick at
that height holding `hover_s` seconds to measure, and return to launch. Heights are relative
to the launch point (MAVLink's `MAV_FRAME_GLOBAL_RELATIVE_ALT`); coordinates are WGS 84
degrees, latitude first in the mission formats as they specify and longitude first in GeoJSON.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adapters.georeference import Georeference, to_wgs84
from pasture.planning.routing import Airframe, DayTour

#: MAVLink's MAV_CMD and MAV_FRAME values the missions use.
MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_TAKEOFF = 16, 20, 22
MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT = 0, 3
#: MAV_AUTOPILOT_GENERIC and MAV_TYPE_QUADROTOR: QGroundControl then offers any firmware.
FIRMWARE_GENERIC, VEHICLE_QUADROTOR = 0, 2
COORDINATE_DECIMALS = 8                 # about 1 mm
TOURS_FILE = "tours.json"


@dataclass(frozen=True)
class MissionItem:
    command: int
    frame: int
    params: tuple[float, ...]           # MAVLink's param1..param7 (5, 6, 7: lat, lon, height)


@dataclass(frozen=True)
class Mission:
    """One robot's flight of one day, in WGS 84 (`lonlat` (P, 2) of the picks in order)."""

    launch_lonlat: tuple[float, float]
    lonlat: np.ndarray
    height_m: float
    hover_s: float
    speed_m_s: float

    @property
    def home(self) -> tuple[float, float]:
        """The launch point's latitude and longitude, rounded as every file writes them."""
        lon, lat = (round(float(v), COORDINATE_DECIMALS) for v in self.launch_lonlat)
        return lat, lon

    def items(self) -> list[MissionItem]:
        """Take-off, a waypoint per pick holding `hover_s`, return to launch."""
        lat0, lon0 = self.home
        items = [MissionItem(MAV_CMD_NAV_TAKEOFF, MAV_FRAME_GLOBAL_RELATIVE_ALT,
                             (0.0, 0.0, 0.0, float("nan"), lat0, lon0, self.height_m))]
        for lon, lat in np.round(np.asarray(self.lonlat, np.float64).reshape(-1, 2),
                                 COORDINATE_DECIMALS):
            items.append(MissionItem(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                     (self.hover_s, 0.0, 0.0, float("nan"), float(lat),
                                      float(lon), self.height_m)))
        items.append(MissionItem(MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 (0.0,) * 7))
        return items


def qgc_plan(mission: Mission) -> dict[str, object]:
    """QGroundControl's Plan file (fileType "Plan", version 1; mission version 2) of simple
    items; an unset yaw (NaN) is written as null, as QGroundControl writes it."""
    items = [{"type": "SimpleItem", "autoContinue": True, "command": item.command,
              "doJumpId": number, "frame": item.frame,
              "params": [None if np.isnan(value) else value for value in item.params],
              "AMSLAltAboveTerrain": None, "Altitude": item.params[6], "AltitudeMode": 1}
             for number, item in enumerate(mission.items(), start=1)]
    return {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"version": 2, "firmwareType": FIRMWARE_GENERIC,
                        "vehicleType": VEHICLE_QUADROTOR, "cruiseSpeed": mission.speed_m_s,
                        "hoverSpeed": mission.speed_m_s, "globalPlanAltitudeMode": 1,
                        "plannedHomePosition": [*mission.home, 0.0],
                        "items": items},
            "geoFence": {"circles": [], "polygons": [], "version": 2},
            "rallyPoints": {"points": [], "version": 2}}


def waypoint_text(mission: Mission) -> str:
    """The MAVLink plain-text mission: `QGC WPL 110`, then tab-separated items from 0 (the
    home position, absolute frame, current) with param1..7 and autocontinue."""
    home = MissionItem(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL,
                       (0.0, 0.0, 0.0, 0.0, *mission.home, 0.0))
    lines = ["QGC WPL 110"]
    for number, item in enumerate([home, *mission.items()]):
        values = "\t".join(_number(value) for value in item.params)
        lines.append(f"{number}\t{int(number == 0)}\t{item.frame}\t{item.command}\t{values}\t1")
    return "\n".join(lines) + "\n"


def tour_feature(mission: Mission, properties: dict[str, object]) -> dict[str, object]:
    """The tour as an RFC 7946 LineString Feature: launch, the picks in order, launch."""
    launch = list(reversed(mission.home))
    picks = np.round(np.asarray(mission.lonlat, np.float64).reshape(-1, 2),
                     COORDINATE_DECIMALS).tolist()
    return {"type": "Feature",
            "geometry": {"type": "LineString", "coordinates": [launch, *picks, launch]},
            "properties": properties}


def _number(value: float) -> str:
    """A parameter as the text format writes it: an unset value (NaN) as 0, which the older
    readers of this format parse where some do not parse `nan`."""
    return "0" if np.isnan(value) else repr(float(value))


def write_tour_files(out: Path, tours: list[DayTour], points_m: np.ndarray,
                     airframes: Callable[[int], Airframe], height_m: float,
                     georeference: Georeference, routing: dict[str, object]) -> None:
    """`tours.json` (every tour in plot metres: picks in flight order as plan rows, dropped
    picks, length, duration, launch point, why the fallback router flew it if it did; and
    `routing`, what the batteries cost the plan) in
    `out`; where the field has a CRS also, per date and robot,
    `missions/<date>/robot<r>.plan` and `.waypoints`, and `tours.geojson` (one LineString a
    tour; none for a robot whose picks were all dropped). `points_m` are the plan rows' points
    in plot metres."""
    points_m = np.asarray(points_m, np.float64).reshape(-1, 2)
    summary = [{"date": tour.date, "robot": tour.robot, "picks": list(tour.picks),
                "dropped": list(tour.dropped), "length_m": round(tour.length_m, 3),
                "duration_s": round(tour.duration_s, 1),
                "battery_s": airframes(tour.robot).battery_s,
                "launch_m": list(airframes(tour.robot).launch_m),
                "fallback": tour.fallback} for tour in tours]
    (out / TOURS_FILE).write_text(json.dumps({"coordinates": "plot metres; picks are rows of "
                                              "plan.csv", "routing": routing, "tours": summary},
                                             indent=1))
    if georeference.crs_wkt is None:
        return
    features = []
    for tour in tours:
        if not tour.picks:                     # every pick dropped: this robot stays grounded
            continue
        airframe = airframes(tour.robot)
        launch, *picks = to_wgs84(np.vstack([airframe.launch_m, points_m[list(tour.picks)]]),
                                  georeference)
        mission = Mission((float(launch[0]), float(launch[1])), np.asarray(picks).reshape(-1, 2),
                          height_m, airframe.hover_s, airframe.speed_m_s)
        folder = out / "missions" / tour.date
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"robot{tour.robot}.plan").write_text(json.dumps(qgc_plan(mission), indent=1))
        (folder / f"robot{tour.robot}.waypoints").write_text(waypoint_text(mission))
        features.append(tour_feature(mission, {"date": tour.date, "robot": tour.robot,
                                               "picks": len(tour.picks),
                                               "length_m": round(tour.length_m, 3)}))
    (out / "tours.geojson").write_text(json.dumps({"type": "FeatureCollection",
                                                   "features": features}, indent=1))
