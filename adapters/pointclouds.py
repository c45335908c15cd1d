"""Point-cloud files: LAS/LAZ (laspy + lazrs) and PLY, written the same way for simulated and
real flights, and read so that a broken file is a clear error naming it, never a crash or a hang.

Before a library sees a file its header is checked against the file's size (a header claiming a
billion VLRs or points is refused at once); every failure of laspy or lazrs, Rust panics
included, becomes an `InputError`. PLY is read here (ascii and binary), and must have float
x, y, z. `BoundedReader` adds a time bound and survives a crash of native code. Coordinates are
metres; LAS stores them as integers at a scale, so the scale must be fine next to the range
noise. A LAS file's CRS (WKT or GeoTIFF keys) is read with it.
"""

from __future__ import annotations

import datetime
import multiprocessing
import re
import struct
import time
from collections.abc import Iterator
from concurrent.futures import Future, ProcessPoolExecutor, TimeoutError
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pasture.errors import InputError

SUFFIXES = (".las", ".laz", ".ply")
LAS_SCALE_M = 0.0001   # 0.1 mm: quantisation far below a 4 mm range noise
LAZ_MAX_RATIO = 64     # a LAZ file's points take at least 1/64 of their uncompressed size
VLR_HEADER_BYTES, EVLR_HEADER_BYTES = 54, 60


@dataclass(frozen=True)
class Cloud:
    """A flight's points, (n, 3) float64 metres, and their CRS as WKT (None: local)."""

    points: np.ndarray
    crs_wkt: str | None


def write_cloud(points: np.ndarray, path: Path, acquired: datetime.date | None = None,
                crs_wkt: str | None = None) -> None:
    """Write (n, 3) metres as LAS/LAZ (by suffix, 0.1 mm scale; `crs_wkt` as a WKT VLR) or PLY.
    `acquired` is the LAS header's date (default today); simulated flights pass their day, so
    the bytes depend only on params and seed."""
    suffix = path.suffix.lower()
    if suffix in (".las", ".laz"):
        import laspy

        header = laspy.LasHeader(point_format=6 if crs_wkt else 0,
                                 version="1.4" if crs_wkt else "1.2")
        header.date = acquired or datetime.date.today()
        header.scales = np.full(3, LAS_SCALE_M)
        header.offsets = np.floor(points.min(axis=0)) if len(points) else np.zeros(3)
        if crs_wkt:
            import pyproj

            header.add_crs(pyproj.CRS.from_wkt(crs_wkt))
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


NAME_DATE = re.compile(r"(?<!\d)(\d{4})-?(\d{2})-?(\d{2})(?!\d)")


def flight_date(path: Path) -> datetime.date | None:
    """The day a cloud was flown: a date in its file name (2020-07-01 or 20200701) first, as
    tools often stamp the LAS header with the day of processing instead; else the LAS
    header's creation date; else None."""
    for match in NAME_DATE.finditer(path.name):
        try:
            return datetime.date(*(int(part) for part in match.groups()))
        except ValueError:
            continue
    if path.suffix.lower() not in (".las", ".laz"):
        return None
    import laspy

    try:
        with laspy.open(str(path)) as reader:
            return reader.header.date
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException:  # an unreadable header: reading the cloud names the problem
        return None


def read_cloud(path: Path, max_scale_m: float, max_points: int) -> Cloud:
    """A LAS/LAZ/PLY file's points and CRS. Refuses a LAS scale coarser than `max_scale_m` (it
    would quantise heights more than the sensor noise) and files of more than `max_points`."""
    suffix = path.suffix.lower()
    if not path.is_file():
        raise InputError(str(path), "no such point-cloud file")
    if suffix in (".las", ".laz"):
        return _read_las(path, max_scale_m, max_points)
    if suffix == ".ply":
        return Cloud(_read_ply(path, max_points), None)
    raise InputError(str(path), f"unknown point-cloud format; expected {', '.join(SUFFIXES)}")


def _read_in_worker(path: Path, max_scale_m: float, max_points: int) -> Cloud | str:
    try:
        return read_cloud(path, max_scale_m, max_points)
    except InputError as exc:       # sent back as text: the parent raises it, naming the file
        return exc.problem


class BoundedReader:
    """`read_cloud` in a worker process that is killed when a file takes more than
    `timeout_s`: libraries offer no time bound, and a crash in native code (a segfault) ends
    the worker, not the stage. One worker serves every file (spawned, so it starts clean)."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> BoundedReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the worker (it is started again by the next `read`)."""
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def read(self, path: Path, max_scale_m: float, max_points: int) -> Cloud:
        return self._collect(path, self._submit(path, max_scale_m, max_points))

    def read_ahead(self, paths: list[Path], max_scale_m: float,
                   max_points: int) -> Iterator[tuple[Path, Cloud]]:
        """Each file's cloud in order, the next file read while the caller works on this one
        (the worker then runs beside the caller: two cores busy). Each file keeps its own
        `timeout_s`, counted from when the worker could start on it."""
        upcoming = self._submit(paths[0], max_scale_m, max_points) if paths else None
        for position, path in enumerate(paths):
            cloud = self._collect(path, upcoming)
            if position + 1 < len(paths):
                upcoming = self._submit(paths[position + 1], max_scale_m, max_points)
            yield path, cloud

    def _submit(self, path: Path, max_scale_m: float,
                max_points: int) -> tuple[Future, float]:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
        return (self._pool.submit(_read_in_worker, path, max_scale_m, max_points),
                time.monotonic())

    def _collect(self, path: Path, submitted: tuple[Future, float]) -> Cloud:
        future, since = submitted
        try:
            result = future.result(timeout=max(0.0, since + self.timeout_s - time.monotonic()))
        except TimeoutError:
            self._kill()
            raise InputError(str(path), f"reading took more than {self.timeout_s:g} s "
                             "(perceive.read_timeout_s): a damaged file, or a cloud to tile") \
                from None
        except BrokenProcessPool:
            self._pool = None
            raise InputError(str(path), "the point-cloud reader crashed on this file (a fault "
                             "in laspy, lazrs or the file)") from None
        if isinstance(result, str):
            raise InputError(str(path), result)
        return result

    def _kill(self) -> None:
        for process in list(getattr(self._pool, "_processes", {}).values()):
            process.kill()
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = None


def check_las_header(path: Path, max_points: int) -> int:
    """The point count of a LAS/LAZ file after checking its header against the file size."""
    size = path.stat().st_size
    with path.open("rb") as file:
        head = file.read(375)
    if len(head) < 227 or head[:4] != b"LASF":
        raise InputError(str(path), "not a LAS/LAZ file (no LASF header)")
    major, minor = head[24], head[25]
    header_size, point_offset, vlrs = struct.unpack_from("<HII", head, 94)
    point_format, record_length, legacy_count = struct.unpack_from("<BHI", head, 104)
    count = legacy_count
    evlrs = 0
    if (major, minor) >= (1, 4) and len(head) >= 255:
        evlr_start, evlrs, count_14 = struct.unpack_from("<QIQ", head, 235)
        count = count_14 or legacy_count
    if not 227 <= header_size <= point_offset <= size:
        raise InputError(str(path), f"LAS header: header size {header_size} and point offset "
                         f"{point_offset} do not fit a {size}-byte file")
    if vlrs * VLR_HEADER_BYTES > point_offset - header_size:
        room = point_offset - header_size
        raise InputError(str(path), f"LAS header claims {vlrs} VLRs; the {room} bytes before "
                         f"the points hold at most {room // VLR_HEADER_BYTES}")
    if evlrs * EVLR_HEADER_BYTES > size:
        raise InputError(str(path), f"LAS header claims {evlrs} extended VLRs in a {size}-byte "
                         "file")
    compressed = point_format >= 64 or path.suffix.lower() == ".laz"
    room = (size - point_offset) * (LAZ_MAX_RATIO if compressed else 1)
    if count * record_length > room:
        raise InputError(str(path), f"LAS header claims {count} points of {record_length} bytes; "
                         f"the file holds {size - point_offset} bytes of points")
    if count > max_points:
        raise InputError(str(path), f"{count} points, more than the {max_points} allowed "
                         "(perceive.max_points): thin or tile the cloud")
    return count


def _read_las(path: Path, max_scale_m: float, max_points: int) -> Cloud:
    check_las_header(path, max_points)
    import laspy

    try:
        data = laspy.read(str(path))
        crs = data.header.parse_crs()
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # laspy, lazrs (Rust panics are BaseExceptions) and pyproj
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(str(path), f"not a readable LAS/LAZ file ({detail})") from None
    unit, metres_per_unit = _axis_unit(crs)
    scale = float(np.max(data.header.scales))
    if scale * metres_per_unit > max_scale_m:
        in_metres = "" if unit == "m" else f" ({scale * metres_per_unit:.4g} m)"
        raise InputError(str(path), f"LAS scale {scale:g} {unit}{in_metres} is coarser than "
                         f"the {max_scale_m:g} m allowed (perceive.max_las_scale_m): it would "
                         "quantise heights more than the range noise")
    points = np.column_stack([np.asarray(data.x), np.asarray(data.y), np.asarray(data.z)])
    return Cloud(points.astype(np.float64), crs.to_wkt() if crs is not None else None)


def _axis_unit(crs) -> tuple[str, float]:
    """The unit a LAS file's coordinates (and so its scale) are in: its CRS's first axis
    unit, with metres per unit; metres where the file names no CRS."""
    if crs is None:
        return "m", 1.0
    axes = [axis for sub in (crs.sub_crs_list or [crs]) for axis in sub.axis_info]
    if not axes or axes[0].unit_name in ("metre", "meter"):
        return "m", 1.0
    return axes[0].unit_name, float(axes[0].unit_conversion_factor)


PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
             "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
             "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
             "float64": "f8"}
PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


@dataclass
class _PlyElement:
    name: str
    count: int
    properties: list[tuple[str, str]]   # (name, numpy type); lists have type "list"


def _ply_header(path: Path) -> tuple[str | None, list[_PlyElement], int]:
    with path.open("rb") as file:
        head = file.read(65536)
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        raise InputError(str(path), "not a PLY file (no 'ply' ... 'end_header' header)")
    body_start = head.index(b"\n", end) + 1 if b"\n" in head[end:] else len(head)
    try:
        lines = head[:end].decode("ascii").splitlines()[1:]
    except UnicodeDecodeError:
        raise InputError(str(path), "PLY header is not ASCII text") from None
    form, elements = None, []
    for line in lines:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) >= 2 and words[1] in PLY_FORMATS:
            form = words[1]
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append(_PlyElement(words[1], int(words[2]), []))
        elif words[0] == "property" and elements and len(words) == 3 and words[1] in PLY_TYPES:
            elements[-1].properties.append((words[2], PLY_TYPES[words[1]]))
        elif words[0] == "property" and elements and len(words) == 5 and words[1] == "list":
            elements[-1].properties.append((words[4], "list"))
        else:
            raise InputError(str(path), f"PLY header: cannot read the line {line!r}")
    if form is None:
        raise InputError(str(path), "PLY header has no 'format ascii|binary_little_endian|"
                         "binary_big_endian 1.0' line")
    return form, elements, body_start


def _read_ply(path: Path, max_points: int) -> np.ndarray:
    form, elements, body_start = _ply_header(path)
    vertex = next((e for e in elements if e.name == "vertex"), None)
    types = dict(vertex.properties) if vertex else {}
    if vertex is None or any(types.get(axis) not in ("f4", "f8") for axis in "xyz"):
        found = ", ".join(f"{n} {t}" for n, t in (vertex.properties if vertex else []))
        raise InputError(str(path), f"PLY vertices must have float x, y, z; found "
                         f"{found or 'no vertex element'}")
    if "list" in types.values():
        raise InputError(str(path), "PLY vertex element has list properties")
    if vertex.count > max_points:
        raise InputError(str(path), f"{vertex.count} points, more than the {max_points} "
                         "allowed (perceive.max_points): thin or tile the cloud")
    before = elements[:elements.index(vertex)]
    size = path.stat().st_size
    if form == "ascii":
        return _read_ply_ascii(path, vertex, sum(e.count for e in before), body_start)
    endian = PLY_FORMATS[form]
    if any(t == "list" for e in before for _, t in e.properties):
        raise InputError(str(path), "PLY elements with lists before the vertices are not read")
    offset = body_start + sum(e.count * np.dtype([(n, endian + t) for n, t in e.properties])
                              .itemsize for e in before)
    dtype = np.dtype([(name, endian + kind) for name, kind in vertex.properties])
    if offset + vertex.count * dtype.itemsize > size:
        raise InputError(str(path), f"PLY header claims {vertex.count} vertices of "
                         f"{dtype.itemsize} bytes; the file is {size} bytes")
    records = np.fromfile(path, dtype=dtype, count=vertex.count, offset=offset)
    points = np.column_stack([records[axis].astype(np.float64) for axis in "xyz"])
    return points


def _read_ply_ascii(path: Path, vertex: _PlyElement, skip: int, body_start: int) -> np.ndarray:
    columns = [name for name, _ in vertex.properties]
    with path.open("rb") as file:
        file.seek(body_start)
        lines = [file.readline() for _ in range(skip + vertex.count)][skip:]
    if len(lines) < vertex.count or (lines and not lines[-1].strip()):
        raise InputError(str(path), f"PLY header claims {vertex.count} vertices; the file "
                         "ends before them")
    try:
        values = np.array([[float(v) for v in line.split()[:len(columns)]] for line in lines])
    except ValueError as exc:
        raise InputError(str(path), f"PLY vertex data: {exc}") from None
    if values.shape != (vertex.count, len(columns)):
        raise InputError(str(path), f"PLY vertex lines do not all have {len(columns)} values")
    return values[:, [columns.index(axis) for axis in "xyz"]]
