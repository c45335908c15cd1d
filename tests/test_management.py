"""A farm's management table: reading it (every bad cell named), residual heights through the
height relation, and LINGRA cutting, grazing and fertilising on the table's days."""

from __future__ import annotations

import datetime as dt
from dataclasses import replace
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from adapters.catalog import MANAGEMENT_DIR
from adapters.management import read_management
from adapters.params import GrowthParams
from adapters.pcse import load_pcse
from adapters.settings.height import build_height_relation
from pasture.errors import InputError
from pasture.history.height import AgPastureHeight, LinearHeight, mass_for_height
from pasture.history.lingra import simulate_site
from pasture.history.management import ManagementTable, beside_harvests
from tests.conftest import default_params, pcse_state_dir
from tests.test_growth import lingra_setup

EXAMPLE = MANAGEMENT_DIR / "example-farm.csv"
HEADER = "date,event,residual_kg_ha,residual_height_mm,nitrogen_kg_ha,production_level\n"


def relation():
    return build_height_relation(default_params().height)


def write(tmp_path: Path, rows: str, header: str = HEADER) -> Path:
    path = tmp_path / "farm.csv"
    path.write_text(header + rows)
    return path


@pytest.mark.parametrize("height", [AgPastureHeight(25.0, 600.0, 10000.0, 2.8),
                                    LinearHeight(20.0, 500.0)])
def test_mass_for_height_inverts_the_relation(height):
    for millimetres in (30.0, 60.0, 120.0, 400.0):
        mass = mass_for_height(height, millimetres)
        assert height(np.array([mass]))[0] == pytest.approx(millimetres, abs=1e-6)
    with pytest.raises(ValueError, match="a height of 900 mm is outside what the height relation "
                       r"gives \(25 to 600 mm\)"):
        mass_for_height(AgPastureHeight(25.0, 600.0, 10000.0, 2.8), 900.0)


def test_example_table_reads_with_heights_as_masses():
    farm = read_management(EXAMPLE, partial(mass_for_height, relation()))
    assert farm.years() == {2019, 2020}
    assert [event for _, event, _ in farm.defoliations].count("graze") == 5
    assert farm.nitrogen == ((dt.date(2019, 4, 20), 40.0), (dt.date(2019, 6, 6), 30.0))
    assert farm.production_levels == {2019: "nitrogen_limited"}
    grazing = dict(((day, residual) for day, _, residual in farm.defoliations))
    # 60 mm on the AgPasture curve is about 1,190 kg/ha; the mowings keep their kg/ha
    assert relation()(np.array([grazing[dt.date(2019, 6, 5)]]))[0] == pytest.approx(60.0)
    assert 1100 < grazing[dt.date(2019, 6, 5)] < 1300
    assert grazing[dt.date(2019, 5, 8)] == 1200.0


@pytest.mark.parametrize("rows, header, message", [
    ("2019-05-01,mow,1200,,,\n", "date,event,residual_kg_ha,residual_height_mm,nitrogen_kg_ha,"
     "production_level,cows\n", r"farm.csv:1: columns \['cows'\] not known: expected "
     r"\['date', 'event'\]"),
    ("2019-05-01,1200\n", "date,residual_kg_ha\n", r"farm.csv:1: columns \['event'\] missing"),
    ("", HEADER, "farm.csv: no events"),
    ("2019-05-01,mow,1200,,,\n2019-13-01,mow,1200,,,\n", HEADER,
     r"farm.csv:3: date '2019-13-01': expected YYYY-MM-DD"),
    ("2019-05-01,cut,1200,,,\n", HEADER, r"farm.csv:2: event 'cut': expected one of \['mow', "
     r"'graze', 'fertilise'\]"),
    ("2019-05-01,graze,1200,70,,\n", HEADER, r"farm.csv:2: graze gives \['residual_kg_ha', "
     r"'residual_height_mm'\]: expected one of residual_kg_ha or residual_height_mm"),
    ("2019-05-01,mow,,,,\n", HEADER, "farm.csv:2: mow gives no residual"),
    ("2019-05-01,mow,-5,,,\n", HEADER, r"farm.csv:2: residual_kg_ha '-5': expected a positive"),
    ("2019-05-01,mow,lots,,,\n", HEADER, r"farm.csv:2: residual_kg_ha 'lots': expected a number"),
    ("2019-05-01,graze,,900,,\n", HEADER, r"farm.csv:2: residual_height_mm: a height of 900 mm "
     "is outside"),
    ("2019-05-01,fertilise,,,,\n", HEADER, "farm.csv:2: nitrogen_kg_ha is empty"),
    ("2019-05-01,fertilise,1200,,40,\n", HEADER, r"farm.csv:2: a fertilise gives no "
     r"residual_kg_ha \(it has '1200'\)"),
    ("2019-05-01,mow,1200,,40,\n", HEADER, "farm.csv:2: a mow gives no nitrogen_kg_ha"),
    ("2019-05-01,mow,1200,,,potential\n2019-06-01,mow,1200,,,water_limited\n", HEADER,
     r"farm.csv:3: production_level 'water_limited' in 2019, where an earlier row gives "
     "'potential': one level a year"),
    ("2019-05-01,mow,1200,,,irrigated\n", HEADER, "farm.csv:2: production_level 'irrigated'"),
    ("2019-05-01,mow,1200,,,\n2019-05-01,mow,1300,,,\n", HEADER,
     "farm.csv:3: mow on 2019-05-01 is given twice"),
])
def test_bad_tables_name_the_line_and_what_was_expected(tmp_path, rows, header, message):
    with pytest.raises(InputError, match=message):
        read_management(write(tmp_path, rows, header), partial(mass_for_height, relation()))


def test_a_table_outside_the_tracked_folder_is_refused():
    section = default_params().growth.model_dump()
    with pytest.raises(ValueError, match="keep the management table in data/raw/management/"):
        GrowthParams.model_validate({**section, "management": "elsewhere/farm.csv"})
    assert GrowthParams.model_validate(
        {**section, "management": str(EXAMPLE)}).management == str(EXAMPLE)


def test_lingra_follows_the_table_and_the_calendar_elsewhere(iowa_weather):
    load_pcse(pcse_state_dir())
    weather = iowa_weather[iowa_weather["year"].isin([2008, 2009])].reset_index(drop=True)
    farm = ManagementTable(
        defoliations=((dt.date(2009, 5, 20), "mow", 600.0), (dt.date(2009, 6, 20), "graze", 1100.0),
                      (dt.date(2009, 8, 30), "graze", 700.0)),
        nitrogen=((dt.date(2009, 4, 1), 60.0),), production_levels={2009: "nitrogen_limited"})
    setup = lingra_setup()
    yields = simulate_site(weather, "iowa", 42.0, -93.0, replace(setup, farm=farm))
    cuts = yields[yields["harvested_kg_ha"] > 0].set_index("date")["green_dm_kg_ha"]
    in_2009 = cuts[cuts.index.year == 2009]
    # the table's days (the harvest shows the day after), each to its own residual
    assert in_2009.index.strftime("%m-%d").tolist() == ["05-21", "06-21", "08-31"]
    np.testing.assert_allclose(in_2009.to_numpy(), [600.0, 1100.0, 700.0], atol=1e-6)
    # 2008 is not in the table: the calendar's five cuts to its residual
    in_2008 = cuts[cuts.index.year == 2008]
    assert len(in_2008) == 5 and np.allclose(in_2008.to_numpy(), 1200.0)
    # the year's level is the table's: 2009 runs the nitrogen-limited model, which reads the
    # table's fertiliser, so its growth differs from the same cuts water-limited
    water_limited = simulate_site(weather, "iowa", 42.0, -93.0, replace(
        setup, farm=replace(farm, production_levels={})))
    same_2008 = yields["year"] == 2008
    np.testing.assert_allclose(yields.loc[same_2008, "green_dm_kg_ha"],
                               water_limited.loc[same_2008, "green_dm_kg_ha"])
    assert not np.allclose(yields.loc[~same_2008, "green_dm_kg_ha"],
                           water_limited.loc[~same_2008, "green_dm_kg_ha"])


def test_a_report_s_harvests_are_set_beside_the_table():
    days = pd.date_range("2019-01-01", "2020-12-31")
    harvested = np.zeros(len(days))
    for day in ("2019-05-09", "2019-07-01", "2020-05-20"):      # 05-09: a day after the mowing
        harvested[days.get_loc(pd.Timestamp(day))] = 900.0
    yields = pd.DataFrame({"date": days, "year": days.year, "harvested_kg_ha": harvested})
    farm = read_management(EXAMPLE, partial(mass_for_height, relation()))
    beside = beside_harvests(yields, farm)
    assert beside["years"] == [2019, 2020]
    assert beside["events_with_a_harvest"] == 2                 # 2019-05-08 and 2020-05-20
    assert beside["events_without"][:2] == ["2019-06-05", "2019-07-10"]
    assert beside["harvests_without_an_event"] == ["2019-07-01"]
    assert len(beside["events_without"]) == len(farm.defoliations) - 2
