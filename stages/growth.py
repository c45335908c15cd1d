"""Stage `growth`: daily pasture yield tables from LINGRA or from a real APSIM output.

Backends, by `growth.backend`:
- `lingra`: pcse's LINGRA on `data/interim/weather.parquet`, one campaign per year;
- `apsim`: an APSIM Next Generation `.db` (its Report table joined with `_Simulations`) or a
  CSV export, with the column names in `growth.apsim.columns`.
"""

from __future__ import annotations

import os
import sqlite3
import time
from pathlib import Path

import pandas as pd

from pasture.errors import InputError
from pasture.history.growth import YIELD_UNITS, yields_from_report
from pasture.history.lingra import LingraSetup, Management, simulate_site
from stages.common import Progress, run
from stages.io import parquet_metadata, staged_outputs, write_json, write_parquet
from stages.params import ApsimParams, LingraParams, Params

WEATHER = Path("data/interim/weather.parquet")
OUTPUT = Path("data/interim/yield.parquet")
METRICS = Path("metrics/growth.json")


def _month_days(dates: list[str]) -> tuple[tuple[int, int], ...]:
    return tuple((int(text[:2]), int(text[3:])) for text in dates)


def lingra_setup(config: LingraParams) -> LingraSetup:
    return LingraSetup(
        production_level=config.production_level,
        crop=dict(config.crop),
        soil=dict(config.soil),
        site=dict(config.site),
        management=Management(
            mowing_dates=_month_days(config.mowing.dates),
            residual_kg_ha=config.mowing.residual_kg_ha,
            nitrogen_dates=_month_days(config.nitrogen.dates),
            nitrogen_kg_ha=config.nitrogen.amount_kg_ha,
            nitrogen_recovery=config.nitrogen.recovery,
        ),
        wind_m_s=config.wind_m_s,
        elevation_m=config.elevation_m,
        angstrom_a=config.angstrom_a,
        angstrom_b=config.angstrom_b,
        co2_ppm=config.co2_ppm,
    )


def simulate_lingra(config: LingraParams) -> pd.DataFrame:
    weather = pd.read_parquet(WEATHER)
    sites = parquet_metadata(WEATHER)["sites"]
    setup = lingra_setup(config)
    state_dir = Path(os.environ["PASTURE_PCSE_HOME"])
    tables = []
    for site, frame in weather.groupby("site", sort=True):
        tracker = Progress(frame["year"].nunique(), f"growth {site} (years)")
        try:
            tables.append(simulate_site(
                frame.reset_index(drop=True), str(site), sites[site]["latitude"],
                sites[site]["longitude"], setup, state_dir,
                on_year=lambda _year: tracker.advance(),
            ))
        except ValueError as exc:
            raise InputError(sites[site]["source"], str(exc)) from None
    return pd.concat(tables, ignore_index=True)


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


def main(params: Params) -> None:
    config = params.growth
    started = time.perf_counter()
    if config.backend == "lingra":
        yields = simulate_lingra(config.lingra)
    else:
        yields = read_apsim(config.apsim)
    seconds = time.perf_counter() - started
    annual = yields.groupby(["site", "year"])["harvested_kg_ha"].sum()
    monthly = yields.groupby(yields["date"].dt.month)["green_dm_kg_ha"].mean()
    metrics = {
        "backend": config.backend,
        "sites": sorted(yields["site"].unique().tolist()),
        "n_days": int(len(yields)),
        "annual_harvest_kg_ha": {"mean": round(float(annual.mean()), 1),
                                 "min": round(float(annual.min()), 1),
                                 "max": round(float(annual.max()), 1)},
        "monthly_green_dm_kg_ha": [round(float(value), 1) for value in monthly],
        "seconds": round(seconds, 2),
    }
    with staged_outputs() as out:
        write_parquet(yields, out.path(OUTPUT), YIELD_UNITS, {"backend": config.backend})
        write_json(metrics, out.path(METRICS))


if __name__ == "__main__":
    run(main)
