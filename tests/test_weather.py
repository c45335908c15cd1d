"""The `.met` parser: the real Iowa file, and each kind of bad input named by file and line."""

from __future__ import annotations

import numpy as np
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


def parse(text: str, source: str = "s.met", site: str = "s", *, gap_fill: str = "none",
          max_gap_days: int = 0, repair: str = "refuse", years=(None, None)):
    return parse_met(text, source, site, gap_fill=gap_fill, max_gap_days=max_gap_days,
                     repair=repair, years=years)


def test_real_iowa_file(iowa_weather, iowa_met_text):
    parsed = parse(iowa_met_text, "iowa.met", "central-iowa")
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
    parsed = parse(met(days(2001, 1, 3)), "ok.met", "s")
    assert parsed.table["doy"].tolist() == [1, 2, 3]
    assert parsed.table["vp"].tolist() == [8.0, 8.0, 8.0]
    assert parsed.climate.latitude == 42.0


@pytest.mark.parametrize(
    ("rows", "header", "line", "fragment"),
    [
        (days(2001, 1, 2), HEADER.replace(" rain", "").replace(" (mm)", ""), 7,
         "missing required columns ['rain']"),
        (days(2001, 1, 2), HEADER.replace(" (mm)", ""), 8, "6 units for 7 columns"),
        (days(2001, 1, 1) + ["2001.0 2.0 10.0 abc 5.0 1.0 8.0"], HEADER, 10,
         "column 'maxt': expected a finite number, got 'abc'"),
        (days(2001, 1, 1) + ["2001.0 2.0 10.0 nan 5.0 1.0 8.0"], HEADER, 10, "column 'maxt'"),
        (days(2001, 1, 2) + ["latitude = 42.0"], HEADER, 11, "repeated header block"),
        (days(2001, 1, 2) + ["year day radn maxt mint rain vp"], HEADER, 11,
         "repeated header block"),
        (days(2001, 1, 2) + days(2001, 5, 6), HEADER, 11, "2 missing days in 1 gaps"),
        (days(2001, 1, 1) + ["2001.0 2.0 10.0 5.0 20.0 1.0 8.0"], HEADER, 10,
         "1 day-level defects: line 10 (2001-01-02): mint 20.0 > maxt 5.0; set weather.repair"),
        (days(2001, 1, 1) + ["2001.0 2.0 10.0 20.0 5.0 -1.0 8.0"], HEADER, 10,
         "line 10 (2001-01-02): rain -1.0 is negative"),
        (days(2001, 1, 1) + ["2001.0 2.0 -99.0 20.0 5.0 1.0 8.0"], HEADER, 10,
         "line 10 (2001-01-02): radn -99.0 is negative"),
        (days(2001, 365, 365) + ["2001.0 366.0 10.0 20.0 5.0 1.0 8.0"], HEADER, 10,
         "366 is not a day of year 2001"),
        (days(2001, 1, 2) + days(2001, 2, 2), HEADER, 11, "date 2001-01-02 repeats; set"),
        (days(2001, 1, 3) + days(2001, 2, 2), HEADER, 12, "goes back in time"),
        (days(2001, 1, 2), HEADER.replace("(oC) (oC)", "(oF) (oF)"), 8,
         "column 'maxt': unit (oF) is not degC or one of its spellings"),
        (days(2001, 1, 2), HEADER.replace("(hPa)", "(kPa)"), 8,
         "column 'vp': unit (kPa) is not hPa"),
        (days(2001, 1, 1) + ["2001.0 2.0 10.0 20.0 5.0 1.0"], HEADER, 10, "expected 7 values"),
        (days(2001, 1, 1) + ["2001.5 2.0 10.0 20.0 5.0 1.0 8.0"], HEADER, 10,
         "column 'year': expected a whole number"),
    ],
)
def test_bad_input_names_file_line_and_problem(rows, header, line, fragment):
    with pytest.raises(InputError) as caught:
        parse(met(rows, header), "sites/bad.met", "bad")
    message = str(caught.value)
    assert message.startswith(f"sites/bad.met:{line}: "), message
    assert fragment in message


def test_missing_latitude_is_named():
    with pytest.raises(InputError, match="bad.met: header 'latitude = <number>' is missing"):
        parse(met(days(2001, 1, 2), HEADER.replace("latitude = 42.0 (DECIMAL DEGREES)\n", "")),
              "bad.met", "bad")


def test_gap_filling_is_explicit_and_recorded():
    text = met(days(2001, 1, 2) + ["2001.0 5.0 16.0 26.0 8.0 4.0 8.0"])
    with pytest.raises(InputError, match="expected gaps of at most 1 days"):
        parse(text, "gap.met", "g", gap_fill="linear", max_gap_days=1)
    table = parse(text, "gap.met", "g", gap_fill="linear", max_gap_days=2).table
    assert table["doy"].tolist() == [1, 2, 3, 4, 5]
    assert table["filled"].tolist() == [False, False, True, True, False]
    assert table["radn"].tolist() == pytest.approx([10, 10, 12, 14, 16])


def test_sites_must_be_distinct():
    one = parse(met(days(2001, 1, 2)), "a.met", "same")
    with pytest.raises(InputError, match="site names repeat"):
        combine_sites([one, one])


APSIM_STYLE = """[weather.met.weather]
!station number = 090173
Data drawn from a station record (free text before the column line, as APSIM allows)
latitude = -37.6486  (DECIMAL DEGREES)
tav = 13.41 (oC) ! annual average ambient temperature
site    year  day radn  maxt   mint  rain  code
 ()      ()   () (MJ/m^2) (deg C)  (°C)  (mm/day)  ()
"""


def test_apsim_layout_text_columns_and_estimated_vp():
    rows = [f"Hamilton 2020 {day} 20.0 25.0 10.0 0.0 {'4000' if day % 2 else 'x25'}"
            for day in range(1, 4)]
    parsed = parse(APSIM_STYLE + "\n".join(rows) + "\n", "h.met", "h")
    assert parsed.climate.latitude == pytest.approx(-37.6486)
    assert parsed.climate.ignored_columns == ("site", "code")
    assert parsed.climate.estimated == ("vp",)
    # FAO-56: e0(10 degC) = 0.6108 exp(17.27 * 10 / 247.3) kPa = 12.280 hPa
    assert parsed.table["vp"].tolist() == pytest.approx([12.280] * 3, abs=1e-3)
    assert parsed.table["site"].iloc[0] == "h"
    assert parsed.table["doy"].tolist() == [1, 2, 3]


def test_a_date_column_replaces_year_and_day():
    header = "latitude = 1\ndate radn maxt mint rain\n() (MJ/m2) (oC) (oC) (mm)\n"
    rows = ["31/12/1999 10 20 5 0", "1/01/2000 10 20 5 0", "2/01/2000 10 20 5 0"]
    table = parse(header + "\n".join(rows)).table
    assert [str(d.date()) for d in table["date"]] == ["1999-12-31", "2000-01-01", "2000-01-02"]
    with pytest.raises(InputError, match=r"s.met:5: column 'date': '2000-13-01' is not a date"):
        parse(header + "\n".join(rows[:1] + ["2000-13-01 10 20 5 0"]))


def test_a_date_column_with_a_year_but_no_day():
    text = "latitude = 1\nyear date radn maxt mint rain\n2000 2000-01-05 1 2 1 0\n"
    assert str(parse(text).table["date"].iloc[0].date()) == "2000-01-05"


def test_no_units_line_takes_the_line_before_the_data():
    text = "latitude = 1\nsome words here\nyear day radn maxt mint rain\n2001 1 1 2 1 0\n"
    assert parse(text).table["radn"].tolist() == [1.0]


@pytest.mark.parametrize("repair", ["fill", "swap"])
def test_repairs_are_listed_and_the_bad_day_mended(repair):
    rows = days(2001, 1, 1) + ["2001.0 2.0 10.0 5.0 20.0 1.0 8.0",
                                "2001.0 3.0 -99.0 20.0 5.0 1.0 8.0"] + days(2001, 3, 4)
    parsed = parse(met(rows), repair=repair)
    table = parsed.table
    assert table["doy"].tolist() == [1, 2, 3, 4]          # the repeated day 3 dropped
    assert table["repaired"].tolist() == [False, True, True, False]
    if repair == "swap":
        assert (table.loc[1, "mint"], table.loc[1, "maxt"]) == (5.0, 20.0)
    else:                                                  # interpolated from days 1 and 3
        assert (table.loc[1, "mint"], table.loc[1, "maxt"]) == (5.0, 20.0)
    assert table.loc[2, "radn"] == pytest.approx(10.0)
    listed = [(r.first, r.last, r.days, r.line, r.problem, r.action)
              for r in parsed.climate.repaired]
    assert listed == [
        ("2001-01-02", "2001-01-02", 1, 10, "mint > maxt",
         "swapped" if repair == "swap" else "interpolated"),
        ("2001-01-03", "2001-01-03", 1, 11, "radn < 0", "interpolated"),
        ("2001-01-03", "2001-01-03", 1, 12, "date repeats",
         "dropped (the first row of the date is kept)")]


def test_consecutive_repairs_are_listed_as_runs():
    rows = [f"2001 {d} {-1 if d in (2, 3, 4, 7) else 10} 20 5 1 8" for d in range(1, 9)]
    parsed = parse(met(rows), repair="fill")
    runs = [(r.first, r.last, r.days, r.line) for r in parsed.climate.repaired]
    assert runs == [("2001-01-02", "2001-01-04", 3, 10), ("2001-01-07", "2001-01-07", 1, 15)]
    assert parsed.table["repaired"].sum() == 4
    assert parsed.table["radn"].tolist() == pytest.approx([10.0] * 8)


def _transposed(first_year: int, years: int) -> list[str]:
    dates = [date for date in np.arange(f"{first_year}-01-01", f"{first_year + years}-01-01",
                                        dtype="datetime64[D]")]
    return [f"{str(date)[:4]} {(date - date.astype('datetime64[Y]')).astype(int) + 1} 10 "
            f"{3 + day % 5} {12 + day % 7} 1 8" for day, date in enumerate(dates)]


@pytest.mark.parametrize("repair", ["refuse", "fill"])
def test_transposed_temperature_columns_are_named_as_such(repair):
    with pytest.raises(InputError, match=r"s.met:9: maxt is below mint on 730 of 730 days: the "
                       r"maxt and mint columns look swapped; set weather.repair: swap"):
        parse(met(_transposed(2001, 2)), repair=repair)


def test_swap_repairs_a_transposed_file_as_one_run():
    parsed = parse(met(_transposed(2001, 2)), repair="swap")
    table = parsed.table
    assert (table["maxt"] > table["mint"]).all() and table["repaired"].all()
    assert table["maxt"].iloc[0] == 12.0 and table["mint"].iloc[0] == 3.0
    assert [(r.first, r.last, r.days) for r in parsed.climate.repaired] == [
        ("2001-01-01", "2002-12-31", 730)]


def test_fill_refuses_a_column_with_nothing_to_interpolate_from():
    rows = [f"2001 {d} -1 20 5 1 8" for d in range(1, 4)]
    with pytest.raises(InputError, match=r"column 'radn': every day is defective, so "
                       r"weather.repair: fill has nothing to interpolate from"):
        parse(met(rows), repair="fill")


def test_year_limits_apply_before_the_checks():
    rows = ["2000 1 10 5 20 1 8", "2000 2 abc 20 5 1 8"] + days(2001, 1, 3)
    table = parse(met(rows), years=(2001, None)).table
    assert table["year"].unique().tolist() == [2001] and len(table) == 3
    with pytest.raises(InputError, match=r"s.met: no data rows in the years 2003-2004"):
        parse(met(rows), years=(2003, 2004))
    header = "latitude = 1\ndate radn maxt mint rain\n() (MJ/m2) (oC) (oC) (mm)\n"
    dated = ["2000-12-31 10 5 20 0", "2001-01-01 10 20 5 0"]
    assert parse(header + "\n".join(dated), years=(2001, 2001)).table["doy"].tolist() == [1]


def test_fill_interpolates_both_temperatures_of_an_inverted_day():
    rows = ["2001 1 10 20 4 0 8", "2001 2 10 5 30 0 8", "2001 3 10 24 8 0 8"]
    table = parse(met(rows), repair="fill").table
    assert table.loc[1, "maxt"] == pytest.approx(22.0)
    assert table.loc[1, "mint"] == pytest.approx(6.0)
    swapped = parse(met(rows), repair="swap").table
    assert (swapped.loc[1, "mint"], swapped.loc[1, "maxt"]) == (5.0, 30.0)


def test_many_defects_are_counted():
    rows = [f"2001 {d} 10 20 5 -1 8" for d in range(1, 9)]
    with pytest.raises(InputError, match=r"8 day-level defects: .* and 3 more"):
        parse(met(rows))


def test_short_file_has_no_amp():
    assert np.isnan(parse(met(days(2001, 1, 3))).climate.amp)
