"""A simulated LiDAR over a pasture mesh, by real ray casting (open3d's RaycastingScene).

`paper` mode is the authors' sensor: 512 x 8 beams over +-15 deg looking straight down,
teleported over a regular grid at a fixed height, the clouds concatenated. Returns get Gaussian
noise along the beam, ranges outside [min, max] are lost and a share of returns is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pasture.perception.pasture import Mesh


@dataclass(frozen=True)
class PaperSensor:
    horizontal_beams: int = 512
    vertical_beams: int = 8
    half_fov_deg: float = 15.0
    grid_spacing_m: float = 0.3
    height_m: float = 2.0
    noise_m: float = 0.004          # range noise sigma (paper text: 4 mm)
    min_range_m: float = 0.9
    max_range_m: float = 100.0
    drop_probability: float = 0.0


def beam_directions(sensor: PaperSensor) -> np.ndarray:
    """Unit vectors of one scan, the sensor looking straight down (nadir is (0, 0, -1))."""
    fov = np.radians(sensor.half_fov_deg)
    across = np.linspace(-fov, fov, sensor.horizontal_beams)
    along = np.linspace(-fov, fov, sensor.vertical_beams)
    a, b = np.meshgrid(across, along, indexing="ij")
    directions = np.stack([np.sin(a) * np.cos(b), np.sin(b), -np.cos(a) * np.cos(b)], axis=-1)
    return directions.reshape(-1, 3)


def grid_poses(sensor: PaperSensor, extent_x_m: float, extent_y_m: float,
               ground_z_m: float = 0.0) -> np.ndarray:
    """Sensor positions: a regular grid over the plot at `height_m` above the ground."""
    xs = np.arange(0.0, extent_x_m + 1e-9, sensor.grid_spacing_m)
    ys = np.arange(0.0, extent_y_m + 1e-9, sensor.grid_spacing_m)
    x, y = np.meshgrid(xs, ys, indexing="ij")
    return np.column_stack([x.ravel(), y.ravel(),
                            np.full(x.size, ground_z_m + sensor.height_m)])


class RayCaster:
    """A mesh loaded once into open3d's BVH, cast against in chunks."""

    def __init__(self, mesh: Mesh) -> None:
        import open3d as o3d

        self._o3d = o3d
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                                 o3d.core.Tensor(mesh.triangles.astype(np.uint32)))
        self.ground_triangles = mesh.ground_triangles

    def distances(self, origins: np.ndarray, directions: np.ndarray,
                  chunk: int = 1_000_000) -> tuple[np.ndarray, np.ndarray]:
        """Distance to the first hit (inf for none) and whether it hit the ground."""
        rays = np.concatenate([origins, directions], axis=1).astype(np.float32)
        t_hit = np.empty(len(rays), dtype=np.float64)
        ground = np.empty(len(rays), dtype=bool)
        for start in range(0, len(rays), chunk):
            part = self.scene.cast_rays(self._o3d.core.Tensor(rays[start:start + chunk]))
            t_hit[start:start + chunk] = part["t_hit"].numpy()
            ground[start:start + chunk] = part["primitive_ids"].numpy() < self.ground_triangles
        return t_hit, ground & np.isfinite(t_hit)


def fly(caster: RayCaster, sensor: PaperSensor, poses: np.ndarray,
        rng: np.random.Generator) -> np.ndarray:
    """The concatenated cloud (n, 3) of one flight over `poses`."""
    directions = beam_directions(sensor)
    origins = np.repeat(poses, len(directions), axis=0)
    rays = np.tile(directions, (len(poses), 1))
    t_hit, _ = caster.distances(origins, rays)
    measured = t_hit + rng.normal(0.0, sensor.noise_m, len(t_hit)) if sensor.noise_m else t_hit
    keep = (np.isfinite(t_hit) & (measured >= sensor.min_range_m)
            & (measured <= sensor.max_range_m))
    if sensor.drop_probability:
        keep &= rng.random(len(t_hit)) >= sensor.drop_probability
    return origins[keep] + rays[keep] * measured[keep, None]


def gap_fraction(caster: RayCaster, extent_x_m: float, extent_y_m: float,
                 samples: int = 200) -> float:
    """Share of vertical rays over the plot that reach the ground through the canopy."""
    xs = (np.arange(samples) + 0.5) / samples * extent_x_m
    ys = (np.arange(samples) + 0.5) / samples * extent_y_m
    x, y = np.meshgrid(xs, ys, indexing="ij")
    origins = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 50.0)])
    down = np.tile([0.0, 0.0, -1.0], (len(origins), 1))
    _, ground = caster.distances(origins, down)
    return float(ground.mean())
