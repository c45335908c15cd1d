"""Growth backends: a real APSIM Next Generation `.db` and CSV export, and LINGRA's behaviour."""

from __future__ import annotations

import itertools
import sqlite3
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pasture.errors import InputError
from adapters.apsim import read_apsim
from adapters.params import ApsimParams
from adapters.pcse import load_pcse
from adapters.settings.growth import build_lingra_setup
from pasture.history.lingra import LingraSetup, simulate_site
from tests.conftest import default_params, pcse_state_dir


@pytest.fixture(scope="module", autouse=True)
def _pcse_imported():
    """simulate_site finds pcse imported (with its state confined), as the growth stage does."""
    load_pcse(pcse_state_dir())


def apsim_params(**changes) -> ApsimParams:
    """params.yaml's growth.apsim with `changes` (a `columns` dict overrides only its keys)."""
    values = default_params().growth.apsim.model_dump()
    columns = {**values["columns"], **changes.pop("columns", {})}
    return ApsimParams.model_validate({**values, **changes, "columns": columns})


def lingra_setup(**changes) -> LingraSetup:
    """LINGRA as params.yaml sets it up, with the former dataclass default residual (1200 kg/ha)
    unless `management` changes are given, and `changes` applied."""
    setup = build_lingra_setup(default_params().growth.lingra)
    management = replace(setup.management,
                         **({"residual_kg_ha": 1200.0} | changes.pop("management", {})))
    return replace(setup, management=management, **changes)


def write_apsim_db(path: Path, n_days: int = 10, drop_day: int | None = None,
                   checkpoints: tuple[str, ...] = ("Current",)) -> pd.DataFrame:
    """An APSIM NG output as APSIM writes it: _Simulations, _Checkpoints, _Units, Report; with
    several `checkpoints`, the report holds every checkpoint's rows (IDs 1, 2, ...), values of
    checkpoint k offset by 10000 (k - 1)."""
    dates = pd.date_range("2009-04-01", periods=n_days, freq="D")
    rows = []
    for checkpoint_id, simulation_id in itertools.product(range(1, len(checkpoints) + 1), (1, 2)):
        for index, day in enumerate(dates):
            if index == drop_day:
                continue
            rows.append({
                "CheckpointID": checkpoint_id, "SimulationID": simulation_id, "Zone": "Field",
                "Clock.Today": day.strftime("%Y-%m-%d 00:00:00"),
                "AGPTallFescue.AboveGroundLiveWt": (1000.0 + 50 * index + simulation_id
                                                    + 10000 * (checkpoint_id - 1)),
                "AGPTallFescue.HarvestedWt": 0.0 if index != 5 else 400.0,
                "AGPTallFescue.LAITotal": 1.0 + 0.1 * index,
                "SoilWaterMM": 250.0 - 2.0 * index,
            })
    report = pd.DataFrame(rows)
    with sqlite3.connect(path) as connection:
        connection.execute("CREATE TABLE _Simulations (ID INTEGER PRIMARY KEY, Name TEXT, "
                           "FolderName TEXT)")
        connection.executemany("INSERT INTO _Simulations VALUES (?, ?, ?)",
                               [(1, "AmesFescue", "Sims"), (2, "NashuaFescue", "Sims")])
        connection.execute("CREATE TABLE _Checkpoints (ID INTEGER, Name TEXT, Version TEXT, "
                           "Date TEXT)")
        connection.executemany("INSERT INTO _Checkpoints VALUES (?, ?, '', '')",
                               list(enumerate(checkpoints, start=1)))
        connection.execute("CREATE TABLE _Units (TableName TEXT, ColumnHeading TEXT, "
                           "Units TEXT)")
        report.to_sql("Report", connection, index=False)
    return report


def test_apsim_db_round_trip(tmp_path):
    path = tmp_path / "sim.db"
    report = write_apsim_db(path)
    output = read_apsim(apsim_params(path=str(path), columns={"soil_water": "SoilWaterMM"}))
    yields = output.yields
    assert (output.checkpoint, output.absent_columns) == ("Current", [])
    assert sorted(yields["site"].unique()) == ["AmesFescue", "NashuaFescue"]
    ames = yields[yields["site"] == "AmesFescue"].reset_index(drop=True)
    expected = report[report["SimulationID"] == 1].reset_index(drop=True)
    np.testing.assert_allclose(ames["green_dm_kg_ha"], expected["AGPTallFescue.AboveGroundLiveWt"])
    np.testing.assert_allclose(ames["harvested_kg_ha"], expected["AGPTallFescue.HarvestedWt"])
    np.testing.assert_allclose(ames["lai"], expected["AGPTallFescue.LAITotal"])
    np.testing.assert_allclose(ames["soil_water"], expected["SoilWaterMM"])
    assert ames["date"].iloc[0] == pd.Timestamp("2009-04-01") and ames["doy"].iloc[0] == 91
    assert list(yields.columns) == ["date", "site", "year", "doy", "green_dm_kg_ha",
                                    "harvested_kg_ha", "lai", "soil_water"]


def test_apsim_csv_export_with_custom_columns(tmp_path):
    frame = pd.DataFrame({"Date": ["2010-01-01", "2010-01-02"], "Live": [900.0, 950.0]})
    path = tmp_path / "export.csv"
    frame.to_csv(path, index=False)
    config = apsim_params(path=str(path), columns={"date": "Date", "green_dm_kg_ha": "Live",
                                                   "harvested_kg_ha": None, "lai": None,
                                                   "site": None})
    yields = read_apsim(config).yields
    assert yields["green_dm_kg_ha"].tolist() == [900.0, 950.0]
    assert yields["harvested_kg_ha"].tolist() == [0.0, 0.0] and yields["lai"].isna().all()
    assert yields["soil_water"].isna().all()        # params.yaml maps none
    assert yields["site"].tolist() == ["apsim", "apsim"]


def test_apsim_errors_name_file_and_problem(tmp_path):
    path = tmp_path / "sim.db"
    write_apsim_db(path)
    with pytest.raises(InputError, match=r"sim.db: no table 'Daily' \(growth.apsim.table\); "
                                         "report tables: Report"):
        read_apsim(apsim_params(path=str(path), table="Daily"))
    config = apsim_params(path=str(path), columns={"green_dm_kg_ha": "AGPRyegrass.LiveWt"})
    with pytest.raises(InputError, match="column 'AGPRyegrass.LiveWt' .* not found; the report "
                                         "has .*AGPTallFescue.AboveGroundLiveWt"):
        read_apsim(config)
    with pytest.raises(InputError, match="APSIM output not found"):
        read_apsim(apsim_params(path=str(tmp_path / "missing.db")))
    gappy = tmp_path / "gappy.db"
    write_apsim_db(gappy, drop_day=4)
    with pytest.raises(InputError, match="site 'AmesFescue': days missing after 2009-04-04"):
        read_apsim(apsim_params(path=str(gappy)))


def test_apsim_checkpoint_is_chosen_and_others_left_out(tmp_path):
    path = tmp_path / "sim.db"
    write_apsim_db(path, checkpoints=("Current", "Baseline"))
    current = read_apsim(apsim_params(path=str(path))).yields
    baseline = read_apsim(apsim_params(path=str(path), checkpoint="Baseline")).yields
    assert len(current) == len(baseline) == 20
    assert current["green_dm_kg_ha"].max() < 2000 < baseline["green_dm_kg_ha"].min()
    with pytest.raises(InputError, match="checkpoint 'Old' .* its checkpoints: Current, Baseline"):
        read_apsim(apsim_params(path=str(path), checkpoint="Old"))
    with sqlite3.connect(path) as connection:
        connection.execute("DELETE FROM _Checkpoints WHERE Name = 'Baseline'")
    with pytest.raises(InputError, match="name checkpoints 2 that _Checkpoints does not list"):
        read_apsim(apsim_params(path=str(path)))


def test_apsim_optional_columns_may_be_absent(tmp_path):
    path = tmp_path / "sim.db"
    write_apsim_db(path)
    config = apsim_params(path=str(path), columns={"lai": "AGPTallFescue.LAIGreen"})
    output = read_apsim(config)
    assert output.absent_columns == ["AGPTallFescue.LAIGreen (lai)"]
    assert output.yields["lai"].isna().all()


def test_apsim_csv_with_several_checkpoints(tmp_path):
    path = tmp_path / "export.csv"
    frame = pd.DataFrame({"CheckpointID": [1, 1, 2, 2],
                          "Clock.Today": ["2010-01-01", "2010-01-02"] * 2,
                          "AGPTallFescue.AboveGroundLiveWt": [900.0, 950.0, 1.0, 2.0]})
    frame.to_csv(path, index=False)
    with pytest.raises(InputError, match=r"several checkpoints \(CheckpointID 1, 2\)"):
        read_apsim(apsim_params(path=str(path)))
    frame.assign(CheckpointName=["Current"] * 2 + ["Old"] * 2).to_csv(path, index=False)
    yields = read_apsim(apsim_params(path=str(path))).yields
    assert yields["green_dm_kg_ha"].tolist() == [900.0, 950.0]


@pytest.mark.parametrize(("name", "content", "fragment"), [
    ("broken.db", b"SQLite format 3\x00" + bytes(range(256)) * 8,
     "not a readable APSIM DataStore (sqlite: "),
    ("text.db", b"year,day\n1,2\n", "not a readable APSIM DataStore (sqlite: file is not a "
     "database)"),
    ("binary.csv", bytes(range(256)) * 4, "not a readable CSV export"),
])
def test_apsim_unreadable_files_are_one_line_errors(tmp_path, name, content, fragment):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(InputError) as caught:
        read_apsim(apsim_params(path=str(path)))
    assert fragment in str(caught.value) and "\n" not in str(caught.value)


def test_real_apsim_harvest_report_is_refused_as_not_daily():
    """tests/data/apsim/apsimngpy-maize-harvest.db: a real APSIM NG DataStore (see
    tests/data/PROVENANCE.md), whose Report has one row per maize harvest."""
    config = apsim_params(path="tests/data/apsim/apsimngpy-maize-harvest.db",
                          columns={"green_dm_kg_ha": "Maize.AboveGround.Wt"})
    with pytest.raises(InputError, match=r"site 'ExperimentFactorFromFile1': 10 rows from "
                                         r"1991-05-28 to 2000-04-05, a median 3\d\d days apart: "
                                         "this looks like a per-harvest"):
        read_apsim(config)
    with pytest.raises(InputError, match="column 'AGPTallFescue.AboveGroundLiveWt' .* not found"):
        read_apsim(apsim_params(path="tests/data/apsim/apsimngpy-maize-harvest.db"))


def test_lingra_mowing_leaves_the_residual_and_is_deterministic(iowa_weather):
    weather = iowa_weather[iowa_weather["year"].isin([2008, 2009])].reset_index(drop=True)
    setup = lingra_setup(management={"residual_kg_ha": 1500.0})
    first = simulate_site(weather, "iowa", 42.0, -93.0, setup)
    second = simulate_site(weather, "iowa", 42.0, -93.0, setup)
    pd.testing.assert_frame_equal(first, second)
    assert len(first) == 731 and first["date"].is_monotonic_increasing
    cut_days = first[first["harvested_kg_ha"] > 0]
    # harvests show the day after each mowing date, leaving exactly the residual green leaf
    assert cut_days["date"].dt.strftime("%m-%d").isin(
        ["05-16", "06-16", "07-16", "08-16", "10-01"]).all()
    assert len(cut_days) >= 6
    np.testing.assert_allclose(cut_days["green_dm_kg_ha"], 1500.0, atol=1e-6)
    annual = first.groupby("year")["harvested_kg_ha"].sum()
    assert ((annual > 3000) & (annual < 12000)).all()


def test_lingra_production_levels_rank_as_expected(iowa_weather):
    weather = iowa_weather[iowa_weather["year"] == 2012].reset_index(drop=True)  # a drought year
    results = {
        level: simulate_site(weather, "iowa", 42.0, -93.0,
                             lingra_setup(production_level=level))
        for level in ("potential", "water_limited", "nitrogen_limited")
    }
    harvest = {level: table["harvested_kg_ha"].sum() for level, table in results.items()}
    assert harvest["potential"] > harvest["water_limited"] >= harvest["nitrogen_limited"]
    # the water balance's volumetric root-zone water, between wilting point and saturation
    # (DEFAULT_SOIL: SMW 0.15, SM0 0.45), drawn down in the 2012 drought's summer; the
    # potential model has no water balance
    water = results["water_limited"].set_index("date")["soil_water"]
    assert water.between(0.15 - 1e-9, 0.45).all()
    assert water["2012-08"].mean() < water["2012-04"].mean() - 0.05
    assert results["potential"]["soil_water"].isna().all()


def test_params_overrides_reach_the_model(iowa_weather):
    from adapters.params import LingraParams

    weather = iowa_weather[iowa_weather["year"] == 2009].reset_index(drop=True)
    section = default_params().growth.lingra
    default = build_lingra_setup(section)
    weaker = build_lingra_setup(LingraParams.model_validate(
        {**section.model_dump(), "crop": {"LUEmax": 1.4},
         "mowing": {"dates": ["06-01"], "residual_kg_ha": 1000.0}}))
    assert weaker.management.mowing_dates == ((6, 1),)
    base = simulate_site(weather, "iowa", 42.0, -93.0, default)
    low = simulate_site(weather, "iowa", 42.0, -93.0, weaker)
    assert low["green_dm_kg_ha"].max() < base["green_dm_kg_ha"].max()
    assert low.loc[low["harvested_kg_ha"] > 0, "date"].dt.strftime("%m-%d").tolist() == ["06-02"]


def test_lingra_refuses_incomplete_years(iowa_weather):
    weather = iowa_weather[(iowa_weather["year"] == 2009) & (iowa_weather["doy"] > 59)]
    with pytest.raises(ValueError, match=r"incomplete \(days present\): \{2009: 306\}"):
        simulate_site(weather.reset_index(drop=True), "iowa", 42.0, -93.0, lingra_setup())


def test_pcse_refusals_become_one_line_reasons(iowa_weather):
    weather = iowa_weather[iowa_weather["year"] == 2009].reset_index(drop=True)
    weather.loc[40, "mint"] = -75.0                    # pcse's range check: TMIN in [-50, 60]
    with pytest.raises(ValueError, match=r"site 'iowa': LINGRA refused the run: the weather of "
                       r"2009-02-10: Value \(-75.0\) for meteo variable 'TMIN' outside"):
        simulate_site(weather, "iowa", 42.0, -93.0, lingra_setup())
