"""The simulated pasture and LiDAR: true heights by construction, ray casting against hand-
computed hits, the paper's flight pattern."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from adapters.params import Vlp16SensorParams
from pasture.perception.lidar import (
    PaperSensor,
    RayCaster,
    Vlp16Sensor,
    beam_directions,
    calibrate_gap_fraction,
    fly,
    gap_fraction,
    grid_poses,
    lawnmower_path,
    measure,
    path_length,
    position_on_path,
)
from pasture.perception.pasture import (
    DEFAULT_SPECIES,
    Layout,
    Mesh,
    build_pasture,
    field_at,
    plant_layout,
    ring_layout,
)
from tests.conftest import default_params


def paper_sensor(**changes) -> PaperSensor:
    """The paper's sensor as params.yaml's `lidar.sensor` sets it, with `changes`."""
    values = default_params().lidar.sensor.model_dump(exclude={"mode"})
    return replace(PaperSensor(**values), **changes)


IDEAL = {"trajectory_sigma_m": 0.0, "attitude_sigma_deg": 0.0, "wind_sway_m": 0.0,
         "second_return_share": 0.0}


def vlp16_sensor(**changes) -> Vlp16Sensor:
    """The VLP-16 with the schema's `vlp16` defaults (a field flight's error sources turned
    off), with `changes`."""
    values = Vlp16SensorParams(mode="vlp16").model_dump(exclude={"mode"})
    return replace(Vlp16Sensor(**values), **(IDEAL | changes))


def test_a_field_flights_error_sources_move_the_returns_as_set():
    """Over the box scene: the ideal flight's returns lie on the ground or the box top; the
    trajectory's drift spreads the ground returns by about its sigma, the wind moves only the
    box's returns sideways, and second returns add ground points under the box."""
    caster = RayCaster(box_scene())
    ideal = paper_sensor(horizontal_beams=32, vertical_beams=4, grid_spacing_m=0.25,
                         noise_m=0.0)
    clean = fly(caster, ideal, 3.0, 3.0, np.random.default_rng(0))
    assert_on_ground_or_box(clean)
    drifting = replace(ideal, trajectory_sigma_m=0.02, drift_length_m=60.0)
    ground = fly(caster, drifting, 3.0, 3.0, np.random.default_rng(0))
    low = ground[ground[:, 2] < 0.15, 2]
    assert 0.005 < np.std(low) < 0.04 and len(ground) == len(clean)
    tilting = replace(ideal, attitude_sigma_deg=0.5)
    tilted = fly(caster, tilting, 3.0, 3.0, np.random.default_rng(0))
    assert 0 < np.std(tilted[tilted[:, 2] < 0.15, 2]) < 0.05
    windy = fly(caster, replace(ideal, wind_sway_m=0.05), 3.0, 3.0, np.random.default_rng(0))
    np.testing.assert_allclose(windy[:, 2], clean[:, 2])
    on_top = np.abs(clean[:, 2] - 0.3) < 1e-5
    assert np.std(windy[on_top, 0] - clean[on_top, 0]) == pytest.approx(0.05, rel=0.1)
    np.testing.assert_array_equal(windy[~on_top], clean[~on_top])
    doubled = fly(caster, replace(ideal, second_return_share=0.5), 3.0, 3.0,
                  np.random.default_rng(0))
    extra = doubled[len(clean):]
    assert len(extra) == pytest.approx(0.5 * on_top.sum(), rel=0.1)
    assert np.abs(extra[:, 2]).max() < 1e-4             # the ground under the box top
    slant = 0.3 * np.tan(np.radians(ideal.half_fov_deg)) * np.sqrt(2)   # oblique beams
    assert ((extra[:, :2] >= 1 - slant) & (extra[:, :2] <= 2 + slant)).all()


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
    sensor = paper_sensor(horizontal_beams=512)       # the authors' (the paper profile)
    assert beam_directions(sensor).shape == (512 * 8, 3)
    assert len(grid_poses(sensor, 10.0, 10.0)) == 34 * 34
    flat = paper_sensor(horizontal_beams=64, vertical_beams=4, grid_spacing_m=1.0, noise_m=0.004)
    caster = RayCaster(box_scene())
    pose = np.array([-3.0, -3.0, 2.0])  # over bare ground only
    directions = beam_directions(flat)
    origins = np.tile(pose, (len(directions), 1))
    cloud = measure(caster, origins, directions, flat, np.random.default_rng(0))
    assert len(cloud) == 256
    ranges = np.linalg.norm(cloud - pose, axis=1)
    exact = 2.0 / -directions[:, 2]
    assert np.std(ranges - exact) == pytest.approx(0.004, rel=0.15)
    too_close = paper_sensor(horizontal_beams=8, vertical_beams=2, noise_m=0.0, min_range_m=2.5)
    few = beam_directions(too_close)
    assert len(measure(caster, np.tile(pose, (len(few), 1)), few, too_close,
                       np.random.default_rng(0))) == 0
    half = paper_sensor(horizontal_beams=64, vertical_beams=4, drop_probability=0.5)
    kept = measure(caster, origins, directions, half, np.random.default_rng(1))
    assert 0.4 < len(kept) / 256 < 0.6


def assert_on_ground_or_box(cloud: np.ndarray) -> None:
    """Noise-free returns of `box_scene` lie on the ground or on the box top (which has no
    walls: oblique rays reach the ground beneath its edges)."""
    top = np.abs(cloud[:, 2] - 0.3) < 1e-5
    assert (top | (np.abs(cloud[:, 2]) < 1e-5)).all()
    assert top.any()
    assert ((cloud[top, :2] >= 1 - 1e-5) & (cloud[top, :2] <= 2 + 1e-5)).all()


def test_a_whole_paper_flight_covers_the_plot_from_every_grid_pose():
    sensor = paper_sensor(horizontal_beams=16, vertical_beams=2, grid_spacing_m=0.5, noise_m=0.0)
    cloud = fly(RayCaster(box_scene()), sensor, 3.0, 3.0, np.random.default_rng(0))
    assert len(cloud) == 7 * 7 * 32  # every ray hits the ground or the box top
    assert_on_ground_or_box(cloud)


def test_the_lawnmower_path_sweeps_lanes_back_and_forth_over_the_plot():
    path = lawnmower_path(10.0, 3.0, 1.0, 1.0)
    np.testing.assert_allclose(path, [[-1, 0], [11, 0], [11, 1], [-1, 1], [-1, 2], [11, 2],
                                      [11, 3], [-1, 3]])
    assert path_length(path) == pytest.approx(4 * 12 + 3)
    xy, heading = position_on_path(path, np.array([0.0, 6.0, 12.5, 18.0]))
    np.testing.assert_allclose(xy, [[-1, 0], [5, 0], [11, 0.5], [6, 1]])
    np.testing.assert_allclose(heading, [0.0, 0.0, np.pi / 2, np.pi])


def test_the_vlp16_fires_288k_points_a_second_in_planes_across_the_track():
    sensor = vlp16_sensor(noise_m=0.0, speed_m_s=2.0, lane_spacing_m=2.0)
    assert sensor.points_per_second == pytest.approx(288_000)
    chunks = list(sensor.rays(2.0, 2.0, chunk=50_000))
    origins = np.concatenate([o for o, _ in chunks])
    directions = np.concatenate([d for _, d in chunks])
    seconds = path_length(lawnmower_path(2.0, 2.0, 2.0, 1.0)) / 2.0
    assert len(directions) == pytest.approx(seconds * 288_000 / 2, rel=0.01)  # downward half
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0, rtol=1e-9)
    assert (directions[:, 2] < 0).all()
    np.testing.assert_allclose(origins[:, 2], 2.0)
    first_lane = (origins[:, 1] == 0.0) & (origins[:, 0] < 2.5)  # heading +x, before the turn
    elevations = np.degrees(np.arcsin(directions[first_lane, 0]))
    np.testing.assert_allclose(np.unique(np.round(elevations, 6)), np.arange(-15, 16, 2))
    cloud = fly(RayCaster(box_scene()), sensor, 2.0, 2.0, np.random.default_rng(0))
    assert (cloud[:, 2] > 0.15).sum() > 1000
    assert_on_ground_or_box(cloud)


def test_a_mowed_ring_stands_short_grass_around_the_plot_only():
    ring = ring_layout(250.0, 2.0, 2.0, 0.5, 5, seed=4)
    assert len(ring.x_m) == round(250 * (9.0 - 4.0))
    inside = (ring.x_m >= 0) & (ring.x_m < 2) & (ring.y_m >= 0) & (ring.y_m < 2)
    assert not inside.any()
    assert (np.abs(ring.x_m - 1) <= 1.5).all() and (np.abs(ring.y_m - 1) <= 1.5).all()
    layout = plant_layout(40, 2.0, 2.0, 5, seed=1)
    bare, heights = build_pasture(np.full((4, 4), 0.2), 2.0, 2.0, layout, margin_m=0.5)
    mowed, with_ring = build_pasture(np.full((4, 4), 0.2), 2.0, 2.0, layout, margin_m=0.5,
                                     ring=ring, ring_height_m=0.03)
    np.testing.assert_allclose(with_ring, heights)  # true heights are the plot's plants
    assert len(mowed.triangles) > len(bare.triangles)
    v = mowed.vertices[4:]
    far = (v[:, 0] < -0.25) | (v[:, 0] > 2.25) | (v[:, 1] < -0.25) | (v[:, 1] > 2.25)
    assert far.sum() > 0  # beyond the reach of plot plants: the ring's grass
    assert v[far, 2].max() == pytest.approx(0.03, rel=1e-5)


def test_blade_widths_calibrate_to_the_canopy_gap_fraction_asked_for():
    layout = plant_layout(1000, 2.0, 2.0, 5, seed=1)
    field = np.full((20, 20), 0.15)
    open_canopy, reached_open = calibrate_gap_fraction(field, 2.0, 2.0, layout, DEFAULT_SPECIES,
                                                       0.4)
    closed, reached_closed = calibrate_gap_fraction(field, 2.0, 2.0, layout, DEFAULT_SPECIES,
                                                    0.1)
    assert reached_open == pytest.approx(0.4, abs=0.005)
    assert reached_closed == pytest.approx(0.1, abs=0.005)
    assert closed[0].width_m > open_canopy[0].width_m
    mesh, _ = build_pasture(field, 2.0, 2.0, layout, closed)
    assert gap_fraction(RayCaster(mesh), 2.0, 2.0, samples=150) == pytest.approx(0.1, abs=0.005)
    with pytest.raises(ValueError, match="out of reach"):
        calibrate_gap_fraction(field, 2.0, 2.0, plant_layout(2, 2.0, 2.0, 5, seed=1),
                               DEFAULT_SPECIES, 0.1)


def test_flights_are_the_same_clouds_whatever_the_number_of_workers(tmp_path):
    import datetime

    from adapters.fanout import map_items
    from pasture.perception.simulation import SimulatedPasture
    from stages.lidar import FlightJob, fly_and_write

    field = np.full((10, 10), 0.08)       # calibrated, as the stage's scene is
    scene = SimulatedPasture.build(400, 2.0, 2.0, 3, "bare", 0.5, 0.0, 0.03, 0.3, field)
    sensor = paper_sensor(horizontal_beams=16, vertical_beams=2, grid_spacing_m=0.5)

    def flights(workers: int) -> list[tuple[dict, float]]:
        folder = tmp_path / f"workers{workers}"
        folder.mkdir()
        jobs = [FlightJob(scene, field * scale, sensor, (3, day), folder / f"{day}.laz",
                          datetime.date(2020, 6, day)) for day, scale in ((1, 1.0), (2, 1.5))]
        return map_items(fly_and_write, jobs, workers, spawn=True)

    alone, pooled = flights(1), flights(2)
    assert [row for row, _ in alone] == [row for row, _ in pooled]
    assert alone[0][0]["points"] > 0 and alone[0][0]["triangles"] > 0
    for day in (1, 2):
        assert ((tmp_path / "workers1" / f"{day}.laz").read_bytes()
                == (tmp_path / "workers2" / f"{day}.laz").read_bytes())
    assert ((tmp_path / "workers1" / "1.laz").read_bytes()
            != (tmp_path / "workers1" / "2.laz").read_bytes())   # each day its own flight
