"""The simulated pasture and LiDAR sensor of the `lidar` section: the same scene for the lidar
stage, the season's flights and the benches. Apart from `perception` so that the perceive stage,
which flies nothing, does not run the simulation's code."""

from __future__ import annotations

import numpy as np

from adapters.params import LidarParams
from pasture.errors import InputError
from pasture.perception.lidar import Sensor
from pasture.perception.simulation import SimulatedPasture
from pasture.registry import get_sensor


def build_sensor(section: LidarParams) -> Sensor:
    return get_sensor(section.sensor.mode)(**section.sensor.model_dump(exclude={"mode"}))


def build_scene(section: LidarParams, extent_x_m: float, extent_y_m: float,
                calibration_field_m: np.ndarray) -> SimulatedPasture:
    """The pasture laid out by `lidar.seed`, its blades calibrated on `calibration_field_m`
    (metres) to `lidar.gap_fraction`; a gap fraction it cannot reach is a params error."""
    try:
        return SimulatedPasture.build(section.plants, extent_x_m, extent_y_m, section.seed,
                                      section.ring, section.margin_m, section.tilt_deg,
                                      section.ring_height_m, section.gap_fraction,
                                      calibration_field_m)
    except ValueError as exc:
        raise InputError("params.yaml", f"lidar.gap_fraction: {exc}") from None
