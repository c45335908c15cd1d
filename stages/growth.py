"""Stage `growth`: daily pasture yield tables from LINGRA or from a real APSIM output.

Backends, by `growth.backend`:
- `lingra`: pcse's LINGRA on the weather table, one campaign per year;
- `apsim`: an APSIM Next Generation `.db` (its Report table joined with `_Simulations`) or a
  CSV export, with the column names in `growth.apsim.columns`.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import replace
from functools import partial
from pathlib import Path

import pandas as pd

from adapters import catalog
from adapters.apsim import read_apsim
from adapters.management import read_management
from adapters.params import GrowthParams, HeightParams, LingraParams, Params
from adapters.pcse import load_pcse
from adapters.stage import Progress, run
from adapters.tables import parquet_metadata, staged_outputs, write_json, write_parquet
from adapters.settings.growth import build_lingra_setup
from adapters.settings.height import build_height_relation
from pasture.errors import InputError
from pasture.history.growth import YIELD_UNITS
from pasture.history.height import mass_for_height
from pasture.history.lingra import simulate_site
from pasture.history.management import ManagementTable, beside_harvests


def farm_management(config: GrowthParams, height: HeightParams,
                    years: set[int]) -> ManagementTable | None:
    """The farm's management table, if one is named; its years must be the run's."""
    if config.management is None:
        return None
    table = catalog.MANAGEMENT_DIR / Path(config.management).name      # the params check it
    farm = read_management(table, partial(mass_for_height, build_height_relation(height)))
    outside = sorted(farm.years() - years)
    if outside:
        raise InputError(str(table), f"years {outside} are not in the growth run "
                         f"({min(years)}-{max(years)}): their events would change nothing")
    return farm


def simulate_lingra(config: LingraParams, weather: pd.DataFrame,
                    farm: ManagementTable | None) -> pd.DataFrame:
    sites = parquet_metadata(catalog.WEATHER)["sites"]
    setup = replace(build_lingra_setup(config), farm=farm)
    load_pcse(Path(os.environ["PASTURE_PCSE_HOME"]))
    tables = []
    for site, frame in weather.groupby("site", sort=True):
        tracker = Progress(frame["year"].nunique(), f"growth {site} (years)")
        try:
            tables.append(simulate_site(
                frame.reset_index(drop=True), str(site), sites[site]["latitude"],
                _number(sites[site]["longitude"]), setup, on_year=lambda _year: tracker.advance(),
            ))
        except ValueError as exc:
            raise InputError(sites[site]["source"], str(exc)) from None
    return pd.concat(tables, ignore_index=True)


def _number(value: float | None) -> float:
    """A site fact as a float: the weather metadata writes an unknown one as null."""
    return float("nan") if value is None else float(value)


def main(params: Params) -> None:
    config = params.growth
    started = time.perf_counter()
    source: dict[str, object] = {}
    if config.backend == "lingra":
        weather = pd.read_parquet(catalog.WEATHER)
        farm = farm_management(config, params.height, set(weather["year"].tolist()))
        yields = simulate_lingra(config.lingra, weather, farm)
    else:
        output = read_apsim(config.apsim)
        yields = output.yields
        farm = farm_management(config, params.height, set(yields["year"].tolist()))
        source = {"apsim": {"checkpoint": output.checkpoint,
                            "absent_columns": output.absent_columns}
                  | ({"management_beside_harvests": beside_harvests(yields, farm)}
                     if farm is not None else {})}
    print(f"growth: {config.backend} in {time.perf_counter() - started:.1f} s", file=sys.stderr)
    annual = yields.groupby(["site", "year"])["harvested_kg_ha"].sum()
    monthly = yields.groupby(yields["date"].dt.month)["green_dm_kg_ha"].mean()
    metrics = {
        "backend": config.backend,
        "management_table": config.management,        # null: LINGRA's calendar (APSIM: its own)
        "sites": sorted(yields["site"].unique().tolist()),
        "n_days": int(len(yields)),
        "annual_harvest_kg_ha": {"mean": round(float(annual.mean()), 1),
                                 "min": round(float(annual.min()), 1),
                                 "max": round(float(annual.max()), 1)},
        "monthly_green_dm_kg_ha": [round(float(value), 1) for value in monthly],
    } | source
    with staged_outputs() as out:
        write_parquet(yields, out.path(catalog.YIELDS), YIELD_UNITS, {"backend": config.backend})
        write_json(metrics, out.path(catalog.GROWTH_METRICS))


if __name__ == "__main__":
    run(main)
