"""The simulated pasture and LiDAR: true heights by construction, ray casting against hand-
computed hits, the paper's flight pattern."""

from __future__ import annotations

import numpy as np
import pytest

from pasture.perception.lidar import PaperSensor, RayCaster, beam_directions, fly, grid_poses
from pasture.perception.pasture import Layout, Mesh, build_pasture, field_at, plant_layout


def test_each_plants_top_after_bending_is_the_field_at_its_position():
    field = np.array([[0.10, 0.20], [0.30, 0.40]])
    layout = Layout(x_m=np.array([0.5, 0.5, 1.5, 1.5, 0.9]),
                    y_m=np.array([0.5, 1.5, 0.5, 1.5, 0.9]),
                    yaw_rad=np.array([0.0, 1.0, 2.0, 3.0, 4.0]),
                    species=np.array([0, 1, 2, 3, 4]))
    mesh, heights = build_pasture(field, 2.0, 2.0, layout, tilt_deg=0.0, seed=3)
    np.testing.assert_allclose(heights, [0.10, 0.20, 0.30, 0.40, 0.10])
    plants = mesh.vertices[4:].astype(np.float64)  # after the ground quad
    nearest = np.argmin(np.hypot(plants[:, :1] - layout.x_m, plants[:, 1:2] - layout.y_m), axis=1)
    tops = np.array([plants[nearest == k, 2].max() for k in range(5)])
    reach = np.hypot(plants[:, 0] - layout.x_m[nearest], plants[:, 1] - layout.y_m[nearest])
    assert (reach <= heights[nearest] + 0.02).all()  # blades keep plant proportions
    np.testing.assert_allclose(tops, heights, rtol=1e-6)
    assert plants[:, 2].min() == pytest.approx(0.0, abs=1e-7)  # blades start on the ground


def test_the_same_layout_and_seed_give_the_same_plants_on_another_day_only_scaled():
    layout = plant_layout(50, 2.0, 2.0, 5, seed=1)
    low, _ = build_pasture(np.full((4, 4), 0.1), 2.0, 2.0, layout, seed=2)
    high, _ = build_pasture(np.full((4, 4), 0.2), 2.0, 2.0, layout, seed=2)
    np.testing.assert_allclose(high.vertices[4:, 2], 2 * low.vertices[4:, 2], rtol=1e-6)
    np.testing.assert_array_equal(high.triangles, low.triangles)


def test_field_at_reads_the_cell_under_each_position():
    field = np.arange(6.0).reshape(3, 2)
    assert field_at(field, 3.0, 2.0, np.array([0.1, 2.9, 1.5]),
                    np.array([0.1, 1.9, 0.5])).tolist() == [0.0, 5.0, 2.0]


def box_scene() -> Mesh:
    """Ground z = 0 over [-5, 5]^2 and a horizontal square top at z = 0.3 over [1, 2]^2."""
    vertices = np.array([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0],
                         [1, 1, 0.3], [2, 1, 0.3], [2, 2, 0.3], [1, 2, 0.3]], dtype=np.float32)
    triangles = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]], dtype=np.uint32)
    return Mesh(vertices, triangles, ground_triangles=2)


def test_ray_casting_matches_hand_computed_hits():
    caster = RayCaster(box_scene())
    angle = np.radians(30)
    origins = np.array([[0.0, 0.0, 2.0], [1.5, 1.5, 2.0], [0.0, 0.0, 2.0], [9.0, 9.0, 2.0]])
    directions = np.array([[0, 0, -1], [0, 0, -1], [np.sin(angle), 0, -np.cos(angle)],
                           [0, 0, 1]])
    t_hit, ground = caster.distances(origins, directions)
    np.testing.assert_allclose(t_hit[:3], [2.0, 1.7, 2.0 / np.cos(angle)], rtol=1e-6)
    assert np.isinf(t_hit[3])
    assert ground.tolist() == [True, False, True, False]


def test_the_paper_flight_and_its_noise():
    sensor = PaperSensor()
    assert beam_directions(sensor).shape == (512 * 8, 3)
    assert len(grid_poses(sensor, 10.0, 10.0)) == 34 * 34
    flat = PaperSensor(horizontal_beams=64, vertical_beams=4, grid_spacing_m=1.0, noise_m=0.004)
    caster = RayCaster(box_scene())
    poses = np.array([[-3.0, -3.0, 2.0]])  # over bare ground only
    cloud = fly(caster, flat, poses, np.random.default_rng(0))
    assert len(cloud) == 256
    ranges = np.linalg.norm(cloud - poses[0], axis=1)
    exact = 2.0 / -beam_directions(flat)[:, 2]
    assert np.std(ranges - exact) == pytest.approx(0.004, rel=0.15)
    too_close = PaperSensor(horizontal_beams=8, vertical_beams=2, noise_m=0.0, min_range_m=2.5)
    assert len(fly(caster, too_close, poses, np.random.default_rng(0))) == 0
