"""Stage `weather`: every `.met` file in the input folder (any case of the extension) to one
validated daily table, with what was estimated, ignored and repaired listed per site."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from adapters import catalog
from adapters.params import Params
from adapters.stage import run
from adapters.tables import staged_outputs, write_json, write_parquet
from pasture.errors import InputError
from pasture.history.weather import UNITS, MetData, combine_sites, parse_met


def site_facts(path: Path, item: MetData) -> dict[str, object]:
    climate = item.climate
    return {
        "source": str(path), "latitude": climate.latitude, "longitude": climate.longitude,
        "tav": round(climate.tav, 3), "amp": round(climate.amp, 3),
        "tav_header": climate.header.get("tav"), "amp_header": climate.header.get("amp"),
        "filled_days": climate.filled_days, "estimated": list(climate.estimated),
        "absent": [name for name in UNITS if name not in item.table.columns],
        "ignored_columns": list(climate.ignored_columns),
        "repaired_days": int(item.table["repaired"].sum()),
        "repaired": [asdict(run) for run in climate.repaired],
    }


def main(params: Params) -> None:
    config = params.weather
    folder = Path(config.input_dir)
    files = sorted(path for path in folder.glob("*") if path.suffix.lower() == ".met")
    if not files:
        raise InputError(str(folder), "no .met files found (one file per site expected)")
    parsed = []
    for path in files:
        try:
            text = path.read_text(encoding="utf-8-sig", errors="strict")
        except UnicodeDecodeError as exc:
            raise InputError(str(path), f"not a UTF-8 text file (byte {exc.start})") from None
        parsed.append(parse_met(text, source=str(path), site=path.stem,
                                gap_fill=config.gap_fill, max_gap_days=config.max_gap_days,
                                repair=config.repair,
                                years=(config.first_year, config.last_year)))
    table = combine_sites(parsed)
    sites = {item.climate.site: site_facts(path, item) for path, item in zip(files, parsed)}
    units = {name: UNITS[name][0] for name in UNITS if name in table.columns}
    units["date"] = "day"
    metadata = {"sites": sites, "gap_fill": config.gap_fill, "max_gap_days": config.max_gap_days,
                "repair": config.repair}
    annual_rain_mm = round(float(table.groupby(["site", "year"])["rain"].sum().mean()), 1)
    with staged_outputs() as out:
        write_parquet(table.reset_index(drop=True), out.path(catalog.WEATHER), units, metadata)
        write_json(
            {
                "sites": sorted(sites),
                "n_days": int(len(table)),
                "years": [int(table["year"].min()), int(table["year"].max())],
                "filled_days": int(table["filled"].sum()),
                "repaired_days": int(table["repaired"].sum()),
                "annual_rain_mm": annual_rain_mm,
                "per_site": sites,
            },
            out.path(catalog.WEATHER_METRICS),
            digits=None,    # the files' own figures (coordinates need every digit), no noise
        )


if __name__ == "__main__":
    run(main)
