"""Point-cloud files: round trips, the real LAS/LAZ/PLY corpus in tests/data (PROVENANCE.md),
and hostile files that must be clear errors, never a crash, a hang or uninitialised memory."""

from __future__ import annotations

import datetime
import struct
from pathlib import Path

import numpy as np
import pytest

from adapters.pointclouds import read_cloud, write_cloud
from pasture.errors import InputError

DATA = Path(__file__).parent / "data"
BIG = 10**9


def read(path: Path, max_scale_m: float = 0.001, max_points: int = BIG):
    return read_cloud(path, max_scale_m, max_points)


@pytest.mark.parametrize("suffix", [".las", ".laz", ".ply"])
def test_clouds_round_trip_at_a_tenth_of_a_millimetre(tmp_path, suffix):
    points = np.random.default_rng(0).uniform([-1, -1, 0], [11, 11, 0.3], (5000, 3))
    path = tmp_path / f"flight{suffix}"
    write_cloud(points, path)
    back = read(path)
    assert back.points.shape == points.shape and back.points.dtype == np.float64
    assert back.crs_wkt is None
    np.testing.assert_allclose(back.points, points, atol=0.5e-4 + 1e-9)


def test_a_crs_is_written_and_read_back(tmp_path):
    import pyproj

    points = np.random.default_rng(0).uniform(0, 10, (100, 3)) + [448000, 4650000, 300]
    path = tmp_path / "utm.laz"
    write_cloud(points, path, crs_wkt=pyproj.CRS.from_epsg(32615).to_wkt())
    cloud = read(path)
    assert pyproj.CRS.from_wkt(cloud.crs_wkt).to_epsg() == 32615
    np.testing.assert_allclose(cloud.points, points, atol=0.5e-4 + 1e-9)


# name: (points, CRS name or None) of laspy's test files (BSD-2-Clause)
REAL_LAS = {
    "1_4_w_evlr.laz": (1000, "NAD83(HARN) / New Mexico Central (ftUS)"),
    "autzen.las": (106, "NAD83(HARN) / Oregon GIC Lambert (ft)"),
    "extrabytes.las": (1065, None),
    "file_with_both_wkt_and_geotiff_vlrs.las": (25408, "NAD83_2011_Nebraska_ft"),
    "plane.laz": (28185, None),
    "simple.copc.laz": (1065, "NAD83 / Oregon LCC (m) + NAVD88 height (ftUS)"),
    "simple.las": (1065, None),
    "simple.laz": (1065, None),
    "simple1_1.las": (1065, None),
    "simple1_3.las": (999, None),
    "simple1_4.las": (22600, "Geographic Coordinate System"),
    "test1_4.las": (1000, "NAD83(HARN) / New Mexico Central (ftUS)"),
    "unregistered_extra_bytes.las": (4, None),
    "vegetation_1_3.las": (10683, None),
}


@pytest.mark.parametrize("name", sorted(REAL_LAS))
def test_real_las_files_parse_with_their_counts_and_crs(name):
    import pyproj

    count, crs = REAL_LAS[name]
    cloud = read(DATA / "las" / name, max_scale_m=0.01)
    assert len(cloud.points) == count and np.isfinite(cloud.points).all()
    assert (pyproj.CRS.from_wkt(cloud.crs_wkt).name if cloud.crs_wkt else None) == crs


def test_the_same_autzen_points_in_las_and_laz():
    las = read(DATA / "las" / "simple.las", 0.01).points
    laz = read(DATA / "las" / "simple.laz", 0.01).points
    np.testing.assert_array_equal(las, laz)
    assert las[0] == pytest.approx([637012.24, 849028.31, 431.66])


# name: vertices of the real PLY files
REAL_PLY = {
    "open3d_test_sample_ascii.ply": 7,
    "pdal_simple_text.ply": 3,
    "pdal_text_extradim.ply": 1,
    "trimesh_metadata.ply": 4,
}


@pytest.mark.parametrize("name", sorted(REAL_PLY))
def test_real_ply_files_parse(name):
    cloud = read(DATA / "ply" / name)
    assert cloud.points.shape == (REAL_PLY[name], 3) and np.isfinite(cloud.points).all()


def test_a_ply_with_crlf_lines_and_faces_reads_its_vertices():
    points = read(DATA / "ply" / "trimesh_metadata.ply").points
    np.testing.assert_array_equal(points, [[-4, -4, 0], [-4, 4, 0], [4, -4, 0], [4, 4, 0]])


def test_a_las_file_quantised_too_coarsely_is_refused():
    with pytest.raises(InputError, match=r"simple.las: LAS scale 0.01 m is coarser than the "
                                         r"0.001 m allowed"):
        read(DATA / "las" / "simple.las")


def patched(source: Path, target: Path, offset: int, fmt: str, value: int) -> Path:
    data = bytearray(source.read_bytes())
    struct.pack_into(fmt, data, offset, value)
    target.write_bytes(bytes(data))
    return target


def test_hostile_las_headers_are_refused_before_laspy_reads(tmp_path):
    simple = DATA / "las" / "simple.las"
    with pytest.raises(InputError, match="claims 1000000000 VLRs; the 0 bytes before the points"):
        read(patched(simple, tmp_path / "vlrs.las", 100, "<I", BIG), 0.01)
    with pytest.raises(InputError, match="claims 1000000000 points of 34 bytes; the file "
                                         "holds 36210"):
        read(patched(simple, tmp_path / "points.las", 107, "<I", BIG), 0.01)
    with pytest.raises(InputError, match="1065 points, more than the 1000 allowed"):
        read(simple, 0.01, max_points=1000)
    with pytest.raises(InputError, match="header size 227 and point offset 4294967295 do not"):
        read(patched(simple, tmp_path / "offset.las", 96, "<I", 2**32 - 1), 0.01)


@pytest.mark.parametrize("damage", ["truncated", "scrambled", "empty", "text"])
def test_broken_las_and_laz_files_are_named_errors(tmp_path, damage):
    original = (DATA / "las" / "simple.laz").read_bytes()
    content = {"truncated": original[: len(original) // 2],
               "scrambled": original[:2000] + bytes(reversed(original[2000:])),
               "empty": b"", "text": b"not a las file at all"}[damage]
    path = tmp_path / "broken.laz"
    path.write_bytes(content)
    with pytest.raises(InputError) as caught:
        read(path, 0.01)
    message = str(caught.value)
    assert message.startswith(f"{path}: ") and "\n" not in message


@pytest.mark.parametrize(("header", "body", "fragment"), [
    ("element vertex 2\nproperty float x\nproperty float y\n", b"0 0\n1 1\n",
     "PLY vertices must have float x, y, z; found x f4, y f4"),
    ("element vertex 1\nproperty int x\nproperty int y\nproperty int z\n", b"0 0 0\n",
     "found x i4, y i4, z i4"),
    ("element vertex 3\nproperty float x\nproperty float y\nproperty float z\n", b"0 0 0\n",
     "PLY header claims 3 vertices; the file ends before them"),
    ("element vertex 1\nproperty float x\nproperty float y\nproperty float z\n", b"0 zero 0\n",
     "PLY vertex data: could not convert string to float"),
])
def test_bad_ascii_ply_files_are_named_errors(tmp_path, header, body, fragment):
    path = tmp_path / "bad.ply"
    path.write_bytes(b"ply\nformat ascii 1.0\n" + header.encode() + b"end_header\n" + body)
    with pytest.raises(InputError, match=fragment):
        read(path)


def test_binary_ply_both_endians_and_a_lying_vertex_count(tmp_path):
    points = np.random.default_rng(2).uniform(0, 10, (50, 3))
    for form, endian in (("binary_little_endian", "<"), ("binary_big_endian", ">")):
        records = np.zeros(50, dtype=[("x", endian + "f8"), ("y", endian + "f8"),
                                      ("z", endian + "f8"), ("intensity", endian + "u2")])
        records["x"], records["y"], records["z"] = points.T
        header = (f"ply\nformat {form} 1.0\nelement vertex 50\nproperty double x\n"
                  "property double y\nproperty double z\nproperty ushort intensity\n"
                  "end_header\n").encode()
        path = tmp_path / f"{form}.ply"
        path.write_bytes(header + records.tobytes())
        np.testing.assert_array_equal(read(path).points, points)
        path.write_bytes(header.replace(b"vertex 50", b"vertex 1000000000") + records.tobytes())
        with pytest.raises(InputError, match="more than the 1000000 allowed"):
            read(path, max_points=10**6)
        with pytest.raises(InputError, match="claims 1000000000 vertices of 26 bytes"):
            read(path)


def test_missing_and_unknown_files_are_named(tmp_path):
    with pytest.raises(InputError, match="nope.laz: no such point-cloud file"):
        read(tmp_path / "nope.laz")
    text = tmp_path / "cloud.xyz"
    text.write_text("0 0 0\n")
    with pytest.raises(InputError, match="cloud.xyz: unknown point-cloud format"):
        read(text)


def test_the_same_cloud_and_day_give_the_same_bytes(tmp_path):
    points = np.random.default_rng(1).uniform(0, 1, (100, 3))
    day = datetime.date(2020, 6, 1)
    write_cloud(points, tmp_path / "a.laz", acquired=day)
    write_cloud(points, tmp_path / "b.laz", acquired=day)
    assert (tmp_path / "a.laz").read_bytes() == (tmp_path / "b.laz").read_bytes()
    import laspy

    assert laspy.read(str(tmp_path / "a.laz")).header.date == day  # not the writing day


def test_the_bounded_reader_reads_like_read_cloud_and_stops_a_slow_file(tmp_path):
    from adapters.pointclouds import BoundedReader

    path = DATA / "las" / "plane.laz"
    with BoundedReader(timeout_s=120) as reader:
        cloud = reader.read(path, 0.01, BIG)
        np.testing.assert_array_equal(cloud.points, read(path, 0.01).points)
        with pytest.raises(InputError, match="plane.laz: LAS scale 0.01 m is coarser"):
            reader.read(path, 0.001, BIG)          # an error in the worker, named the same
    with BoundedReader(timeout_s=1e-3) as reader:
        with pytest.raises(InputError, match=r"plane.laz: reading took more than 0.001 s "
                                             r"\(perceive.read_timeout_s\)"):
            reader.read(path, 0.01, BIG)


def test_reading_ahead_gives_every_cloud_in_order_and_names_the_file_that_fails(tmp_path):
    from adapters.pointclouds import BoundedReader

    rng = np.random.default_rng(4)
    day = datetime.date(2020, 6, 1)
    paths = []
    for count in (500, 700, 900):
        paths.append(tmp_path / f"{count}.laz")
        write_cloud(rng.uniform(0, 5, (count, 3)), paths[-1], acquired=day)
    with BoundedReader(timeout_s=120) as reader:
        read_ahead = list(reader.read_ahead(paths, 0.001, BIG))
        assert [path for path, _ in read_ahead] == paths
        for path, cloud in read_ahead:
            np.testing.assert_array_equal(cloud.points, read(path, 0.001).points)
        coarse = DATA / "las" / "plane.laz"            # quantised to 0.01 m: refused
        clouds = reader.read_ahead([paths[0], coarse, paths[1]], 0.001, BIG)
        assert next(clouds)[0] == paths[0]
        with pytest.raises(InputError, match="plane.laz: LAS scale 0.01 m is coarser"):
            next(clouds)
