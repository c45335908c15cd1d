"""The `.met` parser: the real Iowa file, and each kind of bad input named by file and line."""

from __future__ import annotations

import pytest

from pasture.errors import InputError
from pasture.history.weather import amp_from_daily, combine_sites, parse_met, tav_from_daily

HEADER = """!site: test
[weather.met.weather]
latitude = 42.0 (DECIMAL DEGREES)
longitude = -93.0
tav = 99.0
amp = 99.0
year day radn maxt mint rain vp
() () (MJ/m2/day) (oC) (oC) (mm) (hPa)
"""


def met(rows: list[str], header: str = HEADER) -> str:
    return header + "\n".join(rows) + "\n"


def days(year: int, first: int, last: int) -> list[str]:
    return [f"{year}.0 {day}.0 10.0 20.0 5.0 1.0 8.0" for day in range(first, last + 1)]


def test_real_iowa_file(iowa_weather, iowa_met_text):
    parsed = parse_met(iowa_met_text, "iowa.met", "central-iowa")
    table = parsed.table
    assert len(table) == 11323
    assert table["date"].iloc[0].strftime("%Y-%m-%d") == "1990-01-01"
    assert table["date"].iloc[-1].strftime("%Y-%m-%d") == "2020-12-31"
    assert table["date"].diff().dt.days.iloc[1:].eq(1).all()
    annual_rain = table.groupby("year")["rain"].sum()
    assert annual_rain.mean() == pytest.approx(980, abs=5)
    assert annual_rain.idxmax() == 1993
    assert table["radn"].mean() == pytest.approx(14.3, abs=0.05)
    # tav/amp are recomputed: the header's amp (11.47) is a diurnal range, not APSIM's amp.
    assert parsed.climate.tav == pytest.approx(8.9, abs=0.2)
    assert 28 < parsed.climate.amp < 34
    assert parsed.climate.header["amp"] == "11.47"
    assert parsed.climate.latitude == pytest.approx(42.03534)


def test_tav_amp_known_values():
    import numpy as np
    import pandas as pd

    dates = pd.date_range("2001-01-01", "2002-12-31", freq="D")
    # mean temperature = 10 + 15 sin(...) by month: monthly means known exactly
    monthly = {m: 10 + (m - 6.5) * 2 for m in range(1, 13)}
    t = np.array([monthly[d.month] for d in dates])
    table = pd.DataFrame({"date": dates, "maxt": t + 4, "mint": t - 4})
    assert tav_from_daily(table) == pytest.approx(np.mean(list(monthly.values())))
    assert amp_from_daily(table) == pytest.approx(22.0)


def test_float_year_and_day_and_optional_columns():
    parsed = parse_met(met(days(2001, 1, 3)), "ok.met", "s")
    assert parsed.table["doy"].tolist() == [1, 2, 3]
    assert parsed.table["vp"].tolist() == [8.0, 8.0, 8.0]
    assert parsed.climate.latitude == 42.0


@pytest.mark.parametrize(
    ("rows", "header", "line", "fragment"),
    [
        (days(2001, 1, 2), HEADER.replace(" rain", ""), 7, "missing required columns ['rain']"),
        (days(2001, 1, 1) + ["2001.0 2.0 10.0 abc 5.0 1.0 8.0"], HEADER, 10,
         "column 'maxt': expected a finite number, got 'abc'"),
        (days(2001, 1, 1) + ["2001.0 2.0 10.0 nan 5.0 1.0 8.0"], HEADER, 10, "column 'maxt'"),
        (days(2001, 1, 2) + ["latitude = 42.0"], HEADER, 11, "repeated header block"),
        (days(2001, 1, 2) + ["year day radn maxt mint rain vp"], HEADER, 11,
         "repeated header block"),
        (days(2001, 1, 2) + days(2001, 5, 6), HEADER, 11, "2 missing days in 1 gaps"),
        (days(2001, 1, 1) + ["2001.0 2.0 10.0 5.0 20.0 1.0 8.0"], HEADER, 10,
         "mint 20.0 > maxt 5.0"),
        (days(2001, 1, 1) + ["2001.0 2.0 10.0 20.0 5.0 -1.0 8.0"], HEADER, 10,
         "column 'rain': negative value -1.0"),
        (days(2001, 1, 1) + ["2001.0 2.0 -3.0 20.0 5.0 1.0 8.0"], HEADER, 10,
         "column 'radn': negative value -3.0"),
        (days(2001, 365, 365) + ["2001.0 366.0 10.0 20.0 5.0 1.0 8.0"], HEADER, 10,
         "366 is not a day of year 2001"),
        (days(2001, 1, 2) + days(2001, 2, 2), HEADER, 11, "repeats or goes back in time"),
        (days(2001, 1, 1) + ["2001.0 2.0 10.0 20.0 5.0 1.0"], HEADER, 10, "expected 7 values"),
        (days(2001, 1, 1) + ["2001.5 2.0 10.0 20.0 5.0 1.0 8.0"], HEADER, 10,
         "column 'year': expected a whole number"),
    ],
)
def test_bad_input_names_file_line_and_problem(rows, header, line, fragment):
    with pytest.raises(InputError) as caught:
        parse_met(met(rows, header), "sites/bad.met", "bad")
    message = str(caught.value)
    assert message.startswith(f"sites/bad.met:{line}: "), message
    assert fragment in message


def test_missing_latitude_is_named():
    with pytest.raises(InputError, match="bad.met: header 'latitude = <number>' is missing"):
        parse_met(met(days(2001, 1, 2), HEADER.replace("latitude = 42.0 (DECIMAL DEGREES)\n", "")),
                  "bad.met", "bad")


def test_gap_filling_is_explicit_and_recorded():
    text = met(days(2001, 1, 2) + ["2001.0 5.0 16.0 26.0 8.0 4.0 8.0"])
    with pytest.raises(InputError, match="expected gaps of at most 1 days"):
        parse_met(text, "gap.met", "g", gap_fill="linear", max_gap_days=1)
    table = parse_met(text, "gap.met", "g", gap_fill="linear", max_gap_days=2).table
    assert table["doy"].tolist() == [1, 2, 3, 4, 5]
    assert table["filled"].tolist() == [False, False, True, True, False]
    assert table["radn"].tolist() == pytest.approx([10, 10, 12, 14, 16])


def test_sites_must_be_distinct():
    one = parse_met(met(days(2001, 1, 2)), "a.met", "same")
    with pytest.raises(InputError, match="site names repeat"):
        combine_sites([one, one])
