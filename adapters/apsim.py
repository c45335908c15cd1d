"""APSIM Next Generation outputs: a DataStore `.db` (SQLite: a report table whose rows carry
`SimulationID` and `CheckpointID`, joined with `_Simulations` and `_Checkpoints`) or a CSV
export, read into the daily yield table.

One checkpoint is read (`growth.apsim.checkpoint`, APSIM's latest run is `Current`); optional
columns (harvest, LAI, soil water, simulation name) may be absent and are then listed. Every
sqlite or CSV failure is an `InputError` naming the file, never a traceback.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from adapters.params import ApsimParams
from pasture.errors import InputError
from pasture.history.growth import yields_from_report

OPTIONAL_FIELDS = ("harvested_kg_ha", "lai", "soil_water", "site")


@dataclass(frozen=True)
class ApsimOutput:
    yields: pd.DataFrame
    checkpoint: str | None              # None: the file has no checkpoints (an older export)
    absent_columns: list[str]           # configured optional columns the report lacks


def read_apsim(config: ApsimParams) -> ApsimOutput:
    path = Path(config.path)
    if not path.exists():
        raise InputError(str(path), "APSIM output not found (growth.apsim.path in params.yaml)")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        report, checkpoint = _read_csv(path, config.checkpoint)
    elif suffix == ".db":
        report, checkpoint = _read_datastore(path, config.table, config.checkpoint)
    else:
        raise InputError(str(path), "expected an APSIM `.db` DataStore or a `.csv` export")
    columns = config.columns.model_dump()
    absent = [f"{columns[key]} ({key})" for key in OPTIONAL_FIELDS
              if columns[key] is not None and columns[key] not in report.columns]
    for key in OPTIONAL_FIELDS:
        if columns[key] not in report.columns:
            columns[key] = None
    return ApsimOutput(yields_from_report(report, columns, source=str(path)), checkpoint, absent)


def _read_csv(path: Path, checkpoint: str) -> tuple[pd.DataFrame, str | None]:
    try:
        report = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, OSError) as exc:
        raise InputError(str(path), f"not a readable CSV export ({_one_line(exc)})") from None
    if "CheckpointName" in report.columns:
        names = sorted(report["CheckpointName"].astype(str).unique())
        if checkpoint not in names:
            raise InputError(str(path), f"checkpoint {checkpoint!r} (growth.apsim.checkpoint) "
                             f"is not in the export; its checkpoints: {', '.join(names)}")
        return report[report["CheckpointName"].astype(str) == checkpoint], checkpoint
    if "CheckpointID" in report.columns and report["CheckpointID"].nunique() > 1:
        ids = ", ".join(map(str, sorted(report["CheckpointID"].unique())))
        raise InputError(str(path), f"rows of several checkpoints (CheckpointID {ids}) and no "
                         "CheckpointName column to choose one by; export a single checkpoint")
    return report, None


def _read_datastore(path: Path, table: str, checkpoint: str) -> tuple[pd.DataFrame, str | None]:
    try:
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as connection:
            return _query_report(connection, path, table, checkpoint)
    except (sqlite3.Error, pd.errors.DatabaseError) as exc:
        raise InputError(str(path), f"not a readable APSIM DataStore (sqlite: "
                         f"{_one_line(exc)})") from None


def _query_report(connection: sqlite3.Connection, path: Path, table: str,
                  checkpoint: str) -> tuple[pd.DataFrame, str | None]:
    tables = {row[0] for row in connection.execute(
        "SELECT name FROM sqlite_master WHERE type = 'table'")}
    if table not in tables:
        reports = sorted(name for name in tables if not name.startswith("_"))
        raise InputError(str(path), f"no table {table!r} (growth.apsim.table); report tables: "
                         f"{', '.join(reports) or 'none'}")
    columns = {row[1] for row in connection.execute(f'PRAGMA table_info("{table}")')}
    select = f'SELECT r.* FROM "{table}" AS r'
    if "SimulationID" in columns and "_Simulations" in tables:
        select = (f'SELECT r.*, s.Name AS SimulationName FROM "{table}" AS r '
                  "LEFT JOIN _Simulations AS s ON r.SimulationID = s.ID")
    if "CheckpointID" not in columns:
        return pd.read_sql_query(select, connection), None
    used = [row[0] for row in connection.execute(
        f'SELECT DISTINCT CheckpointID FROM "{table}" ORDER BY CheckpointID')]
    names: dict[int, str] = {}
    if "_Checkpoints" in tables:
        names = dict(connection.execute("SELECT ID, Name FROM _Checkpoints").fetchall())
    unknown = [str(i) for i in used if i not in names]
    if unknown:
        raise InputError(str(path), f"rows of {table!r} name checkpoints "
                         f"{', '.join(unknown)} that _Checkpoints does not list "
                         f"({', '.join(names.values()) or 'no checkpoints'})")
    wanted = [i for i, name in names.items() if name == checkpoint]
    if not wanted:
        raise InputError(str(path), f"checkpoint {checkpoint!r} (growth.apsim.checkpoint) is "
                         f"not in the DataStore; its checkpoints: {', '.join(names.values())}")
    report = pd.read_sql_query(select + " WHERE r.CheckpointID = ?", connection,
                               params=(wanted[0],))
    if report.empty:
        raise InputError(str(path), f"table {table!r} has no rows of checkpoint {checkpoint!r}; "
                         f"its rows are of {', '.join(names[i] for i in used)}")
    return report, checkpoint


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__
