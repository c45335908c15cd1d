"""Atomic outputs and the tabular and array formats: Parquet (with units), JSON, NPY, heightmaps.

A stage writes every output to a temporary sibling and renames them all only when the stage
body has finished without error, so a failed run leaves the previous outputs untouched and
never a half-written file.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import uuid
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from pasture.grid import FieldGrid


class StagedOutputs:
    """Temporary paths for a stage's outputs, moved into place together on `commit`."""

    def __init__(self) -> None:
        self._pending: list[tuple[Path, Path]] = []
        self._tag = f".tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"

    def path(self, final: str | Path) -> Path:
        """A temporary path next to `final` (a file or a directory) to write the output to."""
        final = Path(final)
        final.parent.mkdir(parents=True, exist_ok=True)
        temporary = final.with_name(final.name + self._tag)
        self._pending.append((temporary, final))
        return temporary

    def commit(self) -> None:
        for temporary, final in self._pending:
            if not temporary.exists():
                raise FileNotFoundError(f"output {final} was declared but not written")
        for temporary, final in self._pending:
            if final.is_dir() and not final.is_symlink():
                trash = final.with_name(final.name + self._tag + ".old")
                final.rename(trash)
                temporary.rename(final)
                shutil.rmtree(trash)
            else:
                os.replace(temporary, final)
        self._pending.clear()

    def discard(self) -> None:
        for temporary, _ in self._pending:
            if temporary.is_dir():
                shutil.rmtree(temporary, ignore_errors=True)
            else:
                temporary.unlink(missing_ok=True)
        self._pending.clear()


@contextmanager
def staged_outputs() -> Iterator[StagedOutputs]:
    """Write outputs to temporary paths; all appear at once on success, none on failure."""
    outputs = StagedOutputs()
    try:
        yield outputs
    except BaseException:
        outputs.discard()
        raise
    outputs.commit()


def write_parquet(
    frame: pd.DataFrame,
    path: Path,
    units: dict[str, str] | None = None,
    metadata: dict[str, object] | None = None,
    digits: int | None = None,
) -> None:
    """Parquet with each column's unit in its field metadata and extra table metadata as JSON;
    float columns at `digits` significant digits (None: as computed), for tables of results
    whose hashes dvc.lock records, so that a summation order's last bits stay out of git."""
    if digits is not None:
        frame = frame.assign(**{name: [significant(v, digits) if np.isfinite(v) else v
                                       for v in frame[name]]
                                for name in frame.columns
                                if pd.api.types.is_float_dtype(frame[name])})
    table = pa.Table.from_pandas(frame, preserve_index=False)
    units = units or {}
    unknown = sorted(set(units) - set(frame.columns))
    if unknown:
        raise KeyError(f"units given for columns not in the table: {unknown}")
    fields = [
        field.with_metadata({"unit": units[field.name]}) if field.name in units else field
        for field in table.schema
    ]
    schema_metadata = dict(table.schema.metadata or {})
    if metadata:
        schema_metadata[b"pasture"] = json.dumps(json_safe(metadata), sort_keys=True,
                                                 allow_nan=False).encode()
    table = table.cast(pa.schema(fields, metadata=schema_metadata))
    pq.write_table(table, path)


def parquet_units(path: Path) -> dict[str, str]:
    """The unit of each column that has one."""
    schema = pq.read_schema(path)
    return {
        field.name: field.metadata[b"unit"].decode()
        for field in schema
        if field.metadata and b"unit" in field.metadata
    }


def parquet_metadata(path: Path) -> dict[str, object]:
    """The table metadata written by `write_parquet`."""
    metadata = pq.read_schema(path).metadata or {}
    return json.loads(metadata.get(b"pasture", b"{}"))


#: Significant digits of every float in the tracked metrics and series (git holds them): a
#: relative 1e-6 is far below any difference a comparison reports and far above the 1e-14 by
#: which another CPU's summation order moves a result, so that noise never reaches git.
TRACKED_DIGITS = 6


def significant(value: float, digits: int) -> float:
    """`value` rounded to `digits` significant digits (the shortest float that prints so)."""
    return float(f"{value:.{digits}g}")


def json_safe(data: object, digits: int | None = None) -> object:
    """`data` with every NaN or infinite float as None (JSON has no NaN, and a metrics file
    with one is not JSON: DVC, browsers and `json.loads` in other languages refuse it), and
    every other float to `digits` significant digits (None: as computed)."""
    if isinstance(data, float | np.floating):
        if not np.isfinite(data):
            return None
        return float(data) if digits is None else significant(float(data), digits)
    if isinstance(data, dict):
        return {key: json_safe(value, digits) for key, value in data.items()}
    if isinstance(data, list | tuple):
        return [json_safe(value, digits) for value in data]
    return data


def write_json(data: object, path: Path, digits: int | None = TRACKED_DIGITS) -> None:
    """Indented, sorted JSON; non-finite numbers become null, floats `digits` significant
    (`json_safe`; None for data that needs every digit, such as coordinates)."""
    path.write_text(json.dumps(json_safe(data, digits), indent=2, sort_keys=True,
                               allow_nan=False) + "\n")


def with_reasons(values: Mapping[str, object], reasons: Mapping[str, str]) -> dict[str, object]:
    """`values` with `<key>_why` beside each key that is None, so a null figure in
    `dvc metrics show` or a metrics file says why it is missing; a None without a reason
    is a bug and raises."""
    missing = [key for key, value in values.items() if value is None and key not in reasons]
    if missing:
        raise ValueError(f"no reason given for the null figure(s) {missing}")
    return dict(values) | {f"{key}_why": reasons[key] for key, value in values.items()
                           if value is None}


def write_csv(path: Path, columns: dict[str, object]) -> None:
    """Equal-length columns as CSV (a `dvc plots` source), floats to `TRACKED_DIGITS`
    significant digits."""
    def text(value: object) -> str:
        if isinstance(value, float | np.floating) and np.isfinite(value):
            return repr(significant(float(value), TRACKED_DIGITS))
        return str(value)

    names = list(columns)
    rows = zip(*(columns[name] for name in names), strict=True)
    path.write_text("\n".join([",".join(names), *(",".join(map(text, row)) for row in rows)])
                    + "\n")


def create_npy(path: Path, shape: tuple[int, ...], dtype: str = "float32") -> np.memmap:
    """A writable memory-mapped `.npy` file, so large arrays are filled without a RAM copy."""
    return np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=shape)


class NpyWriter:
    """A new `.npy` file (the header `create_npy` writes) filled block by block of whole rows
    with `os.pwrite`: `writer[start:stop] = rows`. Writing through a memory map costs a page
    fault per page (about 1 s for the 450 MB of a default heightmap stack); this writes into
    the page cache directly, 4x faster. `writer[a:b]` is a writer of those rows."""

    def __init__(self, path: Path, shape: tuple[int, ...], dtype: str = "float32") -> None:
        created = create_npy(path, shape, dtype)
        self._offset, self.dtype = created.offset, created.dtype
        del created
        self._handle = open(path, "r+b")
        self.shape = tuple(shape)
        self._first = 0
        self._row_bytes = int(np.prod(shape[1:], dtype=np.int64)) * self.dtype.itemsize

    def __getitem__(self, rows: slice) -> NpyWriter:
        start, stop, step = rows.indices(self.shape[0])
        if step != 1:
            raise ValueError("an NpyWriter takes blocks of consecutive rows")
        view = copy.copy(self)                   # the same open file, an offset further
        view.shape, view._first = (stop - start, *self.shape[1:]), self._first + start
        return view

    def __setitem__(self, rows: slice, values: np.ndarray) -> None:
        start, stop, step = rows.indices(self.shape[0])
        block = np.ascontiguousarray(values, dtype=self.dtype)
        if step != 1 or block.shape != (stop - start, *self.shape[1:]):
            raise ValueError(f"expected a block of shape {(stop - start, *self.shape[1:])}, "
                             f"got {block.shape}")
        os.pwrite(self._handle.fileno(), block.data,
                  self._offset + (self._first + start) * self._row_bytes)

    def close(self) -> None:
        self._handle.close()


@dataclass(frozen=True)
class Heightmaps:
    """The `synthesize` output: per-frame index, noisy and noise-free maps (memory-mapped)."""

    index: pd.DataFrame
    heights: np.ndarray
    truth: np.ndarray
    grid: FieldGrid


def grid_metadata(grid: FieldGrid) -> dict[str, object]:
    """The grid as stored in the heightmaps' index metadata."""
    return {"rows": grid.rows, "cols": grid.cols, "extent_x_m": grid.extent_x_m,
            "extent_y_m": grid.extent_y_m, "axes": ["x", "y"], "cell_centre": "(i+0.5)*dx"}


def open_heightmaps(folder: Path) -> Heightmaps:
    """Open a `synthesize` output folder lazily: the arrays stay on disk until sliced."""
    index_path = folder / "index.parquet"
    stored = parquet_metadata(index_path)["grid"]
    return Heightmaps(
        index=pd.read_parquet(index_path),
        heights=np.load(folder / "heights.npy", mmap_mode="r"),
        truth=np.load(folder / "truth.npy", mmap_mode="r"),
        grid=FieldGrid(int(stored["rows"]), int(stored["cols"]), float(stored["extent_x_m"]),
                       float(stored["extent_y_m"])),
    )
