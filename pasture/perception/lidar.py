"""A simulated LiDAR over a pasture mesh, by real ray casting (open3d's RaycastingScene).

Two sensors, chosen by name with `get_sensor` (`pasture.registry`):
- `paper`: the authors' sensor, 512 x 8 beams over +-15 deg looking straight down, teleported
  over a regular grid at a fixed height, the clouds concatenated;
- `vlp16`: a Velodyne VLP-16 (16 channels at -15..+15 deg, spinning at `rotation_hz` with
  `azimuth_step_deg` between firings, about 288k points/s) mounted pushbroom (its spin axis
  along the flight direction, so each turn sweeps a plane across the track) and flown at
  constant speed and height along a lawnmower path.
Returns get Gaussian noise along the beam, ranges outside [min, max] are lost and a share of
returns is dropped at random. What real flights add besides is each sensor's `ErrorSources`
(all 0: the ideal sensor): a GNSS/INS trajectory whose position and attitude drift slowly along
the flight path (a point is placed from the pose the sensor believed it had), a canopy moved
sideways by the wind, and second returns from below a share of canopy hits.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pasture.perception.pasture import Layout, Mesh, Species, build_pasture


class Sensor(Protocol):
    noise_m: float
    min_range_m: float
    max_range_m: float
    drop_probability: float
    trajectory_sigma_m: float
    attitude_sigma_deg: float
    drift_length_m: float
    wind_sway_m: float
    second_return_share: float

    def rays(self, extent_x_m: float, extent_y_m: float,
             chunk: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """(origins, unit directions) of every firing over the plot, in chunks of rays."""


@dataclass(frozen=True)
class ErrorSources:
    """What a field flight adds to range noise; 0 turns each off."""

    trajectory_sigma_m: float       # GNSS/INS position error (x, y, z), a few cm post-processed
    attitude_sigma_deg: float       # roll and pitch error, about 0.1 deg
    drift_length_m: float           # path length over which both errors decorrelate
    wind_sway_m: float              # sideways shift of canopy returns (sigma)
    second_return_share: float      # canopy hits that also return from further along the beam


@dataclass(frozen=True)
class PaperSensor(ErrorSources):
    horizontal_beams: int
    vertical_beams: int
    half_fov_deg: float
    grid_spacing_m: float
    height_m: float
    noise_m: float  # range noise sigma (paper text: 4 mm)
    min_range_m: float
    max_range_m: float
    drop_probability: float

    def rays(self, extent_x_m: float, extent_y_m: float,
             chunk: int = 1_000_000) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        directions = beam_directions(self)
        poses = grid_poses(self, extent_x_m, extent_y_m)
        per_chunk = max(1, chunk // len(directions))
        for start in range(0, len(poses), per_chunk):
            part = poses[start:start + per_chunk]
            yield (np.repeat(part, len(directions), axis=0),
                   np.tile(directions, (len(part), 1)))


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


@dataclass(frozen=True)
class Vlp16Sensor(ErrorSources):
    channels: int
    lowest_deg: float
    highest_deg: float
    rotation_hz: float
    azimuth_step_deg: float
    speed_m_s: float
    height_m: float
    lane_spacing_m: float
    overshoot_m: float  # lanes start and end this far outside the plot
    noise_m: float  # VLP-16: +-3 cm accuracy
    min_range_m: float
    max_range_m: float
    drop_probability: float

    @property
    def firings_per_second(self) -> float:
        return self.rotation_hz * 360.0 / self.azimuth_step_deg

    @property
    def points_per_second(self) -> float:
        return self.firings_per_second * self.channels

    def rays(self, extent_x_m: float, extent_y_m: float,
             chunk: int = 1_000_000) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Rays pointing up cannot hit a scene that lies below the sensor, so only the
        downward half of each turn is cast; the others are lost returns."""
        path = lawnmower_path(extent_x_m, extent_y_m, self.lane_spacing_m, self.overshoot_m)
        firings = int(path_length(path) / self.speed_m_s * self.firings_per_second)
        elevation = np.radians(np.linspace(self.lowest_deg, self.highest_deg, self.channels))
        per_chunk = max(1, chunk // self.channels)
        for start in range(0, firings, per_chunk):
            index = np.arange(start, min(firings, start + per_chunk))
            time_s = index / self.firings_per_second
            xy, heading = position_on_path(path, self.speed_m_s * time_s)
            azimuth = np.radians(index * self.azimuth_step_deg)
            # Sensor frame: spin axis = heading h; across-track a = z x h; the scan plane
            # holds a and the vertical; channel elevation tilts a beam towards h.
            h = np.column_stack([np.cos(heading), np.sin(heading), np.zeros_like(heading)])
            a = np.column_stack([-np.sin(heading), np.cos(heading), np.zeros_like(heading)])
            in_plane = (np.sin(azimuth)[:, None] * a
                        - np.cos(azimuth)[:, None] * np.array([0.0, 0.0, 1.0]))
            cos_e, sin_e = np.cos(elevation), np.sin(elevation)
            directions = (cos_e[None, :, None] * in_plane[:, None, :]
                          + sin_e[None, :, None] * h[:, None, :]).reshape(-1, 3)
            origins = np.repeat(np.column_stack([xy, np.full(len(xy), self.height_m)]),
                                self.channels, axis=0)
            down = directions[:, 2] < 0
            yield origins[down], directions[down]


def lawnmower_path(extent_x_m: float, extent_y_m: float, lane_spacing_m: float,
                   overshoot_m: float) -> np.ndarray:
    """Waypoints (k, 2): lanes along x at y = 0, spacing, ... up to covering the plot, flown
    alternately forwards and back, from `overshoot_m` before the plot to as far after it."""
    lanes = int(np.ceil(extent_y_m / lane_spacing_m - 1e-9)) + 1
    points = []
    for lane in range(lanes):
        y = min(lane * lane_spacing_m, extent_y_m)
        ends = [-overshoot_m, extent_x_m + overshoot_m]
        for x in ends if lane % 2 == 0 else ends[::-1]:
            points.append((x, y))
    return np.array(points, dtype=np.float64)


def path_length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def position_on_path(path: np.ndarray, distance_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 2) and headings (rad) at the given distances along the path."""
    steps = np.diff(path, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    ends = np.cumsum(lengths)
    segment = np.minimum(np.searchsorted(ends, distance_m, side="right"), len(steps) - 1)
    into = distance_m - (ends[segment] - lengths[segment])
    direction = steps[segment] / lengths[segment, None]
    xy = path[segment] + direction * into[:, None]
    return xy, np.arctan2(direction[:, 1], direction[:, 0])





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


class Drift:
    """A stationary Ornstein-Uhlenbeck process over distance flown (std `sigma`, correlation
    length `length_m`), drawn on 0.5 m knots as the flight goes and read at any distances not
    before the last ones read."""

    STEP_M = 0.5

    def __init__(self, sigma: float, length_m: float, dims: int,
                 rng: np.random.Generator) -> None:
        self.sigma, self.length_m, self.rng = sigma, length_m, rng
        self.knots_m = np.array([0.0])
        self.values = rng.normal(0.0, sigma, (1, dims))

    def at(self, distance_m: np.ndarray) -> np.ndarray:
        needed = int(np.ceil((distance_m.max() - self.knots_m[-1]) / self.STEP_M))
        if needed > 0:
            decay = np.exp(-self.STEP_M / self.length_m)
            shocks = self.rng.normal(0.0, self.sigma * np.sqrt(1 - decay**2),
                                     (needed, self.values.shape[1]))
            fresh = np.empty_like(shocks)
            last = self.values[-1]
            for k in range(needed):
                last = decay * last + shocks[k]
                fresh[k] = last
            self.knots_m = np.concatenate([self.knots_m[-1:], self.knots_m[-1]
                                           + self.STEP_M * np.arange(1, needed + 1)])
            self.values = np.vstack([self.values[-1:], fresh])
        return np.column_stack([np.interp(distance_m, self.knots_m, self.values[:, d])
                                for d in range(self.values.shape[1])])


class FlightPath:
    """The distance flown at each ray (from the chain of ray origins, in flight order) and the
    trajectory's drifts there."""

    def __init__(self, sensor: Sensor, rng: np.random.Generator) -> None:
        self.flown_m, self.last_origin = 0.0, None
        self.position = Drift(sensor.trajectory_sigma_m, sensor.drift_length_m, 3, rng)
        self.attitude = Drift(np.radians(sensor.attitude_sigma_deg), sensor.drift_length_m, 2,
                              rng)

    def distances(self, origins: np.ndarray) -> np.ndarray:
        previous = origins[:1] if self.last_origin is None else self.last_origin[None]
        steps = np.linalg.norm(np.diff(np.vstack([previous, origins]), axis=0), axis=1)
        flown = self.flown_m + np.cumsum(steps)
        self.flown_m, self.last_origin = float(flown[-1]), origins[-1]
        return flown


def _tilted(directions: np.ndarray, roll_pitch: np.ndarray) -> np.ndarray:
    """Directions rotated by small roll (about x) and pitch (about y) angles."""
    rotation = np.column_stack([roll_pitch, np.zeros(len(roll_pitch))])
    return directions + np.cross(rotation, directions)


def measure(caster: RayCaster, origins: np.ndarray, directions: np.ndarray, sensor: Sensor,
            rng: np.random.Generator, path: FlightPath | None = None) -> np.ndarray:
    """The returns (n, 3) of the given rays: range noise along the beam, out-of-range and
    randomly dropped returns removed; with a `path`, the sensor's error sources too."""
    t_hit, ground = caster.distances(origins, directions)
    measured = t_hit + rng.normal(0.0, sensor.noise_m, len(t_hit)) if sensor.noise_m else t_hit
    keep = (np.isfinite(t_hit) & (measured >= sensor.min_range_m)
            & (measured <= sensor.max_range_m))
    if sensor.drop_probability:
        keep &= rng.random(len(t_hit)) >= sensor.drop_probability
    if path is None:
        return origins[keep] + directions[keep] * measured[keep, None]
    return _with_errors(caster, origins, directions, measured, keep, ~ground, sensor, rng,
                        path)


def _with_errors(caster: RayCaster, origins: np.ndarray, directions: np.ndarray,
                 measured: np.ndarray, keep: np.ndarray, canopy: np.ndarray, sensor: Sensor,
                 rng: np.random.Generator, path: FlightPath) -> np.ndarray:
    """Returns placed from the believed poses, the wind's sway, and second returns."""
    flown = path.distances(origins)
    believed = origins + path.position.at(flown)
    pointing = _tilted(directions, path.attitude.at(flown))
    points = believed[keep] + pointing[keep] * measured[keep, None]
    swayed = canopy[keep]
    if sensor.wind_sway_m:
        points[swayed, :2] += rng.normal(0.0, sensor.wind_sway_m, (int(swayed.sum()), 2))
    if not sensor.second_return_share:
        return points
    again = np.flatnonzero(keep & canopy & (rng.random(len(keep)) < sensor.second_return_share))
    start = origins[again] + directions[again] * (measured[again, None] + 0.02)
    further, _ = caster.distances(start, directions[again])
    hit = np.isfinite(further)
    again, further = again[hit], further[hit] + 0.02 + measured[again[hit]]
    further = further + rng.normal(0.0, sensor.noise_m, len(further)) if sensor.noise_m \
        else further
    return np.vstack([points, believed[again] + pointing[again] * further[:, None]])


def fly(caster: RayCaster, sensor: Sensor, extent_x_m: float, extent_y_m: float,
        rng: np.random.Generator) -> np.ndarray:
    """The cloud (n, 3) of one flight over the plot."""
    errors = (sensor.trajectory_sigma_m, sensor.attitude_sigma_deg, sensor.wind_sway_m,
              sensor.second_return_share)
    path = FlightPath(sensor, rng) if any(errors) else None
    clouds = [measure(caster, origins, directions, sensor, rng, path)
              for origins, directions in sensor.rays(extent_x_m, extent_y_m, 1_000_000)]
    return np.concatenate(clouds) if clouds else np.empty((0, 3))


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


def widen(species: tuple[Species, ...], factor: float) -> tuple[Species, ...]:
    return tuple(dataclasses.replace(s, width_m=s.width_m * factor) for s in species)


def calibrate_gap_fraction(field_m: np.ndarray, extent_x_m: float, extent_y_m: float,
                           layout: Layout, species: tuple[Species, ...], target: float,
                           patch_m: float = 2.0, seed: int = 0,
                           tolerance: float = 0.005) -> tuple[tuple[Species, ...], float]:
    """Blade widths scaled (one factor for all species) so that the canopy over a corner patch
    of the plot lets `target` of vertical rays through; returns the species and the gap
    fraction reached. Wider blades close the canopy, so the gap falls monotonically with the
    factor and bisection on its logarithm finds it."""
    patch_x, patch_y = min(patch_m, extent_x_m), min(patch_m, extent_y_m)
    inside = (layout.x_m < patch_x) & (layout.y_m < patch_y)
    patch = Layout(layout.x_m[inside], layout.y_m[inside], layout.yaw_rad[inside],
                   layout.species[inside])
    rows = max(1, round(field_m.shape[0] * patch_x / extent_x_m))
    cols = max(1, round(field_m.shape[1] * patch_y / extent_y_m))
    patch_field = field_m[:rows, :cols]

    def gap(factor: float) -> float:
        mesh, _ = build_pasture(patch_field, patch_x, patch_y, patch, widen(species, factor),
                                seed=seed)
        return gap_fraction(RayCaster(mesh), patch_x, patch_y, samples=150)

    low, high = np.log(0.05), np.log(20.0)
    if not gap(np.exp(high)) <= target <= gap(np.exp(low)):
        raise ValueError(f"gap fraction {target} is out of reach of these plants "
                         f"({gap(np.exp(high)):.3f}..{gap(np.exp(low)):.3f})")
    for _ in range(30):
        middle = (low + high) / 2
        reached = gap(np.exp(middle))
        if abs(reached - target) <= tolerance:
            break
        low, high = (middle, high) if reached > target else (low, middle)
    return widen(species, float(np.exp(middle))), reached
