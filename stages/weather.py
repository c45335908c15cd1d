"""Stage `weather`: every `.met` file in the input folder to one validated daily table."""

from __future__ import annotations

from pathlib import Path

from adapters import catalog
from adapters.params import Params
from adapters.stage import run
from adapters.tables import staged_outputs, write_json, write_parquet
from pasture.errors import InputError
from pasture.history.weather import UNITS, combine_sites, parse_met


def main(params: Params) -> None:
    config = params.weather
    folder = Path(config.input_dir)
    files = sorted(folder.glob("*.met"))
    if not files:
        raise InputError(str(folder), "no .met files found (one file per site expected)")
    parsed = [
        parse_met(
            path.read_text(),
            source=str(path),
            site=path.stem,
            gap_fill=config.gap_fill,
            max_gap_days=config.max_gap_days,
        )
        for path in files
    ]
    table = combine_sites(parsed)
    if config.first_year is not None:
        table = table[table["year"] >= config.first_year]
    if config.last_year is not None:
        table = table[table["year"] <= config.last_year]
    if table.empty:
        raise InputError(
            "params.yaml", f"weather.first_year/last_year leave no days in {folder}"
        )
    sites = {
        item.climate.site: {
            "source": str(path),
            "latitude": item.climate.latitude,
            "longitude": item.climate.longitude,
            "tav": round(item.climate.tav, 3),
            "amp": round(item.climate.amp, 3),
            "tav_header": item.climate.header.get("tav"),
            "amp_header": item.climate.header.get("amp"),
            "filled_days": item.climate.filled_days,
        }
        for path, item in zip(files, parsed)
    }
    units = {name: unit for name, unit in UNITS.items() if name in table.columns and unit}
    units["date"] = "day"
    metadata = {"sites": sites, "gap_fill": config.gap_fill, "max_gap_days": config.max_gap_days}
    with staged_outputs() as out:
        write_parquet(table.reset_index(drop=True), out.path(catalog.WEATHER), units, metadata)
        write_json(
            {
                "sites": sorted(sites),
                "n_days": int(len(table)),
                "years": [int(table["year"].min()), int(table["year"].max())],
                "filled_days": int(table["filled"].sum()),
                "annual_rain_mm": round(
                    float(table.groupby(["site", "year"])["rain"].sum().mean()), 1
                ),
                "per_site": sites,
            },
            out.path(catalog.WEATHER_METRICS),
        )


if __name__ == "__main__":
    run(main)
