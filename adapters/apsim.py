"""APSIM Next Generation outputs: a DataStore `.db` (its Report table joined with
`_Simulations`) or a CSV export, read into the daily yield table."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pandas as pd

from adapters.params import ApsimParams
from pasture.errors import InputError
from pasture.history.growth import yields_from_report


def read_apsim(config: ApsimParams) -> pd.DataFrame:
    path = Path(config.path)
    if not path.exists():
        raise InputError(str(path), "APSIM output not found (growth.apsim.path in params.yaml)")
    columns = config.columns.model_dump()
    if path.suffix.lower() == ".csv":
        report = pd.read_csv(path)
    elif path.suffix.lower() == ".db":
        report = _read_apsim_db(path, config.table)
    else:
        raise InputError(str(path), "expected an APSIM `.db` or a `.csv` export")
    return yields_from_report(report, columns, source=str(path))


def _read_apsim_db(path: Path, table: str) -> pd.DataFrame:
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as connection:
        tables = {row[0] for row in connection.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table'")}
        if table not in tables:
            raise InputError(str(path), f"no table {table!r}; tables: {sorted(tables)}")
        if "_Simulations" in tables:
            query = (f'SELECT r.*, s.Name AS SimulationName FROM "{table}" AS r '
                     "LEFT JOIN _Simulations AS s ON r.SimulationID = s.ID")
        else:
            query = f'SELECT * FROM "{table}"'
        return pd.read_sql_query(query, connection)
