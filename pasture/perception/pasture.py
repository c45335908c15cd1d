"""A simulated pasture: procedural grass plants on a ground plane, scaled to a day's field.

Each plant is a clump of curved, tapered blade strips (a few triangles each). Positions, yaw and
species come from a seed and stay fixed across days; only each plant's vertical scale changes,
so that the plant's top after bending equals the noise-free field at its position: that top is
the plant's "true height". Around the plot a mowed ring of bare ground carries the perimeter
points a flight's ground-plane fit needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Species:
    """One procedural grass form (lengths relative to the plant's height before scaling)."""

    blades: int = 8
    width_m: float = 0.004          # blade width at its base; it tapers to a point
    lean_deg: float = 15.0          # angle from vertical at the base
    curl_deg: float = 35.0          # extra bending from base to tip
    spread_m: float = 0.01          # radius of the clump's base
    tip_width: float = 0.0          # blade width at the tip, relative to the base (0: pointed)


# Leaves as effective blades of an upright sward (tall fescue): dense enough to close most of the
# canopy at 250 plants per m^2 (thinner canopies let most LiDAR returns come from the soil), with
# blunt tips that bend little near the top, so a flight sees the plant tops. The lidar stage
# scales all widths to a chosen gap fraction (`calibrate_gap_fraction`).
DEFAULT_SPECIES = (
    Species(32, 0.010, 10.0, 12.0, 0.010, 0.5),
    Species(24, 0.015, 20.0, 16.0, 0.015, 0.5),
    Species(40, 0.0075, 5.0, 8.0, 0.008, 0.5),
    Species(28, 0.0125, 25.0, 20.0, 0.012, 0.5),
    Species(36, 0.011, 15.0, 14.0, 0.010, 0.5),
)


@dataclass(frozen=True)
class Layout:
    """Where the plants stand: fixed for a pasture across all days."""

    x_m: np.ndarray
    y_m: np.ndarray
    yaw_rad: np.ndarray
    species: np.ndarray


def plant_layout(plants: int, extent_x_m: float, extent_y_m: float, species_count: int,
                 seed: int) -> Layout:
    rng = np.random.default_rng(seed)
    return Layout(rng.uniform(0, extent_x_m, plants), rng.uniform(0, extent_y_m, plants),
                  rng.uniform(0, 2 * np.pi, plants), rng.integers(0, species_count, plants))


def ring_layout(plants_per_m2: float, extent_x_m: float, extent_y_m: float, margin_m: float,
                species_count: int, seed: int) -> Layout:
    """Plants of the mowed ring: the plot's density over the band `margin_m` wide around it."""
    rng = np.random.default_rng(seed)
    outer = (extent_x_m + 2 * margin_m) * (extent_y_m + 2 * margin_m)
    count = int(round(plants_per_m2 * (outer - extent_x_m * extent_y_m)))
    x = np.empty(0)
    y = np.empty(0)
    while len(x) < count:
        cx = rng.uniform(-margin_m, extent_x_m + margin_m, 2 * count)
        cy = rng.uniform(-margin_m, extent_y_m + margin_m, 2 * count)
        ring = (cx < 0) | (cx >= extent_x_m) | (cy < 0) | (cy >= extent_y_m)
        x, y = np.concatenate([x, cx[ring]]), np.concatenate([y, cy[ring]])
    return Layout(x[:count], y[:count], rng.uniform(0, 2 * np.pi, count),
                  rng.integers(0, species_count, count))


def field_at(field_m: np.ndarray, extent_x_m: float, extent_y_m: float, x_m: np.ndarray,
             y_m: np.ndarray) -> np.ndarray:
    """The field value of the cell each position falls in (rows along x)."""
    rows, cols = field_m.shape
    i = np.clip((x_m / extent_x_m * rows).astype(np.int64), 0, rows - 1)
    j = np.clip((y_m / extent_y_m * cols).astype(np.int64), 0, cols - 1)
    return field_m[i, j]


def _blade_shapes(species: Species, segments: int, rng: np.random.Generator, count: int):
    """Centre lines (count, blades, segments + 1, 3) of unit-length blades from their base,
    the bases' offsets in the clump (metres), widths and azimuths."""
    t = np.linspace(0.0, 1.0, segments + 1)
    lean = np.radians(species.lean_deg) * rng.uniform(0.6, 1.4, (count, species.blades, 1))
    curl = np.radians(species.curl_deg) * rng.uniform(0.6, 1.4, (count, species.blades, 1))
    azimuth = rng.uniform(0, 2 * np.pi, (count, species.blades, 1))
    length = rng.uniform(0.75, 1.0, (count, species.blades, 1))
    angle = lean + curl * t[None, None, :]                   # from vertical along the blade
    step = length / segments
    d_horizontal = np.sin(angle) * step
    d_vertical = np.cos(angle) * step
    horizontal = np.concatenate([np.zeros((count, species.blades, 1)),
                                 np.cumsum(d_horizontal[..., :-1], axis=-1)], axis=-1)
    vertical = np.concatenate([np.zeros((count, species.blades, 1)),
                               np.cumsum(d_vertical[..., :-1], axis=-1)], axis=-1)
    base_r = species.spread_m * np.sqrt(rng.uniform(0, 1, (count, species.blades, 1)))
    base_a = rng.uniform(0, 2 * np.pi, (count, species.blades, 1))
    centre = np.stack([horizontal * np.cos(azimuth), horizontal * np.sin(azimuth), vertical],
                      axis=-1)
    base = np.stack([base_r * np.cos(base_a), base_r * np.sin(base_a)], axis=-1)
    taper = 1.0 - (1.0 - species.tip_width) * t
    width = species.width_m * taper[None, None, :] * np.ones_like(vertical)
    return centre, base, width, azimuth[..., 0]


@dataclass(frozen=True)
class Mesh:
    vertices: np.ndarray            # (V, 3) float32
    triangles: np.ndarray           # (F, 3) uint32
    ground_triangles: int           # the first faces are the ground


def build_pasture(field_m: np.ndarray, extent_x_m: float, extent_y_m: float, layout: Layout,
                  species: tuple[Species, ...] = DEFAULT_SPECIES, margin_m: float = 1.5,
                  tilt_deg: float = 0.0, segments: int = 3, seed: int = 0,
                  ring: Layout | None = None, ring_height_m: float = 0.03,
                  ) -> tuple[Mesh, np.ndarray]:
    """The day's mesh and each plot plant's true height (its top after bending, metres).

    The ground is z = tan(tilt) x over the plot plus `margin_m` all round (the mowed ring,
    bare unless `ring` plants stand on it at `ring_height_m`); plants stand vertically on it.
    `seed` fixes the blade shapes, so the same layout and seed give the same plants every day,
    only scaled.
    """
    rng = np.random.default_rng(seed)
    slope = np.tan(np.radians(tilt_deg))
    plot_plants = len(layout.x_m)
    target = np.maximum(field_at(field_m, extent_x_m, extent_y_m, layout.x_m, layout.y_m),
                        1e-3)
    if ring is not None:
        layout = Layout(*(np.concatenate([getattr(layout, f), getattr(ring, f)])
                          for f in ("x_m", "y_m", "yaw_rad", "species")))
        target = np.concatenate([target, np.full(len(ring.x_m), ring_height_m)])
    lo_x, lo_y = -margin_m, -margin_m
    hi_x, hi_y = extent_x_m + margin_m, extent_y_m + margin_m
    ground_v = np.array([[lo_x, lo_y, slope * lo_x], [hi_x, lo_y, slope * hi_x],
                         [hi_x, hi_y, slope * hi_x], [lo_x, hi_y, slope * lo_x]])
    vertices, faces = [ground_v], [np.array([[0, 1, 2], [0, 2, 3]])]
    offset = 4
    heights = np.zeros(len(target))
    for kind, form in enumerate(species):
        members = np.flatnonzero(layout.species == kind)
        if len(members) == 0:
            continue
        centre, base, width, azimuth = _blade_shapes(form, segments, rng, len(members))
        top = centre[..., 2].max(axis=(1, 2))
        centre *= (target[members] / top)[:, None, None, None]  # blades keep their shape
        yaw = layout.yaw_rad[members][:, None, None]
        cx = centre[..., 0] + base[..., 0]
        cy = centre[..., 1] + base[..., 1]
        rx = cx * np.cos(yaw) - cy * np.sin(yaw) + layout.x_m[members][:, None, None]
        ry = cx * np.sin(yaw) + cy * np.cos(yaw) + layout.y_m[members][:, None, None]
        rz = centre[..., 2] + slope * layout.x_m[members][:, None, None]
        side = azimuth + layout.yaw_rad[members][:, None] + np.pi / 2
        half = width / 2
        dx, dy = half * np.cos(side)[..., None], half * np.sin(side)[..., None]
        left = np.stack([rx - dx, ry - dy, rz], axis=-1)
        right = np.stack([rx + dx, ry + dy, rz], axis=-1)
        strips = np.stack([left, right], axis=-2).reshape(-1, 3)   # per blade: 2 (S+1) vertices
        per_blade = 2 * (segments + 1)
        blades = len(members) * form.blades
        k = np.arange(segments) * 2
        quad = np.stack([np.stack([k, k + 1, k + 2], -1), np.stack([k + 1, k + 3, k + 2], -1)],
                        axis=1).reshape(-1, 3)
        starts = offset + per_blade * np.arange(blades)
        faces.append((starts[:, None, None] + quad[None]).reshape(-1, 3))
        vertices.append(strips)
        offset += len(strips)
        heights[members] = target[members]
    mesh = Mesh(np.concatenate(vertices).astype(np.float32),
                np.concatenate(faces).astype(np.uint32), ground_triangles=2)
    return mesh, heights[:plot_plants]
