"""The growth model against measured growth: the pcse experiment reader on the real FAO
grassland files (`data/raw/grassland-fao/`, PROVENANCE.md there), the scores, and the
`validate_growth` stage."""

from __future__ import annotations

import datetime as dt
import json
import re
import tarfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from adapters import catalog
from adapters.environment import REPO_ROOT
from adapters.pcse import load_pcse
from adapters.pcse_experiments import read_experiments, run_as_pcse
from adapters.settings.growth import build_lingra_setup
from pasture.errors import InputError
from pasture.history.experiments import (
    accumulated_biomass,
    experiment_setup,
    pooled,
    score,
)
from pasture.history.lingra import simulate_site
from stages import validate_growth
from tests.conftest import default_params, pcse_state_dir
from tests.field_project import field_project, run_stage, set_params  # noqa: F401

ARCHIVE = REPO_ROOT / "data/raw/grassland-fao/fao-lowland-grassland-59-by-site.tar.xz"
FIRST = ("LINGRA_FAO_experiment_000_UK2_1982.yaml",     # irrigated
         "LINGRA_FAO_experiment_001_UK2_1982.yaml")     # rainfed, the same site-year
ANOTHER_SITE = "LINGRA_FAO_experiment_003_IE2_1982.yaml"
ANOTHER_YEAR = "LINGRA_FAO_experiment_074_UK2_1983.yaml"     # irrigated


@pytest.fixture(scope="module")
def two_files(tmp_path_factory) -> Path:
    """The archive's first two experiment files and their site's weather table, extracted."""
    folder = tmp_path_factory.mktemp("fao")
    with tarfile.open(ARCHIVE) as archive:
        members = [m for m in archive.getmembers()
                   if Path(m.name).name in FIRST or m.name == "weather/UK2.csv"]
        archive.extractall(folder, members=members, filter="data")
    return folder


@pytest.fixture(scope="module")
def two_sites(tmp_path_factory) -> Path:
    """The first two experiment files, one of another site and one of another year, with their
    weather tables: the least a site-held-out calibration and a climatology run on."""
    folder = tmp_path_factory.mktemp("fao-sites")
    wanted = {*FIRST, ANOTHER_SITE, ANOTHER_YEAR, "UK2.csv", "IE2.csv"}
    with tarfile.open(ARCHIVE) as archive:
        archive.extractall(folder, members=[m for m in archive.getmembers()
                                            if Path(m.name).name in wanted], filter="data")
    return folder


def as_pcse_wrote_it(folder: Path, name: str) -> str:
    """An experiment file whole, as pcse ships it: its site's weather table written back as
    the file's `WeatherVariables` block."""
    table = (folder / "weather/UK2.csv").read_text().splitlines()
    columns = table[0].split(",")
    records = ["- DAY: " + values[0] + "\n" + "".join(
        f"  {column}: {value}\n" for column, value in zip(columns[1:], values[1:]))
        for values in (row.split(",") for row in table[1:])]
    return (folder / name).read_text() + "WeatherVariables:\n" + "".join(records)


@pytest.fixture(scope="module")
def two(two_files):
    return read_experiments(two_files, repair="swap", setting="validate_growth.repair")


def test_reader_converts_units_and_swaps_the_transposed_temperatures(two):
    assert [e.name for e in two.experiments] == [Path(name).stem for name in FIRST]
    irrigated, rainfed = two.experiments
    assert (irrigated.site, irrigated.year, irrigated.experiment_type) == (
        "UK2", 1982, "Irrigated (potential)")
    assert (irrigated.production_level, rainfed.production_level) == (
        "potential", "water_limited")
    assert irrigated.cuts[0] == (dt.date(1982, 5, 15), 320.0) and len(irrigated.cuts) == 5
    assert len(irrigated.observed) == 40 and irrigated.season_total_kg_ha == 18710.0
    assert irrigated.observed["accumulated_kg_ha"].is_monotonic_increasing
    assert irrigated.elevation_m == 50.0 and irrigated.parameters["TempBase"] == 3.0
    assert list(two.weather) == ["UK2"] and irrigated.weather == rainfed.weather == "UK2"
    weather = two.weather["UK2"]
    assert len(weather) == 7671 and (weather["maxt"] >= weather["mint"]).all()
    first = weather.iloc[0]        # the file: IRRAD 2978000 J/m2, TMAX -0.3, TMIN 2.3 (swapped)
    assert (first["radn"], first["maxt"], first["mint"]) == pytest.approx((2.978, 2.3, -0.3))
    assert weather.iloc[1]["rain"] == pytest.approx(7.1)          # RAIN 0.71 cm
    runs = two.repaired["UK2"]
    assert sum(run.days for run in runs) == int(weather["repaired"].sum()) > 7600
    assert set(two.as_given["UK2"].columns) >= {"ES0", "ET0", "ELEV"}
    assert "evap" in weather and "ET0" not in weather


def test_reader_refuses_transposed_temperatures_unless_swapped(two_files):
    with pytest.raises(InputError, match=r"weather/UK2.csv:2: maxt is below mint on 7671 of "
                       r"7671 days: the maxt and mint columns look swapped; set "
                       r"validate_growth.repair: swap"):
        read_experiments(two_files, repair="refuse", setting="validate_growth.repair")
    with pytest.raises(InputError, match="look swapped"):
        read_experiments(two_files, repair="fill", setting="validate_growth.repair")


def test_a_file_with_its_weather_reads_as_the_site_table(two, two_files, tmp_path):
    (tmp_path / FIRST[0]).write_text(as_pcse_wrote_it(two_files, FIRST[0]))
    whole = read_experiments(tmp_path, repair="swap", setting="validate_growth.repair")
    pd.testing.assert_frame_equal(whole.weather["UK2"], two.weather["UK2"])
    pd.testing.assert_frame_equal(whole.as_given["UK2"], two.as_given["UK2"])
    assert whole.experiments[0].cuts == two.experiments[0].cuts
    with pytest.raises(InputError, match=r"LINGRA_FAO_experiment_000_UK2_1982.yaml:224: maxt is "
                       r"below mint on 7671 of 7671 days"):
        read_experiments(tmp_path, repair="refuse", setting="validate_growth.repair")


@pytest.mark.parametrize(("change", "fragment"), [
    (lambda t: t.replace("WeatherVariables:", "Weather:"), "no 'WeatherVariables:' section"),
    (lambda t: t.replace("  model: LINGRA_PP", "  model: WOFOST"),
     "Model.model 'WOFOST': expected one of"),
    (lambda t: t.replace("- WeightABG: 39.0\n  day: 1982-03-05",
                         "- WeightABG: n/a\n  day: 1982-03-05"),
     "TimeSeriesObservations[0]: expected 'day' (a date) and 'WeightABG'"),
    (lambda t: t.replace("  IRRAD: 2978000.0", "  IRRAD: lots", 1),
     "weather of 1980-01-01: IRRAD: expected a number, got 'lots'"),
])
def test_bad_experiment_files_are_named_with_the_problem(two_files, tmp_path, change, fragment):
    (tmp_path / "bad.yaml").write_text(change(as_pcse_wrote_it(two_files, FIRST[0])))
    with pytest.raises(InputError, match="bad.yaml.*" + re.escape(fragment)):
        read_experiments(tmp_path, repair="swap", setting="validate_growth.repair")


def test_own_parameters_reproduce_pcse_within_50_kg_ha(two):
    """The project's LINGRA path with an experiment's own parameters, weather and cuts against
    pcse's own run of the file (weather as given, evapotranspiration included)."""
    load_pcse(pcse_state_dir())
    defaults = build_lingra_setup(default_params().growth.lingra)
    for experiment in two.experiments:
        weather = two.weather[experiment.weather]
        year = weather[weather["year"] == experiment.year].reset_index(drop=True)
        ours = accumulated_biomass(simulate_site(
            year, experiment.site, experiment.latitude, experiment.longitude,
            experiment_setup(experiment, defaults, "own_parameters")))
        anchor = run_as_pcse(experiment, two.as_given[experiment.weather],
                             two.agromanagement[experiment.name])
        difference = (ours.reindex(anchor.index) - anchor).dropna()
        assert len(difference) > 300
        assert np.sqrt(np.mean(difference ** 2)) < 50.0, experiment.name
        # LINGRA's generic parameters with the former 1700 kg/ha residual grow far less than
        # was measured; the calibrated defaults grow about as much
        generic, calibrated = (score(accumulated_biomass(simulate_site(
            year, experiment.site, experiment.latitude, experiment.longitude,
            experiment_setup(experiment, defaults, variant))), experiment)
            for variant in ("generic", "defaults"))
        assert generic["bias_t_ha"] < score(anchor, experiment)["bias_t_ha"] - 1.0
        assert abs(calibrated["bias_t_ha"]) < abs(generic["bias_t_ha"]) - 1.0


def test_scores_known_values(two):
    experiment = replace(two.experiments[0], season_total_kg_ha=None)
    days = pd.DatetimeIndex(experiment.observed["date"])
    observed = pd.Series(experiment.observed["accumulated_kg_ha"].to_numpy(), index=days)
    result = score(observed + 1000.0, experiment)
    assert result["rmse_t_ha"] == pytest.approx(1.0) and result["bias_t_ha"] == pytest.approx(1.0)
    assert result["growth_rate_rmse_kg_ha_day"] == pytest.approx(0.0, abs=1e-9)
    assert result["season_total_error_pct"] == pytest.approx(100 * 1000 / observed.iloc[-1])
    steeper = observed * 1.1
    every_4 = observed.iloc[::4]
    rates = np.diff(every_4.to_numpy()) * 0.1 / 28.0
    assert score(steeper, experiment)["growth_rate_rmse_kg_ha_day"] == pytest.approx(
        np.sqrt(np.mean(rates ** 2)))
    with pytest.raises(ValueError, match="no simulated day 1982-03-05"):
        score(observed.iloc[1:], experiment)
    table = pd.DataFrame({"rmse_t_ha": [1.0, 2.0, 4.0], "bias_t_ha": [-1.0, 0.5, 1.0],
                          "season_total_error_pct": [-10.0, 5.0, 20.0],
                          "growth_rate_rmse_kg_ha_day": [10.0, 20.0, 30.0]})
    summary = pooled(table)
    assert (summary["rmse_t_ha_median"], summary["season_total_error_pct_median"],
            summary["experiments"]) == (2.0, 10.0, 3)


def test_held_out_calibration_never_sees_the_site_it_scores():
    from pasture.history.calibration import best_candidate, candidate_grid, held_out

    grid = candidate_grid({"residual_kg_ha": [300.0, 600.0], "LUEmax": [2.8, 3.2, 3.6]})
    assert grid[:2] == [{"residual_kg_ha": 300.0, "LUEmax": 2.8},
                        {"residual_kg_ha": 300.0, "LUEmax": 3.2}] and len(grid) == 6
    # site A is fitted best by candidate 0, B and C by candidate 1
    scores = pd.DataFrame([
        {"experiment": f"{site}{n}", "site": site, "candidate": candidate, "rmse_t_ha": value}
        for site, values in {"A": (1.0, 3.0), "B": (2.0, 1.0), "C": (2.5, 1.0)}.items()
        for n in range(2) for candidate, value in enumerate(values)])
    assert best_candidate(scores) == 1
    chosen = held_out(scores).groupby("site")["candidate"].first().to_dict()
    # A is scored by what B and C prefer; B by what A and C prefer (a tie: 1.75 each, the
    # lower candidate); C by what A and B prefer (0 at 1.5 against 1 at 2.0)
    assert chosen == {"A": 1, "B": 0, "C": 0}
    with pytest.raises(ValueError, match="needs two sites or more"):
        held_out(scores[scores["site"] == "A"])


def test_forecasts_of_real_sequences_add_member_and_climate_growth(two):
    from pasture.history.experiments import forecast_skill, member_years, real_sequence_forecasts

    assert member_years(list(range(1980, 2001)), 1982, 4) == [1980, 1981, 1983, 1984]
    assert member_years([1980, 1981, 1983], 1981, 1) == [1980]          # a tie: the earlier
    experiment, other = two.experiments
    days = pd.DatetimeIndex(experiment.observed["date"])
    observed = experiment.observed.set_index("date")["accumulated_kg_ha"]
    # a member growing 10 kg/ha a day, the whole year
    year = pd.date_range("1990-01-01", "1990-12-31")
    member = pd.Series(10.0 * np.arange(len(year)), index=year)
    rows = real_sequence_forecasts(experiment, {1990: member}, [other], (7, 14))
    first = rows[rows["lead_days"] == 14].iloc[0]
    assert first["origin"] == days[0]
    assert first["crop_ensemble"] == pytest.approx(observed.iloc[0] + 140.0)
    other_curve = other.observed.set_index("date")["accumulated_kg_ha"]
    rise = np.interp(days[2].day_of_year, pd.DatetimeIndex(other_curve.index).day_of_year,
                     other_curve.to_numpy()) - np.interp(
        days[0].day_of_year, pd.DatetimeIndex(other_curve.index).day_of_year, other_curve.to_numpy())
    assert first["climatology"] == pytest.approx(observed.iloc[0] + rise)
    assert first["observed_kg_ha"] == observed.loc[days[2]]
    skill = forecast_skill(rows.assign(experiment=experiment.name))
    assert set(skill) == {"7", "14"} and skill["7"]["paired_by_experiment"]["experiments"] == 1
    perfect = rows.assign(crop_ensemble=rows["observed_kg_ha"], experiment="x")
    assert forecast_skill(perfect)["14"]["skill"] == 1.0
    # a reference simulation of the experiment's own year is scored beside them: the
    # measurements themselves forecast without error
    known = real_sequence_forecasts(experiment, {1990: member}, [other], (7,),
                                    {"measured": observed})
    assert forecast_skill(known.assign(experiment="x"))["7"]["measured_rmse_kg_ha"] == 0.0


def test_the_stage_scores_every_variant_beside_the_anchor(field_project, capsys, two_sites):
    set_params(field_project, validate_growth={
        "experiments": str(two_sites), "limit": None,
        "calibration": {"residual_kg_ha": [320.0, 650.0], "crop": {"LUEmax": [3.6]}},
        "forecast": {"members": 2, "leads_days": [7, 14]}})
    code, err = run_stage(validate_growth, capsys)
    assert code == 0, err
    metrics = json.loads((field_project / catalog.VALIDATION_METRICS).read_text())
    assert set(metrics["pooled"]) == {"anchor", "own_parameters", "generic", "defaults",
                                      "held_out"}
    assert metrics["pooled"]["anchor"]["all"]["experiments"] == 4
    assert metrics["pooled"]["held_out"]["all"]["experiments"] == 4
    assert metrics["own_parameters_minus_anchor_rmse_t_ha_max"] < 0.05
    calibration = metrics["calibration"]
    assert calibration["candidates"] == 2 and set(calibration["held_out_choices"]) == {"UK2",
                                                                                      "IE2"}
    assert calibration["all_sites_choice"]["residual_kg_ha"] in (320.0, 650.0)
    # climatology is the site's other years of the same treatment: only UK2's two irrigated
    # years have one
    forecast = metrics["forecast"]
    assert set(forecast["per_site"]) == {"UK2"}
    assert forecast["pooled"]["7"]["paired_by_experiment"]["experiments"] == 2
    series = pd.read_csv(field_project / catalog.VALIDATION_SERIES)
    assert series["experiment"].nunique() == 4
    assert {"observed_t_ha", "defaults_t_ha", "anchor_t_ha"} <= set(series.columns)
    set_params(field_project, validate_growth={"limit": 2})
    code, err = run_stage(validate_growth, capsys)
    assert code == 2 and "are of one site, UK2: the calibration holds each site out" in err
    set_params(field_project, validate_growth={"limit": None, "repair": "refuse"})
    code, err = run_stage(validate_growth, capsys)
    assert code == 2 and "look swapped; set validate_growth.repair: swap" in err
    assert err.count("\n") == 1


def test_defaults_are_checked_against_the_candidate_and_climatology_skips_the_same_year(two):
    from pasture.history.experiments import climatology_record, follows_candidate

    defaults = build_lingra_setup(default_params().growth.lingra)
    chosen = {"residual_kg_ha": 650.0, "TempBase": 3.0, "LUEmax": 3.6}
    assert follows_candidate(defaults, chosen)
    assert not follows_candidate(defaults, chosen | {"residual_kg_ha": 500.0})
    assert not follows_candidate(defaults, chosen | {"TempBase": 4.0})
    irrigated, rainfed = two.experiments            # one site-year, two treatments
    assert climatology_record(irrigated, [irrigated, rainfed]) == []
    later = replace(irrigated, name="later", year=1983)
    assert climatology_record(irrigated, [irrigated, rainfed, later]) == [later]
