"""The mean Sun and the local time of the ascending node (:mod:`sim.kernels.sun`): the Sun's right ascension
against Meeus and the project's time scale (TT), the frame's precession, LTAN round trips, ranges and wraps."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.core.constants import PRECESSION_RA_RADPS, SUN_MEAN_MOTION_RADPS, SUN_SYNCHRONOUS_RATE_RADPS
from sim.core.time import J2000_UTC, gmst_rad
from sim.kernels.sun import (
    local_time_of_ascending_node_h,
    local_time_of_ascending_node_s,
    ltan_deviation_s,
    raan_for_ltan_rad,
    sun_right_ascension_rad,
)
from tests.tolerances import ONE_MS

DAY_S = 86400.0
S_PER_RAD = DAY_S / (2 * np.pi)  # seconds of local time per radian of hour angle
TWO_S = 2.0
EPOCH = "2026-03-01T00:00:00Z"


# ---------------------------------------------------------------------------------------- the mean Sun

def test_mean_sun_is_on_tt():
    """At J2000.0 TT (11:58:55.816 UTC) the Almanac's mean longitude is its constant, 280.460 deg: a node at
    that right ascension is at 12:00:00.000 mean solar time. (Taking the UTC epoch for TT would put it
    64.184 s of TT, 0.18 s of local time, off.)"""
    raan = np.deg2rad(280.460)
    assert float(local_time_of_ascending_node_s(raan, J2000_UTC)) == pytest.approx(43200.0, abs=ONE_MS)
    noon_utc = np.datetime64("2000-01-01T12:00:00", "ns")
    shift_s = 64.184 * SUN_MEAN_MOTION_RADPS * S_PER_RAD
    assert float(local_time_of_ascending_node_s(raan, noon_utc)) == pytest.approx(43200.0 - shift_s, abs=ONE_MS)


@pytest.mark.parametrize("epoch", ["1990-06-01T00:00:00", "2026-03-01T00:00:00", "2045-12-31T18:00:00"])
def test_mean_sun_against_meeus(epoch):
    """Meeus, *Astronomical Algorithms*, 2nd ed., eq. 25.2: the Sun's geometric mean longitude
    L0 = 280.46646 + 36000.76983 T + 0.0003032 T^2 (T Julian centuries of TT from J2000), an independent
    series; the Almanac's rounded constant differs by 0.0065 deg (1.6 s of time)."""
    ep = np.datetime64(epoch, "ns")
    tt_minus_utc_s = 69.184 if ep > np.datetime64("2017-01-01") else 57.184
    t_cy = (float((ep - J2000_UTC) / np.timedelta64(1, "ns")) / 1e9 + tt_minus_utc_s - 64.184) / (36525 * DAY_S)
    l0 = np.deg2rad(np.mod(280.46646 + 36000.76983 * t_cy + 0.0003032 * t_cy**2, 360.0))
    assert float(local_time_of_ascending_node_s(l0, ep)) == pytest.approx(43200.0, abs=TWO_S)


def test_an_inertially_fixed_node_loses_the_suns_daily_motion():
    """A node fixed in keepsim's inertial frame loses the mean Sun's motion in that frame each day: the
    Almanac's 0.9856474 deg/day of date less the precession along the equator (46.1 arcsec/yr), 236.547 s
    of hour angle; seconds and hours agree."""
    t = np.arange(0, 30) * DAY_S
    lt = local_time_of_ascending_node_s(1.0, EPOCH, t)
    step = np.diff(np.unwrap(lt * 2 * np.pi / DAY_S)) * S_PER_RAD
    np.testing.assert_allclose(step, -(np.deg2rad(0.9856474) / DAY_S - PRECESSION_RA_RADPS) * DAY_S * S_PER_RAD,
                               atol=ONE_MS)
    np.testing.assert_allclose(local_time_of_ascending_node_h(1.0, EPOCH, t) * 3600.0, lt, atol=1e-9)


def test_ltan_range_and_wrap():
    alpha = float(raan_for_ltan_rad(12.0, EPOCH))  # the mean Sun's right ascension
    raan = alpha + np.pi + np.array([-1e-17, 0.0, 1e-12, -1e-9, 1.0, -1.0])  # around local midnight
    lt = local_time_of_ascending_node_s(raan, EPOCH)
    assert np.all((lt >= 0.0) & (lt < DAY_S))
    assert float(local_time_of_ascending_node_s(alpha + np.pi / 2, EPOCH)) == pytest.approx(64800.0, abs=ONE_MS)
    # 00:00:10 against a reference of 23:59:50 is 20 s late, not 86380 s early
    late = raan_for_ltan_rad(10.0 / 3600.0, EPOCH)
    assert float(ltan_deviation_s(late, DAY_S - 10.0, EPOCH)) == pytest.approx(20.0, abs=ONE_MS)
    assert float(ltan_deviation_s(late, 30.0, EPOCH)) == pytest.approx(-20.0, abs=ONE_MS)


# ---------------------------------------------------------------------------------------------- LTAN

def test_apparent_sun_right_ascension_against_meeus_example():
    """Meeus, *Astronomical Algorithms*, 2nd ed., example 25.a: 1992 October 13.0 TD, apparent
    alpha = 198.38083 deg. The low-precision formula is good to 0.01 deg."""
    alpha = sun_right_ascension_rad(np.datetime64("1992-10-13T00:00:00"), 0.0, "apparent")
    assert abs(np.rad2deg(alpha) - 198.38083) < 0.01


def test_mean_minus_apparent_is_equation_of_time():
    """Meeus example 28.a: equation of time on 1992 October 13.0 is +13 min 42.6 s (= 3.4275 deg)."""
    ep = np.datetime64("1992-10-13T00:00:00")
    diff = np.rad2deg(sun_right_ascension_rad(ep, 0.0, "mean") - sun_right_ascension_rad(ep, 0.0, "apparent"))
    assert abs(diff - (13 + 42.6 / 60) / 4) < 0.02


@pytest.mark.parametrize("epoch", ["2000-01-01T12:00:00Z", "2010-06-21T05:17:00Z", "2026-03-01T23:59:00Z"])
def test_mean_sun_consistent_with_gmst(epoch):
    """Mean solar time at Greenwich (12 h + GMST - alpha_mean_sun) is UT: cross-check of the mean Sun
    against sim.core.time.gmst_rad, to within 30 s of time."""
    ep = np.datetime64(epoch.rstrip("Z"), "ns")
    lmt_h = np.mod(12.0 + (gmst_rad(ep) - sun_right_ascension_rad(ep)) * 12 / np.pi, 24.0)
    ut_h = (ep - ep.astype("datetime64[D]")) / np.timedelta64(1, "h")
    diff_s = (np.mod(lmt_h - ut_h + 12, 24) - 12) * 3600
    assert abs(diff_s) < 30.0


@settings(max_examples=50, deadline=None)
@given(st.floats(0, 24), st.integers(0, 20000), st.sampled_from(["mean", "apparent"]))
def test_ltan_round_trip(ltan, day, sun):
    ep = np.datetime64("2000-01-01T00:00:00", "ns") + np.timedelta64(day, "D")
    raan = raan_for_ltan_rad(ltan, ep, 1234.5, sun)
    back = local_time_of_ascending_node_h(raan, ep, 1234.5, sun)
    assert abs((back - ltan + 12) % 24 - 12) < 1e-9


def test_sun_synchronous_node_keeps_its_mean_local_time():
    ep = "2026-01-01T00:00:00Z"
    raan0 = raan_for_ltan_rad(18.0, ep)
    t = np.linspace(0, 365 * 86400.0, 50)
    mean_lt = local_time_of_ascending_node_h(raan0 + SUN_SYNCHRONOUS_RATE_RADPS * t, ep, t)
    true_lt = local_time_of_ascending_node_h(raan0 + SUN_SYNCHRONOUS_RATE_RADPS * t, ep, t, "apparent")
    assert np.max(np.abs(mean_lt - 18.0)) * 3600 < 2.0
    swing_min = (true_lt.max() - true_lt.min()) * 60  # the equation of time: -14 to +16 min
    assert 25 < swing_min < 35


def test_ltan_validation():
    with pytest.raises(ValueError, match="ltan_h"):
        raan_for_ltan_rad(25.0, "2026-01-01T00:00:00Z")
    with pytest.raises(ValueError, match="sun"):
        sun_right_ascension_rad("2026-01-01T00:00:00Z", 0.0, "true")
