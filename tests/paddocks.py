"""Paddocks with known answers, generated independently of the lidar stage's simulator: uneven
ground (wavy, domed, tilted), a canopy of known height per cell, bare strips and holes in the
coverage, flown by an ideal or a field-like sensor.

A return is drawn per pulse: through a canopy gap to the ground, or on the canopy at a depth
below its top that falls off exponentially (light penetrating a sward, Beer-Lambert), so the
tallest returns of a cell reach its true height. The field-like sensor adds what real flights
have: a VLP-16's range noise (3 cm), a GNSS/INS trajectory that drifts a few centimetres along
each lane and rolls 0.1 degree, a canopy moved by the wind, and second returns below the first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from pasture.grid import FieldGrid


@dataclass(frozen=True)
class Sensor:
    pulses_per_m2: float = 4000.0
    range_noise_m: float = 0.004
    trajectory_sigma_m: float = 0.0     # drift of each lane's position (x, y and z)
    attitude_sigma_deg: float = 0.0     # roll of each lane's scan
    wind_sway_m: float = 0.0            # canopy returns moved sideways, scaled by height
    second_return_share: float = 0.0    # canopy pulses that also return from below
    lane_spacing_m: float = 6.0
    swath_half_m: float = 6.0


IDEAL = Sensor()
FIELD_LIKE = Sensor(range_noise_m=0.03, trajectory_sigma_m=0.02, attitude_sigma_deg=0.1,
                    wind_sway_m=0.02, second_return_share=0.3)
SENSORS = {"ideal": IDEAL, "field_like": FIELD_LIKE}


def ground_z(kind: str, x: np.ndarray, y: np.ndarray, extent: tuple[float, float]) -> np.ndarray:
    """The terrain under the paddock, metres."""
    ex, ey = extent
    if kind == "flat":
        return np.zeros_like(x)
    if kind == "wavy":
        return 0.12 * np.sin(2 * np.pi * x / 9.0) + 0.08 * np.sin(2 * np.pi * y / 7.0 + 1.0)
    if kind == "dome":
        r2 = ((x - ex / 2) / (ex / 2 + 2)) ** 2 + ((y - ey / 2) / (ey / 2 + 2)) ** 2
        return 0.6 * (1.0 - r2)
    if kind == "tilted":
        slope = np.tan(np.radians(4.0))
        return slope * (np.cos(np.radians(30)) * x + np.sin(np.radians(30)) * y)
    raise ValueError(kind)


GROUNDS = ("wavy", "dome", "tilted")


@dataclass(frozen=True)
class Paddock:
    grid: FieldGrid
    ground: str = "flat"
    margin_m: float = 1.5               # mowed ring flown around the paddock
    ring_height_m: float = 0.0          # residual grass on the ring
    bare_strip_x_m: tuple[float, float] | None = None   # bare soil across the paddock
    hole: tuple[float, float, float, float] | None = None   # x0, x1, y0, y1 never flown
    gap_fraction: float = 0.2
    seed: int = 0

    def truth_m(self) -> np.ndarray:
        """(rows, cols) canopy height per cell, metres: a smooth sward of 60 to 220 mm."""
        rng = np.random.default_rng(self.seed)
        noise = ndimage.gaussian_filter(rng.normal(size=self.grid.shape), 4.0, mode="wrap")
        noise = (noise - noise.min()) / max(np.ptp(noise), 1e-12)
        heights = 0.06 + 0.16 * noise
        if self.bare_strip_x_m is not None:
            heights[self.bare_rows()] = 0.0
        return heights

    def bare_rows(self) -> slice:
        dx = self.grid.cell_size_m[0]
        lo, hi = self.bare_strip_x_m
        return slice(int(round(lo / dx)), int(round(hi / dx)))

    def hole_cells(self) -> np.ndarray:
        mask = np.zeros(self.grid.shape, bool)
        if self.hole is not None:
            xc, yc = self.grid.cell_centres()
            x0, x1, y0, y1 = self.hole
            mask = ((xc[:, None] >= x0) & (xc[:, None] < x1)
                    & (yc[None, :] >= y0) & (yc[None, :] < y1))
        return mask


def flight(paddock: Paddock, sensor: Sensor, seed: int) -> np.ndarray:
    """(n, 3) points in plot coordinates over the paddock and its ring."""
    rng = np.random.default_rng(seed)
    grid, m = paddock.grid, paddock.margin_m
    ex, ey = grid.extent_x_m, grid.extent_y_m
    n = rng.poisson(sensor.pulses_per_m2 * (ex + 2 * m) * (ey + 2 * m))
    x = rng.uniform(-m, ex + m, n)
    y = rng.uniform(-m, ey + m, n)
    if paddock.hole is not None:
        x0, x1, y0, y1 = paddock.hole
        keep = ~((x >= x0) & (x < x1) & (y >= y0) & (y < y1))
        x, y = x[keep], y[keep]
    xy = np.column_stack([x, y, np.zeros(len(x))])
    inside = grid.inside(xy)
    top = np.where(inside, paddock.truth_m().ravel()[grid.cells(xy)], paddock.ring_height_m)
    gap = rng.uniform(size=len(x)) < paddock.gap_fraction
    depth = np.minimum(rng.exponential(0.15, len(x)), 1.0)
    above = np.where(gap | (top <= 0), 0.0, top * (1.0 - depth))
    if sensor.second_return_share > 0:
        second = (above > 0) & (rng.uniform(size=len(x)) < sensor.second_return_share)
        below = above[second] * rng.uniform(0, 1, second.sum()) * (rng.uniform(
            size=second.sum()) > paddock.gap_fraction)
        x, y = np.concatenate([x, x[second]]), np.concatenate([y, y[second]])
        above = np.concatenate([above, below])
    if sensor.wind_sway_m > 0:
        sway = sensor.wind_sway_m * above / 0.2
        x = x + rng.normal(0, 1, len(x)) * sway
        y = y + rng.normal(0, 1, len(y)) * sway
    z = ground_z(paddock.ground, x, y, (ex, ey)) + above
    z = z + rng.normal(0, sensor.range_noise_m, len(z))
    return _trajectory_error(np.column_stack([x, y, z]), sensor, rng, (ex, ey, m))


def _ou(rng: np.random.Generator, times: np.ndarray, sigma: float, tau_s: float) -> np.ndarray:
    """A stationary Ornstein-Uhlenbeck process (std `sigma`, correlation time `tau_s`) at
    increasing `times`."""
    out = np.empty(len(times))
    out[0] = rng.normal(0, sigma)
    decay = np.exp(-np.diff(times) / tau_s)
    shocks = rng.normal(0, 1, len(times) - 1) * sigma * np.sqrt(1 - decay**2)
    for k in range(1, len(times)):
        out[k] = decay[k - 1] * out[k - 1] + shocks[k - 1]
    return out


def _trajectory_error(points: np.ndarray, sensor: Sensor, rng: np.random.Generator,
                      box: tuple[float, float, float]) -> np.ndarray:
    """Each point is flown from one of the lanes (along x, a lawnmower path at 3 m/s) whose
    swath covers it. The GNSS/INS position and roll drift slowly along the flight (a 60 s
    correlation time), shifting each point by the error at the moment it was scanned."""
    if sensor.trajectory_sigma_m == 0 and sensor.attitude_sigma_deg == 0:
        return points
    ex, ey, m = box
    speed_m_s, tau_s = 3.0, 60.0
    lanes = np.arange(-m, ey + m + sensor.lane_spacing_m, sensor.lane_spacing_m)
    lane = np.clip(np.round((points[:, 1] + m) / sensor.lane_spacing_m
                            + rng.uniform(-0.5, 0.5, len(points))), 0, len(lanes) - 1)
    lane = lane.astype(np.int64)
    length = ex + 2 * m
    along = np.where(lane % 2 == 0, points[:, 0] + m, length - (points[:, 0] + m))
    time_s = (lane * length + along) / speed_m_s
    knots = np.arange(0.0, time_s.max() + 1.0, 0.5)
    shift = [np.interp(time_s, knots, _ou(rng, knots, sensor.trajectory_sigma_m, tau_s))
             for _ in range(3)]
    roll = np.interp(time_s, knots, _ou(rng, knots, np.radians(sensor.attitude_sigma_deg),
                                        tau_s))
    out = points.copy()
    out[:, 0] += shift[0]
    out[:, 1] += shift[1]
    out[:, 2] += shift[2] + (points[:, 1] - lanes[lane]) * np.tan(roll)
    return out
