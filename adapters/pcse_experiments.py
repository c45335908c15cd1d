"""pcse experiment files (the YAML of pcse's `exp/` collections, such as the FAO lowland-grassland
experiments) into the project's tables, read from a folder or a `.tar.xz`/`.tar.gz` archive.

Each file holds `Metadata`, `Model`, `Agromanagement` (mowing `TimedEvents`), `ModelParameters`,
`TimeSeriesObservations` (accumulated `WeightABG`), `SummaryObservations` and
`WeatherVariables` in pcse's names and units, converted here to the weather table's:
IRRAD J/m2/day -> radn MJ/m2/day, RAIN cm/day -> rain mm/day, E0 cm/day -> evap mm/day (kept,
LINGRA computes its own evapotranspiration), VAP hPa -> vp, WIND m/s -> wind; ES0 and ET0 are
left out and listed. The weather goes through the same day-level checks as a `.met` file
(`pasture.history.weather.checked_days`), so transposed temperatures are refused or swapped as
the `repair` setting says. Files of one site usually repeat the same weather: it is parsed and
checked once per distinct block. A collection may instead keep it once per site, as
`weather/<site>.csv` beside the files (pcse's names and units, a column per variable; files
without `WeatherVariables` take their site's table): the FAO collection is kept so, as
`tools/pack_experiments.py` writes it, losslessly and in a quarter of the space.

The weather block is by far the largest part of a file (1.7 MB of 7,671 records in the FAO
files): it is read line by line (block-style records of `KEY: number`), falling back to a YAML
parser for any other layout; the rest of the file is read as YAML.
"""

from __future__ import annotations

import csv
import datetime as dt
import hashlib
import io
import re
import tarfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from pasture.errors import InputError
from pasture.history.experiments import GrowthExperiment, split_parameters
from pasture.history.weather import Repaired, Repair, checked_days

PRODUCTION_LEVELS = {"LINGRA_PP": "potential", "Lingra10_PP": "potential",
                     "LINGRA_WLP_FD": "water_limited", "Lingra10_WLP_CWB": "water_limited",
                     "LINGRA_NWLP_FD": "nitrogen_limited",
                     "Lingra10_NWLP_CWB_CNB": "nitrogen_limited"}
#: pcse weather variable -> (weather table column, factor to the table's unit, the conversion)
CONVERSIONS = {
    "IRRAD": ("radn", 1e-6, "J/m2/day -> MJ/m2/day"),
    "TMAX": ("maxt", 1.0, "degC"),
    "TMIN": ("mint", 1.0, "degC"),
    "RAIN": ("rain", 10.0, "cm/day -> mm/day"),
    "E0": ("evap", 10.0, "cm/day -> mm/day"),
    "VAP": ("vp", 1.0, "hPa"),
    "WIND": ("wind", 1.0, "m/s"),
}
SITE_CONSTANTS = ("LAT", "LON", "ELEV")
LEFT_OUT = ("ES0", "ET0")
"""Read (pcse's own run needs them) but not in the weather table: LINGRA on the table computes
its own evapotranspiration."""
WEATHER_KEY = "WeatherVariables:"
WEATHER_FOLDER = "weather"
"""Where a collection may keep one weather table per site (`weather/<site>.csv`, pcse's names
and units, a column per variable) instead of repeating it in each of the site's files."""
_RECORD = re.compile(r"^- DAY: (\d{4}-\d{2}-\d{2})\s*$")
_VALUE = re.compile(r"^  ([A-Za-z0-9_]+): (\S+)\s*$")


@dataclass(frozen=True)
class ExperimentSet:
    """Every experiment read, the checked weather of each site (keyed as the experiments name
    it) with the days its checks repaired, and what pcse's own run needs."""

    experiments: tuple[GrowthExperiment, ...]
    weather: dict[str, pd.DataFrame]
    repaired: dict[str, tuple[Repaired, ...]]
    as_given: dict[str, pd.DataFrame]          # the weather in pcse's names and units, unchecked
    agromanagement: dict[str, list]            # each experiment's block, as pcse reads it


def collection_texts(path: Path, limit: int | None = None
                     ) -> tuple[list[tuple[str, str]], dict[str, tuple[str, str]]]:
    """(source, text) of the `.yaml` experiment files in a folder or an archive, by name (the
    first `limit`; None: all), and of its site weather tables (`weather/<site>.csv`) by site."""
    if not path.exists():
        raise InputError(str(path), "experiment files not found (a folder or .tar.xz archive)")
    if path.is_dir():
        files = {str(p.relative_to(path)): p for p in path.rglob("*") if p.is_file()}
        read = {name: (str(p), lambda p=p: p.read_text(encoding="utf-8"))
                for name, p in files.items()}
        texts = _collection(read, limit)
    else:
        try:
            with tarfile.open(path) as archive:
                read = {m.name: (f"{path}:{m.name}",
                                 lambda m=m: archive.extractfile(m).read().decode("utf-8"))
                        for m in archive.getmembers() if m.isfile()}
                texts = _collection(read, limit)
        except (tarfile.TarError, OSError, EOFError) as exc:
            raise InputError(str(path), f"not a readable tar archive ({exc})") from None
        except UnicodeDecodeError as exc:
            raise InputError(str(path), f"an experiment file is not UTF-8 text ({exc})") from None
    if not texts[0]:
        raise InputError(str(path), "no .yaml experiment files in it")
    return texts


def _collection(read: dict[str, tuple[str, object]], limit: int | None
                ) -> tuple[list[tuple[str, str]], dict[str, tuple[str, str]]]:
    """The experiment files (the first `limit`) and the site weather tables, read from
    `read` (a name -> (source, reader) map)."""
    names = sorted(name for name in read if name.lower().endswith((".yaml", ".yml")))
    experiments = [(read[name][0], read[name][1]()) for name in names[:limit]]
    tables = {Path(name).stem: (read[name][0], read[name][1]()) for name in sorted(read)
              if Path(name).parent.name == WEATHER_FOLDER and name.lower().endswith(".csv")}
    return experiments, tables


def read_experiments(path: Path, *, repair: Repair, setting: str,
                     limit: int | None = None) -> ExperimentSet:
    """The experiments under `path` (the first `limit` by name), with each site's weather
    checked once (`repair` as the weather stage's; `setting` names the params key a refusal
    points to)."""
    experiments, weather, repaired, as_given, blocks = [], {}, {}, {}, {}
    seen: dict[str, str] = {}                      # weather text digest -> key
    texts, tables = collection_texts(path, limit)
    for source, text in texts:
        at = text.find("\n" + WEATHER_KEY)
        head = text if at < 0 else text[:at + 1]
        document = _load_yaml(head, source)
        experiment = _experiment(document, source)
        blocks[experiment.name] = document["Agromanagement"]
        if at >= 0:
            weather_source, weather_text = source, text[at + 1 + len(WEATHER_KEY):]
        elif experiment.site in tables:
            weather_source, weather_text = tables[experiment.site]
        else:
            raise InputError(source, f"no '{WEATHER_KEY}' section (daily weather) in the file "
                             f"and no {WEATHER_FOLDER}/{experiment.site}.csv beside it")
        digest = hashlib.sha256(weather_text.encode()).hexdigest()
        if digest not in seen:
            key = experiment.site
            suffix = 1
            while key in weather:
                suffix += 1
                key = f"{experiment.site}.{suffix}"
            records = (block_records(weather_text, head.count("\n") + 1, source)
                       if at >= 0 else _table_records(weather_text, weather_source))
            table, runs, as_given[key] = _site_weather(records, weather_source, key, repair,
                                                       setting)
            weather[key], repaired[key], seen[digest] = table, tuple(runs), key
        key = seen[digest]
        experiments.append(_with_weather(experiment, key, weather[key],
                                         float(as_given[key]["ELEV"].iloc[0]), source))
    return ExperimentSet(tuple(experiments), weather, repaired, as_given, blocks)


def _table_records(text: str, source: str) -> list[tuple[int, dict]]:
    """(line, record) of every day of a site weather table (CSV, pcse's names and units)."""
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise InputError(source, "an empty weather table")
    header = rows[0]
    records = []
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InputError(source, f"expected {len(header)} values ({','.join(header)}), got "
                             f"{len(row)}", line)
        records.append((line, dict(zip(header, row))))
    return records


def _load_yaml(text: str, source: str) -> dict:
    try:
        loaded = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise InputError(source, f"not valid YAML ({getattr(exc, 'problem', exc)})",
                         None if mark is None else mark.line + 1) from None
    if not isinstance(loaded, dict):
        raise InputError(source, "expected a mapping of sections (Metadata, Model, ...)")
    return loaded


def _section(document: dict, name: str, source: str, kind: type = dict):
    value = document.get(name)
    if not isinstance(value, kind):
        raise InputError(source, f"section '{name}': expected a {kind.__name__}, got "
                         f"{type(value).__name__}")
    return value


def _experiment(document: dict, source: str) -> GrowthExperiment:
    metadata = _section(document, "Metadata", source)
    model = _section(document, "Model", source).get("model")
    if model not in PRODUCTION_LEVELS:
        raise InputError(source, f"Model.model {model!r}: expected one of "
                         f"{sorted(PRODUCTION_LEVELS)}")
    for key in ("year", "latitude", "longitude", "experiment_type"):
        if key not in metadata:
            raise InputError(source, f"Metadata.{key} is missing")
    observations = _section(document, "TimeSeriesObservations", source, list)
    rows = []
    for index, item in enumerate(observations):
        if not (isinstance(item, dict) and isinstance(item.get("day"), dt.date)
                and _finite(item.get("WeightABG"))):
            raise InputError(source, f"TimeSeriesObservations[{index}]: expected 'day' (a date) "
                             f"and 'WeightABG' (kg/ha), got {item!r}")
        rows.append((pd.Timestamp(item["day"]), float(item["WeightABG"])))
    if not rows:
        raise InputError(source, "TimeSeriesObservations is empty")
    observed = pd.DataFrame(rows, columns=["date", "accumulated_kg_ha"]).sort_values("date")
    summary = document.get("SummaryObservations") or []
    totals = [item.get("WeightABG") for item in summary if isinstance(item, dict)]
    parameters = _section(document, "ModelParameters", source)
    name = Path(source.rsplit(":", 1)[-1]).stem
    return GrowthExperiment(
        name=name, site=_site_code(name, metadata), location=str(metadata.get("location", "")),
        year=int(metadata["year"]), latitude=float(metadata["latitude"]),
        longitude=float(metadata["longitude"]), elevation_m=float("nan"),
        experiment_type=str(metadata["experiment_type"]),
        production_level=PRODUCTION_LEVELS[model],
        cuts=_cuts(_section(document, "Agromanagement", source, list), source),
        observed=observed.reset_index(drop=True),
        season_total_kg_ha=float(totals[0]) if totals and _finite(totals[0]) else None,
        parameters={str(k): v for k, v in parameters.items()}, weather="")


def _site_code(name: str, metadata: dict) -> str:
    """The site code of the FAO files' names (`..._NNN_<site>_<year>`), else the location."""
    parts = name.split("_")
    if len(parts) >= 3 and parts[-1].isdigit():
        return parts[-2]
    return str(metadata.get("location", name))


def _cuts(agromanagement: list, source: str) -> tuple[tuple[dt.date, float], ...]:
    cuts = []
    for campaign in agromanagement:
        for start, content in (campaign or {}).items():
            for event in (content or {}).get("TimedEvents") or []:
                if event.get("event_signal") != "mowing":
                    continue
                for entry in event.get("events_table") or []:
                    for day, values in entry.items():
                        residual = (values or {}).get("biomass_remaining")
                        if not isinstance(day, dt.date) or not _finite(residual):
                            raise InputError(source, f"Agromanagement {start}: a mowing event "
                                             f"{entry!r}: expected a date and "
                                             "biomass_remaining (kg/ha)")
                        cuts.append((day, float(residual)))
    return tuple(sorted(cuts))


def _finite(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)


def block_records(block: str, first_line: int, source: str) -> list[tuple[int, dict]]:
    """(line, record) of every day in the weather block: the line reader, or YAML where the
    block has another layout."""
    records: list[tuple[int, dict]] = []
    for number, line in enumerate(block.split("\n")[1:], start=first_line + 1):
        if not line.strip():
            continue
        start = _RECORD.match(line)
        if start:
            records.append((number, {"DAY": start.group(1)}))
            continue
        value = _VALUE.match(line)
        if not (value and records):
            return _weather_yaml(block, first_line, source)
        records[-1][1][value.group(1)] = value.group(2)
    return records


def _weather_yaml(block: str, first_line: int, source: str) -> list[tuple[int, dict]]:
    loaded = _load_yaml(WEATHER_KEY + block, source).get(WEATHER_KEY[:-1])
    if not isinstance(loaded, list):
        raise InputError(source, f"'{WEATHER_KEY}' must be a list of daily records",
                         first_line)
    return [(first_line, item) for item in loaded]


def _site_weather(records: list[tuple[int, dict]], source: str, key: str, repair: Repair,
                  setting: str) -> tuple[pd.DataFrame, list[Repaired], pd.DataFrame]:
    """The checked weather table of one site, its repaired runs and the weather as given."""
    if not records:
        raise InputError(source, f"'{WEATHER_KEY}' has no daily records")
    columns: dict[str, list[float]] = {
        name: [] for name in (*CONVERSIONS, *LEFT_OUT, *SITE_CONSTANTS)}
    dates, lines = [], []
    for line, record in records:
        try:
            dates.append(pd.Timestamp(str(record["DAY"])))
        except (KeyError, ValueError):
            raise InputError(source, f"weather record: expected DAY as a date, got "
                             f"{record.get('DAY')!r}", line) from None
        for name in columns:
            if name not in record:
                raise InputError(source, f"weather of {dates[-1].date()}: {name} is missing",
                                 line)
            try:
                columns[name].append(float(record[name]))
            except (TypeError, ValueError):
                raise InputError(source, f"weather of {dates[-1].date()}: {name}: expected a "
                                 f"number, got {record[name]!r}", line) from None
        lines.append(line)
    frame = pd.DataFrame({"date": dates, "line": lines})
    for name, (column, factor, _) in CONVERSIONS.items():
        frame[column] = np.asarray(columns[name]) * factor
    table, runs = checked_days(frame, source, key, gap_fill="none", max_gap_days=0,
                               repair=repair, setting=setting)
    for name in SITE_CONSTANTS:
        values = np.asarray(columns[name])
        if np.ptp(values) > 0:
            raise InputError(source, f"weather: {name} varies between records "
                             f"({values.min()} to {values.max()}); one site per file expected")
    return table, runs, pd.DataFrame({"DAY": [day.date() for day in dates], **columns})


def _with_weather(experiment: GrowthExperiment, key: str, weather: pd.DataFrame,
                  elevation_m: float, source: str) -> GrowthExperiment:
    year = weather[weather["year"] == experiment.year]
    if len(year) < 365:
        raise InputError(source, f"the weather has {len(year)} days of {experiment.year}, the "
                         "experiment's year; a whole year is needed")
    return replace(experiment, weather=key, elevation_m=elevation_m)


def run_as_pcse(experiment: GrowthExperiment, given: pd.DataFrame,
                agromanagement: list) -> pd.Series:
    """The anchor: pcse's own LINGRA on one experiment file as pcse runs its collections (the
    file's model, parameters, agromanagement and weather as given, evapotranspiration included),
    its accumulated biomass (`WeightABG`, kg/ha) by date. Import pcse first
    (`adapters.pcse.load_pcse`). `given`: the site's weather as given (`as_given`),
    `agromanagement` the file's (`ExperimentSet.agromanagement`)."""
    from pcse import models
    from pcse.base import ParameterProvider, WeatherDataContainer, WeatherDataProvider
    from pcse.exceptions import PCSEError

    days = pd.to_datetime(given["DAY"])
    given = given[(days.dt.year == experiment.year)       # the campaign and the day it ends
                  | (days == pd.Timestamp(experiment.year + 1, 1, 1))]

    class FileWeather(WeatherDataProvider):
        def __init__(self) -> None:
            super().__init__()
            self.latitude, self.longitude = experiment.latitude, experiment.longitude
            self.elevation = experiment.elevation_m
            for record in given.to_dict("records"):
                self._store_WeatherDataContainer(WeatherDataContainer(**record), record["DAY"])

    crop, soil, site = split_parameters(experiment.parameters)
    engine_class = {"potential": models.Lingra10_PP, "water_limited": models.Lingra10_WLP_CWB,
                    "nitrogen_limited": models.Lingra10_NWLP_CWB_CNB}[
                        experiment.production_level]
    try:
        engine = engine_class(ParameterProvider(cropdata=crop, soildata=soil, sitedata=site),
                              FileWeather(), agromanagement)
        engine.run_till_terminate()
    except PCSEError as exc:
        raise InputError(experiment.name, f"pcse refused the experiment: {exc}") from None
    output = pd.DataFrame(engine.get_output())
    return pd.Series(output["WeightABG"].astype(float).to_numpy(),
                     index=pd.DatetimeIndex(pd.to_datetime(output["day"])),
                     name="accumulated_kg_ha")
