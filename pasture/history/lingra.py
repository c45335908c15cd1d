"""pcse's LINGRA grassland model driven by the project's weather table.

One campaign per calendar year (a single multi-year campaign degrades: tillers die off and
reserves grow without bound), all campaigns in one engine so the soil water (and soil N) carry
over; crop states restart each 1 January. Mowing events cut green leaf to a residual mass;
nitrogen events (`apply_n`) are honoured by the nitrogen-limited model only.

pcse writes settings, a log file and a demo database under `$HOME/.pcse` when first imported
and reconfigures the root logger; `adapters.pcse.load_pcse` imports it with both confined, and
callers do that before `simulate_site` (which then finds pcse already imported).
"""

from __future__ import annotations

import calendar
import datetime as dt
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from itertools import groupby

import numpy as np
import pandas as pd

from pasture.history.growth import YIELD_COLUMNS
from pasture.history.management import ManagementTable
from pasture.history.lingra_parameters import (
    DEFAULT_CROP,
    DEFAULT_CROP_NITROGEN,
    DEFAULT_SITE,
    DEFAULT_SITE_NITROGEN,
    DEFAULT_SOIL,
    MODEL_CLASSES,
    ProductionLevel,
)

@dataclass(frozen=True)
class Management:
    """Yearly events: mowing to `residual_kg_ha` on each (month, day); N on its dates."""

    mowing_dates: tuple[tuple[int, int], ...]
    residual_kg_ha: float
    nitrogen_dates: tuple[tuple[int, int], ...]
    nitrogen_kg_ha: float
    nitrogen_recovery: float


@dataclass(frozen=True)
class LingraSetup:
    production_level: ProductionLevel
    crop: dict[str, float | list[float]]     # overrides of DEFAULT_CROP (and _NITROGEN)
    soil: dict[str, float | list[float]]     # overrides of DEFAULT_SOIL
    site: dict[str, float | list[float]]     # overrides of DEFAULT_SITE (and _NITROGEN)
    management: Management
    wind_m_s: float                          # where the weather has no wind column
    elevation_m: float
    angstrom_a: float
    angstrom_b: float
    co2_ppm: float
    farm: ManagementTable | None = None      # dated events; the calendar for the years it lacks

    def level(self, year: int) -> ProductionLevel:
        """The year's production level: the farm table's where it gives one."""
        levels = self.farm.production_levels if self.farm is not None else {}
        return levels.get(year, self.production_level)

    def parameters(self, level: ProductionLevel | None = None) -> tuple[dict, dict, dict]:
        """Crop, soil and site dicts: defaults for the level (the setup's unless given),
        overridden by the user's values."""
        nitrogen = (level or self.production_level) == "nitrogen_limited"
        crop = {**DEFAULT_CROP, **(DEFAULT_CROP_NITROGEN if nitrogen else {}), "CO2A": self.co2_ppm}
        site = {**DEFAULT_SITE, **(DEFAULT_SITE_NITROGEN if nitrogen else {})}
        return {**crop, **self.crop}, {**DEFAULT_SOIL, **self.soil}, {**site, **self.site}


def _weather_provider(weather: pd.DataFrame, setup: LingraSetup, latitude: float,
                      longitude: float):
    from pcse.base import WeatherDataContainer, WeatherDataProvider
    from pcse.exceptions import PCSEError
    from pcse.util import reference_ET

    class TableWeather(WeatherDataProvider):
        """Daily weather from the project's table (APSIM units converted to pcse's)."""

        def __init__(self) -> None:
            super().__init__()
            self.latitude, self.longitude, self.elevation = latitude, longitude, setup.elevation_m
            self.angstA, self.angstB = setup.angstrom_a, setup.angstrom_b
            self.description = ["pasture weather table"]
            # a site without a wind column has NaN there when other sites have one
            wind = (weather["wind"] if "wind" in weather
                    else pd.Series(np.nan, index=weather.index)).fillna(setup.wind_m_s)
            columns = zip(weather["date"].dt.date, weather["radn"], weather["mint"],
                          weather["maxt"], weather["vp"], weather["rain"], wind)
            for day, radn, mint, maxt, vp, rain, wind_m_s in columns:
                values = {
                    "DAY": day, "LAT": latitude, "LON": longitude, "ELEV": setup.elevation_m,
                    "IRRAD": radn * 1e6, "TMIN": mint, "TMAX": maxt, "VAP": vp,
                    "RAIN": rain / 10.0, "WIND": float(wind_m_s),
                }
                try:
                    e0, es0, et0 = reference_ET(ANGSTA=self.angstA, ANGSTB=self.angstB,
                                                ETMODEL="PM", **values)
                    values.update(E0=e0 / 10.0, ES0=es0 / 10.0, ET0=et0 / 10.0)
                    container = WeatherDataContainer(**values)
                except (PCSEError, ValueError) as exc:
                    raise PCSEError(f"the weather of {day}: {exc}") from None
                self._store_WeatherDataContainer(container, day)

    return TableWeather()


def _year_events(year: int, setup: LingraSetup) -> tuple[list, list]:
    """(day, residual kg/ha) cuts and (day, kg N/ha) applications of one year: the farm
    table's where it covers the year, the calendar's otherwise."""
    farm = setup.farm
    if farm is not None and year in farm.years():
        return ([(day, residual) for day, _, residual in farm.defoliations if day.year == year],
                [(day, amount) for day, amount in farm.nitrogen if day.year == year])
    plan = setup.management
    nitrogen = plan.nitrogen_kg_ha > 0
    return ([(dt.date(year, m, d), plan.residual_kg_ha) for m, d in plan.mowing_dates],
            [(dt.date(year, m, d), plan.nitrogen_kg_ha) for m, d in plan.nitrogen_dates
             if nitrogen])


def _agromanagement(years: Iterable[int], setup: LingraSetup) -> list[dict]:
    campaigns = []
    for year in years:
        cuts, applications = _year_events(year, setup)
        events = [{
            "event_signal": "mowing", "name": "mowing", "comment": "kg/ha green leaf left",
            "events_table": [{day: {"biomass_remaining": residual}} for day, residual in cuts],
        }]
        if setup.level(year) == "nitrogen_limited" and applications:
            events.append({
                "event_signal": "apply_n", "name": "nitrogen", "comment": "kg N/ha",
                "events_table": [
                    {day: {"N_amount": amount,
                           "N_recovery": setup.management.nitrogen_recovery}}
                    for day, amount in applications
                ],
            })
        campaigns.append({dt.date(year, 1, 1): {
            "CropCalendar": {
                "crop_name": "grass", "variety_name": "RyeGrass",
                "crop_start_date": dt.date(year, 1, 1), "crop_start_type": "emergence",
                "crop_end_date": dt.date(year, 12, 31), "crop_end_type": "harvest",
                "max_duration": 366,
            },
            "TimedEvents": events,
            "StateEvents": None,
        }})
    return campaigns


def simulate_site(
    weather: pd.DataFrame,
    site: str,
    latitude: float,
    longitude: float,
    setup: LingraSetup,
    on_year: Callable[[int], None] | None = None,
) -> pd.DataFrame:
    """Daily yield table (`YIELD_COLUMNS`) of one site from its weather (whole calendar years)."""
    from pcse.exceptions import PCSEError

    days_per_year = weather.groupby("year")["date"].count()
    incomplete = {int(year): int(count) for year, count in days_per_year.items()
                  if count != (366 if calendar.isleap(int(year)) else 365)}
    if incomplete:
        raise ValueError(
            f"site {site!r}: LINGRA runs whole calendar years, but these years are incomplete "
            f"(days present): {incomplete}; limit the years with weather.first_year/last_year"
        )
    full_years = [int(year) for year in days_per_year.index]
    outputs = []
    try:
        # a year whose production level differs needs another engine (soil water restarts)
        for level, run_years in groupby(full_years, key=setup.level):
            years = list(run_years)
            outputs += _run_engine(weather[weather["year"].isin(years)], years, level, setup,
                                   latitude, longitude, on_year)
    except PCSEError as exc:       # pcse's own checks: a reason, not a traceback
        raise ValueError(f"site {site!r}: LINGRA refused the run: {exc}") from None
    output = pd.DataFrame(outputs)
    return _yield_table(output, site)


def _run_engine(weather: pd.DataFrame, years: list[int], level: ProductionLevel,
                setup: LingraSetup, latitude: float, longitude: float,
                on_year: Callable[[int], None] | None) -> list[dict]:
    """pcse's daily output of consecutive years run at one production level in one engine."""
    from pcse import models
    from pcse.base import ParameterProvider

    crop, soil, site_values = setup.parameters(level)
    engine = getattr(models, MODEL_CLASSES[level])(
        ParameterProvider(cropdata=crop, soildata=soil, sitedata=site_values),
        _weather_provider(weather, setup, latitude, longitude),
        _agromanagement(years, setup),
    )
    for year in years:
        end = dt.date(year, 12, 31)
        while engine.day < end and not engine.flag_terminate:
            engine.run(days=min(30, (end - engine.day).days))
        if on_year is not None:
            on_year(year)
    engine.run_till_terminate()
    return engine.get_output()


def _yield_table(output: pd.DataFrame, site: str) -> pd.DataFrame:
    dates = pd.to_datetime(output["day"])
    harvested_total = output["WeightHARV"].fillna(0.0).to_numpy()
    years = dates.dt.year.to_numpy()
    harvested = np.diff(harvested_total, prepend=0.0)
    new_year = np.r_[True, years[1:] != years[:-1]]
    harvested[new_year] = harvested_total[new_year]
    table = pd.DataFrame({
        "date": dates.astype("datetime64[s]").to_numpy(),
        "site": pd.Series([site] * len(output), dtype="string"),
        "year": years.astype("int32"),
        "doy": dates.dt.day_of_year.astype("int16").to_numpy(),
        "green_dm_kg_ha": output["WeightLVgreen"].astype(float).to_numpy(),
        "harvested_kg_ha": np.clip(harvested, 0.0, None),
        "lai": output["LAI"].astype(float).to_numpy(),
        # the potential-production model has no water balance
        "soil_water": (output["SM"].astype(float).to_numpy() if "SM" in output
                       else np.full(len(output), np.nan)),
    })
    return table[list(YIELD_COLUMNS)]
