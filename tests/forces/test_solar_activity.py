"""Solar-activity sources: constant, CSV tables (keepsim and CelesTrak layouts), solar-cycle model."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.core.constants import DAY_S, JULIAN_YEAR_S
from sim.forces.solar_activity import (
    F107A_WINDOW_DAYS,
    ConstantSolarActivity,
    SolarActivitySource,
    SolarCycleActivity,
    TableSolarActivity,
    next_change_s,
    read_solar_activity_csv,
    utc_day_number,
    utc_day_start_s,
    utc_midnights_s,
)

#: Float round-off on values of order 100 sfu.
SFU_ROUNDOFF = 1e-9
#: Epoch 06:00 UTC, so that midnights are not multiples of a day from it.
EPOCH = np.datetime64("2026-01-01T06:00:00", "ns")

CELESTRAK_HEADER = ("DATE,BSRN,ND,KP1,KP2,KP3,KP4,KP5,KP6,KP7,KP8,KP_SUM,AP1,AP2,AP3,AP4,AP5,AP6,AP7,AP8,"
                    "AP_AVG,CP,C9,ISN,F10.7_OBS,F10.7_ADJ,F10.7_DATA_TYPE,F10.7_OBS_CENTER81,"
                    "F10.7_OBS_LAST81,F10.7_ADJ_CENTER81,F10.7_ADJ_LAST81")


def _celestrak_row(date: str, ap: str, f107: str, kind: str, f107a: str) -> str:
    kp = ",".join(["20"] * 8)
    aps = ",".join(["7"] * 8)
    return f"{date},2600,1,{kp},160,{aps},{ap},0.5,2,50,{f107},{f107},{kind},{f107a},{f107a},{f107a},{f107a}"


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _keepsim_table(tmp_path: Path, n_days: int = 5, start: str = "2026-01-01") -> Path:
    days = np.datetime64(start) + np.arange(n_days)
    lines = ["# test table", "date,f107_sfu,f107a_sfu,ap"]
    lines += [f"{d},{100 + 10 * i},{120 + i},{5 + i}" for i, d in enumerate(days)]
    return _write(tmp_path, "sw.csv", "\n".join(lines) + "\n")


# -- UTC day arithmetic ----------------------------------------------------------------------------
def test_day_numbers_and_midnights_with_an_epoch_off_midnight():
    # 18 h after a 06:00 epoch is the next midnight.
    assert utc_day_number(EPOCH, 18 * 3600.0 - 1.0) == utc_day_number(EPOCH, 0.0)
    assert utc_day_number(EPOCH, 18 * 3600.0) == utc_day_number(EPOCH, 0.0) + 1
    assert float(utc_day_start_s(EPOCH, utc_day_number(EPOCH, 0.0))) == -6 * 3600.0
    mids = utc_midnights_s(EPOCH, 0.0, 3 * DAY_S)
    np.testing.assert_allclose(mids, 18 * 3600.0 + DAY_S * np.arange(3))
    assert utc_midnights_s(EPOCH, 5.0, 5.0).size == 0


# -- constant --------------------------------------------------------------------------------------
def test_constant_source_shapes_and_no_changes():
    src = ConstantSolarActivity(150.0, 140.0, 12.0)
    assert isinstance(src, SolarActivitySource)
    f, fa, ap = src.at(np.zeros((2, 3)))
    assert f.shape == fa.shape == ap.shape == (2, 3)
    assert np.all(f == 150.0) and np.all(fa == 140.0) and np.all(ap == 12.0)
    assert np.shape(src.at(0.0)[0]) == ()
    assert src.change_times_s(0.0, 1e9).size == 0
    assert next_change_s(src, 0.0) == np.inf


@pytest.mark.parametrize("args, field", [((0.0, 150.0, 15.0), "f107_sfu"), ((150.0, -1.0, 15.0), "f107a_sfu"),
                                         ((150.0, 150.0, 401.0), "ap"), ((np.nan, 150.0, 15.0), "f107_sfu")])
def test_constant_source_rejects_bad_values(args, field):
    with pytest.raises(ValueError, match=field):
        ConstantSolarActivity(*args)


# -- keepsim table ---------------------------------------------------------------------------------
def test_table_returns_the_row_of_the_utc_day(tmp_path):
    src = TableSolarActivity.from_csv(_keepsim_table(tmp_path), EPOCH)
    assert isinstance(src, SolarActivitySource)
    # 2026-01-01 06:00 is row 0 until 18 h later, then row 1.
    t = np.array([0.0, 18 * 3600.0 - 1.0, 18 * 3600.0, 18 * 3600.0 + 2 * DAY_S])
    f, fa, ap = src.at(t)
    np.testing.assert_array_equal(f, [100.0, 100.0, 110.0, 130.0])
    np.testing.assert_array_equal(fa, [120.0, 120.0, 121.0, 123.0])
    np.testing.assert_array_equal(ap, [5.0, 5.0, 6.0, 8.0])
    np.testing.assert_allclose(src.change_times_s(0.0, DAY_S + 18 * 3600.0), [18 * 3600.0, DAY_S + 18 * 3600.0])
    assert next_change_s(src, 0.0) == pytest.approx(18 * 3600.0)


def test_table_date_outside_range_names_the_range(tmp_path):
    src = TableSolarActivity.from_csv(_keepsim_table(tmp_path), EPOCH)
    with pytest.raises(ValueError, match=r"2026-01-07 .*outside the table range 2026-01-01 \.\. 2026-01-05"):
        src.at([0.0, 6 * DAY_S])
    with pytest.raises(ValueError, match="2025-12-31"):
        src.at(-DAY_S)


def test_table_gap_is_an_error_on_lookup_only(tmp_path):
    p = _write(tmp_path, "gap.csv", "date,f107_sfu,f107a_sfu,ap\n2026-01-01,100,100,5\n2026-01-03,110,100,5\n")
    src = TableSolarActivity.from_csv(p, np.datetime64("2026-01-01T00:00:00"))
    assert float(src.at(2 * DAY_S)[0]) == 110.0
    with pytest.raises(ValueError, match="no row for date 2026-01-02"):
        src.at(DAY_S)


@pytest.mark.parametrize("row, match", [
    ("2026-01-02,abc,100,5", r"gap\.csv:3: column f107_sfu: expected a number, sfu > 0, got 'abc'"),
    ("2026-01-02,100,-5,5", r":3: column f107a_sfu: .* got '-5'"),
    ("2026-01-02,100,100,500", r":3: column ap: expected a number, Ap index in \[0, 400\], got '500'"),
    ("2026-01-02,100,100,", r":3: column ap: .* got ''"),
    ("2026/01/02,100,100,5", r":3: column date: expected a date YYYY-MM-DD, got '2026/01/02'"),
    ("2026-01-01,100,100,5", r":3: column date: dates must increase strictly"),
])
def test_table_bad_rows_name_file_line_and_column(tmp_path, row, match):
    p = _write(tmp_path, "gap.csv", f"date,f107_sfu,f107a_sfu,ap\n2026-01-01,100,100,5\n{row}\n")
    with pytest.raises(ValueError, match=match):
        read_solar_activity_csv(p)


def test_table_header_errors(tmp_path):
    p = _write(tmp_path, "h.csv", "date,f107_sfu,ap\n2026-01-01,100,5\n")
    with pytest.raises(ValueError, match=r"h\.csv:1: header lacks column\(s\) f107a_sfu"):
        read_solar_activity_csv(p)
    with pytest.raises(ValueError, match="cannot read"):
        read_solar_activity_csv(tmp_path / "missing.csv")
    with pytest.raises(ValueError, match="no data rows"):
        read_solar_activity_csv(_write(tmp_path, "e.csv", "date,f107_sfu,f107a_sfu,ap\n"))


# -- CelesTrak layout ------------------------------------------------------------------------------
def test_celestrak_layout_uses_observed_columns_and_skips_prm_and_blank_rows(tmp_path):
    rows = [CELESTRAK_HEADER,
            _celestrak_row("2026-01-01", "9", "130.5", "OBS", "140.2"),
            _celestrak_row("2026-01-02", "12", "131.5", "PRD", "140.4"),
            "2026-01-03,2600,3,,,,,,,,,,,,,,,,,,,,,0,132.0,132.0,PRD,140.0,140.0,140.0,140.0",
            _celestrak_row("2026-02-01", "11", "99.0", "PRM", "98.0")]
    p = _write(tmp_path, "SW-All.csv", "\n".join(rows) + "\n")
    days, (f, fa, ap) = read_solar_activity_csv(p)
    np.testing.assert_array_equal(days, np.array(["2026-01-01", "2026-01-02"], "datetime64[D]").astype(np.int64))
    np.testing.assert_array_equal(f, [130.5, 131.5])
    np.testing.assert_array_equal(fa, [140.2, 140.4])
    np.testing.assert_array_equal(ap, [9.0, 12.0])
    bad = rows[:2] + [_celestrak_row("2026-01-02", "12", "x", "OBS", "140.4")]
    p2 = _write(tmp_path, "bad.csv", "\n".join(bad) + "\n")
    with pytest.raises(ValueError, match=r"bad\.csv:3: column F10\.7_OBS"):
        read_solar_activity_csv(p2)


def test_celestrak_file_shipped_with_pymsis_if_present():
    """Cross-check with a plain csv.DictReader read of pymsis' bundled SW-All-format test file."""
    import pymsis

    path = Path(pymsis.__file__).parent / "tests" / "f107_ap_test_data.txt"
    if not path.is_file():
        pytest.skip("pymsis test data not installed")
    src = TableSolarActivity.from_csv(path, np.datetime64("2000-01-01T00:00:00"))
    with path.open() as fh:
        ref = [r for r in csv.DictReader(fh) if r["F10.7_DATA_TYPE"] != "PRM" and r["AP_AVG"] != ""]
    t = (np.array([r["DATE"] for r in ref], "datetime64[D]") - np.datetime64("2000-01-01", "D")).astype(float)
    f, fa, ap = src.at(t * DAY_S + 3600.0)
    np.testing.assert_array_equal(f, [float(r["F10.7_OBS"]) for r in ref])
    np.testing.assert_array_equal(fa, [float(r["F10.7_OBS_CENTER81"]) for r in ref])
    np.testing.assert_array_equal(ap, [float(r["AP_AVG"]) for r in ref])


# -- solar cycle -----------------------------------------------------------------------------------
def test_cycle_minimum_maximum_and_daily_steps():
    t_min = np.datetime64("2019-12-01T12:00:00", "ns")
    src = SolarCycleActivity(t_min, 70.0, 170.0, minimum_epoch=t_min)
    assert isinstance(src, SolarActivitySource)
    f, _, ap = src.at(0.0)
    assert float(f) == pytest.approx(70.0, abs=SFU_ROUNDOFF)
    assert float(ap) == 15.0  # default: constant Ap
    half_period_days = 0.5 * 11.0 * JULIAN_YEAR_S / DAY_S
    f_max = src.at(np.arange(int(half_period_days) - 2, int(half_period_days) + 3) * DAY_S)[0]
    assert f_max.max() == pytest.approx(170.0, abs=1e-3)
    # One value per UTC day: constant from 00:00 to 23:59:59 (the epoch is noon).
    day = src.at(np.array([-12 * 3600.0, 0.0, 12 * 3600.0 - 1.0]) + 30 * DAY_S)[0]
    assert np.ptp(day) == 0.0
    assert src.change_times_s(0.0, 3 * DAY_S).size == 3


def test_cycle_f107a_is_the_81_day_mean_of_its_daily_values():
    src = SolarCycleActivity(EPOCH, 65.0, 190.0, ap_min=8.0, ap_max=25.0)
    for day in (0, 400, 1300, 2900):
        t = day * DAY_S
        window = src.at(t + DAY_S * np.arange(-(F107A_WINDOW_DAYS // 2), F107A_WINDOW_DAYS // 2 + 1))[0]
        assert float(src.at(t)[1]) == pytest.approx(window.mean(), abs=SFU_ROUNDOFF)
    s = src.shape(400 * DAY_S)
    assert float(src.at(400 * DAY_S)[2]) == pytest.approx(8.0 + 17.0 * s)


@settings(max_examples=50, deadline=None)
@given(t_s=st.floats(-3e9, 3e9), fmin=st.floats(50.0, 100.0), amp=st.floats(0.0, 200.0))
def test_cycle_values_stay_between_minimum_and_maximum(t_s, fmin, amp):
    src = SolarCycleActivity(EPOCH, fmin, fmin + amp)
    f, fa, _ = src.at(t_s)
    tol = SFU_ROUNDOFF * (1.0 + fmin + amp)
    assert fmin - tol <= float(f) <= fmin + amp + tol
    assert fmin - tol <= float(fa) <= fmin + amp + tol


@pytest.mark.parametrize("kwargs, field", [({"f107_min_sfu": 0.0}, "f107_min_sfu"),
                                           ({"f107_min_sfu": 200.0, "f107_max_sfu": 100.0}, "f107_max_sfu"),
                                           ({"period_s": 10 * DAY_S}, "period_s"), ({"ap_max": -1.0}, "ap_max")])
def test_cycle_rejects_bad_parameters(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SolarCycleActivity(EPOCH, **kwargs)
