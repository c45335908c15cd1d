"""Point-cloud files: LAS/LAZ (laspy + lazrs) and PLY (open3d), read and written the same way
for simulated and real flights. Coordinates are metres; LAS stores them as integers at a scale,
so the scale must be fine next to the range noise."""

from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np

from pasture.errors import InputError

SUFFIXES = (".las", ".laz", ".ply")
LAS_SCALE_M = 0.0001   # 0.1 mm: quantisation far below a 4 mm range noise


def write_cloud(points: np.ndarray, path: Path, acquired: datetime.date | None = None) -> None:
    """Write (n, 3) metres as LAS/LAZ (by suffix, 0.1 mm scale) or PLY. `acquired` is the LAS
    header's date (default today); simulated flights pass their day, so the bytes depend only
    on params and seed."""
    suffix = path.suffix.lower()
    if suffix in (".las", ".laz"):
        import laspy

        header = laspy.LasHeader(point_format=0, version="1.2")
        header.date = acquired or datetime.date.today()
        header.scales = np.full(3, LAS_SCALE_M)
        header.offsets = np.floor(points.min(axis=0)) if len(points) else np.zeros(3)
        data = laspy.LasData(header)
        data.x, data.y, data.z = points[:, 0], points[:, 1], points[:, 2]
        data.write(str(path), do_compress=suffix == ".laz")
        return
    if suffix == ".ply":
        import open3d as o3d

        cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(points.astype(np.float64)))
        if not o3d.t.io.write_point_cloud(str(path), cloud, write_ascii=False):
            raise OSError(f"{path}: open3d could not write the PLY file")
        return
    raise ValueError(f"{path}: unknown point-cloud format (use {', '.join(SUFFIXES)})")


def read_cloud(path: Path, max_scale_m: float) -> np.ndarray:
    """(n, 3) float64 metres from a LAS/LAZ/PLY file; refuses a LAS scale coarser than
    `max_scale_m` (it would quantise the heights more than the sensor noise)."""
    suffix = path.suffix.lower()
    if not path.exists():
        raise InputError(str(path), "no such point-cloud file")
    if suffix in (".las", ".laz"):
        import laspy

        try:
            data = laspy.read(str(path))
        except Exception as exc:  # laspy raises several types for a broken file
            raise InputError(str(path), f"not a readable LAS/LAZ file ({exc})") from None
        scale = float(np.max(data.header.scales))
        if scale > max_scale_m:
            raise InputError(str(path), f"LAS scale {scale:g} m is coarser than the "
                             f"{max_scale_m:g} m allowed (perceive.max_las_scale_m): it would "
                             "quantise heights more than the range noise")
        return np.column_stack([np.asarray(data.x), np.asarray(data.y), np.asarray(data.z)])
    if suffix == ".ply":
        import open3d as o3d

        cloud = o3d.t.io.read_point_cloud(str(path))
        if "positions" not in cloud.point:
            raise InputError(str(path), "PLY file has no vertex positions")
        return cloud.point.positions.numpy().astype(np.float64)
    raise InputError(str(path), f"unknown point-cloud format; expected {', '.join(SUFFIXES)}")
