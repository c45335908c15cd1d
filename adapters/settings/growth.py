"""The LINGRA set-up of the `growth.lingra` section."""

from __future__ import annotations

from adapters.params import LingraParams
from pasture.history.lingra import LingraSetup, Management


def _month_days(dates: list[str]) -> tuple[tuple[int, int], ...]:
    return tuple((int(text[:2]), int(text[3:])) for text in dates)


def build_lingra_setup(section: LingraParams) -> LingraSetup:
    return LingraSetup(
        production_level=section.production_level, crop=dict(section.crop),
        soil=dict(section.soil), site=dict(section.site),
        management=Management(
            mowing_dates=_month_days(section.mowing.dates),
            residual_kg_ha=section.mowing.residual_kg_ha,
            nitrogen_dates=_month_days(section.nitrogen.dates),
            nitrogen_kg_ha=section.nitrogen.amount_kg_ha,
            nitrogen_recovery=section.nitrogen.recovery),
        wind_m_s=section.wind_m_s, elevation_m=section.elevation_m,
        angstrom_a=section.angstrom_a, angstrom_b=section.angstrom_b, co2_ppm=section.co2_ppm)
