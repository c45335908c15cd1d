"""A simulated pasture flown by a simulated LiDAR: the plants (positions, yaw, species, blade
shapes, and blade widths calibrated to a canopy gap fraction) are fixed once; each flight only
scales them to that day's field. The `lidar` stage flies it over test-year days and the
`season` stage on the days its schedule flies."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pasture.perception.lidar import RayCaster, Sensor, calibrate_gap_fraction, fly, gap_fraction
from pasture.perception.pasture import (
    DEFAULT_SPECIES,
    Layout,
    Species,
    build_pasture,
    plant_layout,
    ring_layout,
)


@dataclass(frozen=True)
class SimulatedPasture:
    extent_x_m: float
    extent_y_m: float
    layout: Layout
    species: tuple[Species, ...]
    ring: Layout | None           # the mowed ring's plants (None: bare ground)
    margin_m: float
    tilt_deg: float
    ring_height_m: float
    seed: int

    @classmethod
    def build(cls, plants: int, extent_x_m: float, extent_y_m: float, seed: int, ring: str,
              margin_m: float, tilt_deg: float, ring_height_m: float, gap_fraction: float | None,
              calibration_field_m: np.ndarray) -> SimulatedPasture:
        """Plants laid out by `seed`; blade widths calibrated on `calibration_field_m` (metres)
        to `gap_fraction` (None: the species as given). Raises ValueError when it cannot be
        reached."""
        layout = plant_layout(plants, extent_x_m, extent_y_m, len(DEFAULT_SPECIES), seed)
        ring_plants = (ring_layout(plants / (extent_x_m * extent_y_m), extent_x_m, extent_y_m,
                                   margin_m, len(DEFAULT_SPECIES), seed + 1)
                       if ring == "mowed" else None)
        species = DEFAULT_SPECIES
        if gap_fraction is not None:
            species, _ = calibrate_gap_fraction(calibration_field_m, extent_x_m, extent_y_m,
                                                layout, DEFAULT_SPECIES, gap_fraction, seed=seed)
        return cls(extent_x_m, extent_y_m, layout, species, ring_plants, margin_m, tilt_deg,
                   ring_height_m, seed)

    def fly(self, field_m: np.ndarray, sensor: Sensor, rng: np.random.Generator) -> Flown:
        """One flight over the day's field (metres): the cloud and figures of the scene."""
        mesh, _ = build_pasture(field_m, self.extent_x_m, self.extent_y_m, self.layout,
                                self.species, margin_m=self.margin_m, tilt_deg=self.tilt_deg,
                                seed=self.seed, ring=self.ring, ring_height_m=self.ring_height_m)
        caster = RayCaster(mesh)
        cloud = fly(caster, sensor, self.extent_x_m, self.extent_y_m, rng)
        return Flown(cloud, gap_fraction(caster, self.extent_x_m, self.extent_y_m),
                     len(mesh.triangles))


@dataclass(frozen=True)
class Flown:
    points: np.ndarray            # (n, 3) metres, plot coordinates
    gap_fraction: float
    triangles: int
