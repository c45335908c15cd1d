"""Point-cloud reading: what the checks before a library cost, and the PLY reader against
open3d's.

Writes a 5 M point cloud (a 10 m plot, canopy and mowed ground) as LAZ and as binary PLY, then
prints seconds for `read_cloud` (header checked against the file size, laspy + lazrs, CRS
parsed) against `laspy.read` alone (the baseline), for `BoundedReader` (the same in a worker
process with a time bound, as `perceive` reads) against `read_cloud`, and for the project's PLY
reader against `open3d.t.io.read_point_cloud` on the same file.
Run: `python bench/readers.py [--points 5000000]`.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from adapters.pointclouds import BoundedReader, read_cloud, write_cloud
from timing import best_of


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--points", type=int, default=5_000_000)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    xy = rng.uniform(-1.0, 11.0, (args.points, 2))
    cloud = np.column_stack([xy, rng.uniform(0, 0.3, args.points)])
    with tempfile.TemporaryDirectory() as folder:
        laz, ply = Path(folder) / "flight.laz", Path(folder) / "flight.ply"
        write_cloud(cloud, laz)
        write_cloud(cloud, ply)
        import laspy
        import open3d as o3d

        ours = best_of(3, lambda: read_cloud(laz, 0.001, 10**9))
        base = best_of(3, lambda: laspy.read(str(laz)))
        print(f"LAZ {args.points:,} points: read_cloud {ours:.3f} s, laspy.read {base:.3f} s "
              f"(ratio {ours / base:.2f})")
        direct = best_of(3, lambda: read_cloud(laz, 0.001, 10**9))
        with BoundedReader(timeout_s=600) as reader:
            started = time.perf_counter()
            reader.read(laz, 0.001, 10**9)
            first = time.perf_counter() - started
            bounded = best_of(3, lambda: reader.read(laz, 0.001, 10**9))
        print(f"LAZ in a worker: BoundedReader {bounded:.3f} s (first read, with the worker's "
              f"start, {first:.3f} s), read_cloud {direct:.3f} s (ratio {bounded / direct:.2f})")
        ours = best_of(3, lambda: read_cloud(ply, 0.001, 10**9))
        base = best_of(3, lambda: o3d.t.io.read_point_cloud(str(ply)).point.positions.numpy())
        print(f"PLY {args.points:,} points: read_cloud {ours:.3f} s, open3d {base:.3f} s "
              f"(ratio {ours / base:.2f})")


if __name__ == "__main__":
    main()
