"""Point-cloud files: LAS/LAZ/PLY round trips and the errors a bad file gets."""

from __future__ import annotations

import numpy as np
import pytest

from pasture.errors import InputError
from adapters.pointclouds import read_cloud, write_cloud


@pytest.mark.parametrize("suffix", [".las", ".laz", ".ply"])
def test_clouds_round_trip_at_a_tenth_of_a_millimetre(tmp_path, suffix):
    points = np.random.default_rng(0).uniform([-1, -1, 0], [11, 11, 0.3], (5000, 3))
    path = tmp_path / f"flight{suffix}"
    write_cloud(points, path)
    back = read_cloud(path, max_scale_m=0.001)
    assert back.shape == points.shape and back.dtype == np.float64
    np.testing.assert_allclose(back, points, atol=0.5e-4 + 1e-9)


def test_a_las_file_quantised_too_coarsely_is_refused(tmp_path):
    import laspy

    header = laspy.LasHeader(point_format=0, version="1.2")
    header.scales = np.array([0.01, 0.01, 0.01])
    data = laspy.LasData(header)
    data.x, data.y, data.z = np.zeros(3), np.ones(3), np.zeros(3)
    path = tmp_path / "coarse.las"
    data.write(str(path))
    with pytest.raises(InputError, match=r"coarse.las: LAS scale 0.01 m is coarser than the "
                                         r"0.001 m allowed"):
        read_cloud(path, max_scale_m=0.001)


def test_missing_broken_and_unknown_files_are_named(tmp_path):
    with pytest.raises(InputError, match="nope.laz: no such point-cloud file"):
        read_cloud(tmp_path / "nope.laz", 0.001)
    broken = tmp_path / "broken.las"
    broken.write_bytes(b"not a las file at all")
    with pytest.raises(InputError, match="broken.las: not a readable LAS/LAZ file"):
        read_cloud(broken, 0.001)
    text = tmp_path / "cloud.xyz"
    text.write_text("0 0 0\n")
    with pytest.raises(InputError, match="cloud.xyz: unknown point-cloud format"):
        read_cloud(text, 0.001)


def test_the_same_cloud_and_day_give_the_same_bytes(tmp_path):
    import datetime

    points = np.random.default_rng(1).uniform(0, 1, (100, 3))
    day = datetime.date(2020, 6, 1)
    write_cloud(points, tmp_path / "a.laz", acquired=day)
    write_cloud(points, tmp_path / "b.laz", acquired=day)
    assert (tmp_path / "a.laz").read_bytes() == (tmp_path / "b.laz").read_bytes()
    import laspy

    assert laspy.read(str(tmp_path / "a.laz")).header.date == day  # not the writing day
