"""Dry matter to height: known values, the year split, and the sanity of the real history."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pasture.history.height import (
    AgPastureHeight,
    LinearHeight,
    day_of_year_statistics,
    height_history,
    season_summary,
    split_years,
)
from pasture.registry import get_height_relation


def test_agpasture_known_values():
    curve = AgPastureHeight(h_min_mm=25.0, h_max_mm=600.0, mass_for_max_kg_ha=10000.0,
                            exponent=2.8)
    heights = curve(np.array([0.0, 1000, 2000, 3000, 4000, 10000, 20000]))
    np.testing.assert_allclose(heights[:5], [25, 49, 102, 174, 255], atol=1.0)
    assert heights[5] == pytest.approx(600) and heights[6] == pytest.approx(600)
    assert np.all(np.diff(curve(np.linspace(0, 10000, 500))) > 0)


def test_linear_relation_and_registry():
    line = get_height_relation("linear")(slope_kg_ha_per_mm=20.0, intercept_kg_ha=500.0)
    assert isinstance(line, LinearHeight)
    np.testing.assert_allclose(line(np.array([500.0, 2500.0, 100.0])), [0.0, 100.0, 0.0])
    with pytest.raises(LookupError,
                       match="unknown height relation 'cubic'; known: agpasture, linear"):
        get_height_relation("cubic")


def test_split_keeps_the_last_years_out():
    split = split_years(range(1990, 2000), validation_years=2, test_years=1)
    assert [y for y, s in split.items() if s == "test"] == [1999]
    assert [y for y, s in split.items() if s == "validation"] == [1997, 1998]
    assert sum(s == "train" for s in split.values()) == 7
    with pytest.raises(ValueError, match="cannot give 1 test \\+ 2 validation years"):
        split_years([2000, 2001, 2002], validation_years=2, test_years=1)


def test_day_of_year_statistics():
    dates = pd.to_datetime(["2001-01-01", "2002-01-01", "2001-01-02", "2002-01-02"])
    history = pd.DataFrame({"site": "s", "date": dates, "doy": dates.day_of_year,
                            "height_mm": [10.0, 20.0, 30.0, 50.0]})
    stats = day_of_year_statistics(history)
    assert stats["mean_mm"].tolist() == [15.0, 40.0]
    assert stats["std_mm"].tolist() == pytest.approx([np.sqrt(50), np.sqrt(200)])


def test_real_history_is_in_the_iowa_sanity_ranges(iowa_yields):
    split = split_years(iowa_yields["year"].unique(), 2, 1)
    history = height_history(iowa_yields, AgPastureHeight(25.0, 600.0, 10000.0, 2.8), split)
    summary = season_summary(history, [5, 6, 7, 8, 9], [12, 1, 2])
    # facts: growing season 80-250 mm, winter 30-100 mm (never below 20 mm)
    assert 80 <= summary["growing_season_mean_mm"] <= 250
    assert summary["growing_season_p95_mm"] <= 250
    assert summary["winter_min_mm"] >= 20
    monthly = history.groupby(history["date"].dt.month)["height_mm"].mean()
    assert monthly.loc[[6, 7, 8]].min() > 100 and monthly.loc[[1, 2]].max() < 40
    assert history["split"].value_counts().to_dict() == {"train": 28 * 365 + 7, "validation": 730,
                                                          "test": 366}


def test_sward_summary_reads_cuts_and_growth_off_the_yield_table():
    from pasture.history.height import LinearHeight
    from pasture.history.sward import net_growth, sward_summary

    days = pd.date_range("2019-05-30", periods=6)
    green = [1000.0, 1100.0, 500.0, 560.0, 620.0, 700.0]     # a cut on 1 June to 500 kg/ha
    harvested = [0.0, 0.0, 650.0, 0.0, 0.0, 0.0]
    yields = pd.DataFrame({"site": "a", "date": days, "green_dm_kg_ha": green,
                           "harvested_kg_ha": harvested})
    growth = net_growth(yields)
    assert np.isnan(growth.iloc[0])
    np.testing.assert_allclose(growth.iloc[1:], [100.0, 50.0, 60.0, 60.0, 80.0])
    summary = sward_summary(yields, LinearHeight(10.0, 0.0), growing_months=[6])
    # 500 kg/ha at 10 kg/ha per mm; June's days only: 50, 60, 60, 80
    assert summary == {"after_cut_height_mm_median": 50.0,
                       "growing_season_net_growth_kg_ha_day_median": 60.0}
