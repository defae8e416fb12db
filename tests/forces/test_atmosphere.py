"""Atmosphere models: protocol, Vallado table 8-4, NRLMSIS horizontal-mean profile vs pymsis, factory."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymsis import msis

from sim.core.constants import DAY_S
from sim.core.errors import ConfigError
from sim.forces.atmosphere.base import Atmosphere, LocalFit
from sim.forces.atmosphere.exponential import ExponentialAtmosphere
from sim.forces.atmosphere.factory import make_atmosphere, make_solar_activity
from sim.forces.atmosphere.nrlmsis import NrlmsisAtmosphere, horizontal_nodes
from sim.forces.atmosphere.vallado import (
    BAND_BASE_M,
    BAND_RHO0_KGPM3,
    BAND_SCALE_HEIGHT_M,
    ValladoAtmosphere,
    piecewise_density_kgpm3,
)
from sim.forces.solar_activity import ConstantSolarActivity, SolarCycleActivity, TableSolarActivity

KM = 1e3
#: Density agreement of an exact formula up to round-off.
ROUNDOFF = 1e-12
#: Vallado table: band-to-band jump of the nominal densities (0.14 % at 25 km, < 1e-4 elsewhere).
VALLADO_JUMP_25KM = 2e-3
VALLADO_JUMP = 1e-4
#: Any model: a 20 km fit at its span centre (Vallado across a boundary: 0.25 %).
FIT_CENTRE_TOL = 5e-3
#: NRLMSIS: fit vs the direct horizontal mean at the same instant (brief's bound).
MSIS_FIT_TOL = 0.02
EPOCH = np.datetime64("2026-03-01T00:00:00", "ns")
ACTIVITY = {"low": (70.0, 70.0, 4.0), "moderate": (150.0, 150.0, 15.0), "high": (250.0, 230.0, 50.0)}


# -- protocol --------------------------------------------------------------------------------------
@pytest.mark.parametrize("model", [
    ExponentialAtmosphere(3.614e-14, 700 * KM, 88.667 * KM),
    ValladoAtmosphere(),
    NrlmsisAtmosphere(EPOCH, ConstantSolarActivity(150.0, 150.0, 15.0)),
    NrlmsisAtmosphere(EPOCH, ConstantSolarActivity(150.0, 150.0, 15.0), band_inclination_rad=math.radians(53)),
], ids=lambda m: m.name)
def test_every_model_follows_the_protocol(model):
    assert isinstance(model, Atmosphere)
    assert isinstance(model.name, str)
    lo = np.array([400.0, 550.0, 690.0]) * KM
    fit = model.local_fit(lo, lo + 20 * KM, t_s=0.0)
    assert isinstance(fit, LocalFit)
    assert fit.c0.shape == fit.c1_per_m.shape == (3,)
    rho = model.density_kgpm3(np.array([[400.0, 500.0], [600.0, 700.0]]) * KM, 0.0)
    assert rho.shape == (2, 2)
    assert np.all(np.diff(rho.ravel()) < 0)  # density falls with altitude
    # Fit and model agree at the span centre (690-710 km crosses a Vallado band boundary).
    mid = (lo + 10 * KM)[:, None]
    np.testing.assert_allclose(fit.density_kgpm3(mid)[:, 0], model.density_kgpm3(mid[:, 0], 0.0),
                               rtol=FIT_CENTRE_TOL)


# -- Vallado table 8-4 -----------------------------------------------------------------------------
def test_vallado_values_at_band_bases():
    np.testing.assert_allclose(piecewise_density_kgpm3(BAND_BASE_M), BAND_RHO0_KGPM3, rtol=ROUNDOFF)
    assert float(ValladoAtmosphere().density_kgpm3(700 * KM)) == pytest.approx(3.614e-14, rel=ROUNDOFF)
    assert float(ValladoAtmosphere().density_kgpm3(0.0)) == pytest.approx(1.225, rel=ROUNDOFF)


def test_vallado_table_is_continuous_across_bands():
    """Each band extrapolated to the next base matches its nominal density (checks transcription)."""
    top = BAND_RHO0_KGPM3[:-1] * np.exp(-np.diff(BAND_BASE_M) / BAND_SCALE_HEIGHT_M[:-1])
    jump = np.abs(top / BAND_RHO0_KGPM3[1:] - 1.0)
    assert jump[0] < VALLADO_JUMP_25KM
    assert np.all(jump[1:] < VALLADO_JUMP), dict(zip(BAND_BASE_M[1:][jump >= VALLADO_JUMP] / KM,
                                                     jump[jump >= VALLADO_JUMP], strict=True))
    # The model itself: left and right limits at each boundary.
    eps = 1e-3
    left = piecewise_density_kgpm3(BAND_BASE_M[1:] - eps)
    right = piecewise_density_kgpm3(BAND_BASE_M[1:])
    assert np.all(np.abs(left / right - 1.0)[1:] < VALLADO_JUMP)


def test_vallado_matches_single_band_exponential_and_extrapolates_above_1000_km():
    for i in (10, 22, 24):
        exp_band = ExponentialAtmosphere(BAND_RHO0_KGPM3[i], BAND_BASE_M[i], BAND_SCALE_HEIGHT_M[i])
        h = np.linspace(BAND_BASE_M[i], BAND_BASE_M[i + 1] - 1.0, 7)
        np.testing.assert_allclose(piecewise_density_kgpm3(h), exp_band.density_kgpm3(h), rtol=ROUNDOFF)
    h = np.array([1000.0, 1500.0, 3000.0]) * KM
    np.testing.assert_allclose(piecewise_density_kgpm3(h), 3.019e-15 * np.exp(-(h - 1000 * KM) / (268 * KM)),
                               rtol=ROUNDOFF)
    assert np.isnan(piecewise_density_kgpm3(np.nan))


@settings(max_examples=60, deadline=None)
@given(band=st.integers(0, BAND_BASE_M.size - 2), a=st.floats(0.05, 0.45), b=st.floats(0.55, 0.95))
def test_vallado_fit_inside_one_band_is_exact(band, a, b):
    width = BAND_BASE_M[band + 1] - BAND_BASE_M[band]
    lo, hi = BAND_BASE_M[band] + a * width, BAND_BASE_M[band] + b * width
    if hi - lo < 2 * KM:  # fit_log_density widens spans under 2 km; stay inside the band
        return
    fit = ValladoAtmosphere().local_fit(np.array([lo]), np.array([hi]))
    h = np.linspace(lo, hi, 11)[None, :]
    np.testing.assert_allclose(fit.density_kgpm3(h)[0], piecewise_density_kgpm3(h[0]), rtol=ROUNDOFF)
    assert abs(fit.c2_per_m2[0]) * (hi - lo) ** 2 < ROUNDOFF
    assert fit.valid_until_s == np.inf


@pytest.mark.parametrize("span_km, tol_high, tol_mid, tol_low", [(20, 0.0033, 0.011, 0.033),
                                                                 (50, 0.0081, 0.024, 0.156)])
def test_vallado_fit_error_across_band_boundaries(span_km, tol_high, tol_mid, tol_low):
    """The documented kink error (module docstring table): spans centred on each boundary."""
    bases = BAND_BASE_M[1:]
    lo, hi = bases - 0.5 * span_km * KM, bases + 0.5 * span_km * KM
    fit = ValladoAtmosphere().local_fit(lo, hi)
    h = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, 2001)[None, :]
    err = np.abs(fit.density_kgpm3(h) / piecewise_density_kgpm3(h) - 1.0).max(axis=1)
    assert err[bases >= 300 * KM].max() < tol_high
    assert err[(bases >= 180 * KM) & (bases < 300 * KM)].max() < tol_mid
    assert err[bases < 180 * KM].max() < tol_low
    assert err.min() > 0.0  # a kink is never fitted exactly: the test can fail if the table were smooth


# -- NRLMSIS ---------------------------------------------------------------------------------------
def _direct_mean(date, altitude_m, f107, f107a, ap, lats_deg=None):
    """Independent horizontal mean: regular 10-deg latitude cells weighted by cos(lat), 24 longitudes."""
    lats = np.arange(-85.0, 86.0, 10.0) if lats_deg is None else np.asarray(lats_deg)
    lons = np.arange(0.0, 360.0, 15.0)
    out = msis.calculate(np.datetime64(date, "ns"), lons, lats, np.asarray(altitude_m) / KM, f107s=[f107],
                         f107as=[f107a], aps=[[ap] * 7], version=2.1)[0, ..., 0]
    w = np.cos(np.radians(lats))
    return np.einsum("ijk,j->k", out, w) / (lons.size * w.sum())


@pytest.fixture(scope="module")
def msis_models():
    return {k: NrlmsisAtmosphere(EPOCH, ConstantSolarActivity(*v)) for k, v in ACTIVITY.items()}


@pytest.mark.parametrize("level", list(ACTIVITY))
@pytest.mark.parametrize("shell_km", [(500, 600), (350, 450), (650, 750), (950, 1050)])
@pytest.mark.parametrize("t_s", [0.0, 16.5 * 3600.0])  # an interval edge (worst case) and a midpoint
def test_msis_fit_within_two_percent_of_direct_horizontal_mean(msis_models, level, shell_km, t_s):
    model = msis_models[level]
    lo, hi = np.array([shell_km[0]]) * KM, np.array([shell_km[1]]) * KM
    fit = model.local_fit(lo, hi, t_s)
    h = np.linspace(lo[0], hi[0], 6)
    direct = _direct_mean(EPOCH + np.timedelta64(int(t_s), "s"), h, *ACTIVITY[level])
    err = np.abs(fit.density_kgpm3(h[None, :])[0] / direct - 1.0)
    assert err.max() < MSIS_FIT_TOL


def test_msis_profile_is_cached_per_interval_aligned_to_utc_midnight():
    epoch = np.datetime64("2026-03-01T01:00:00", "ns")  # intervals end 2 h, 5 h, ... after the epoch
    model = NrlmsisAtmosphere(epoch, ConstantSolarActivity(150.0, 150.0, 15.0))
    p0 = model.profile(0.0)
    assert model.profile(2 * 3600.0 - 1.0) is p0 and model.profiles_computed == 1
    assert p0.t_start_s == pytest.approx(-3600.0) and p0.t_end_s == pytest.approx(2 * 3600.0)
    fit = model.local_fit(np.array([500e3]), np.array([520e3]), 2 * 3600.0)
    assert fit.valid_until_s == pytest.approx(5 * 3600.0) and model.profiles_computed == 2
    # The UT dependence of the global mean is real: the next interval differs, but by < 3 %.
    ratio = model.density_kgpm3(500e3, 2 * 3600.0) / model.density_kgpm3(500e3, 0.0)
    assert 0.0 < abs(ratio - 1.0) < 0.03


def test_msis_uses_previous_day_f107_from_a_table():
    days = np.datetime64("2026-02-28", "D") + np.arange(3)
    table = TableSolarActivity(EPOCH, days.astype(np.int64), [100.0, 200.0, 300.0], [150.0, 151.0, 152.0],
                               [10.0, 11.0, 12.0])
    model = NrlmsisAtmosphere(EPOCH, table, refresh_s=DAY_S)
    p = model.profile(0.0)  # 2026-03-01: F10.7 of 02-28, F10.7A and Ap of 03-01
    assert (p.f107_sfu, p.f107a_sfu, p.ap) == (100.0, 151.0, 11.0)
    assert p.t_end_s == DAY_S
    early = EPOCH - np.timedelta64(1, "D")
    with pytest.raises(ValueError, match="epoch"):
        NrlmsisAtmosphere(early, table)
    late = NrlmsisAtmosphere(early, TableSolarActivity(early, table.day_number, table.f107_sfu,
                                                       table.f107a_sfu, table.ap))
    with pytest.raises(ValueError, match="2026-02-27 .*outside the table range.*previous day"):
        late.profile(0.0)


def test_msis_equatorial_band_equals_the_equator_mean_and_band_differs_from_global():
    src = ConstantSolarActivity(*ACTIVITY["low"])
    eq = NrlmsisAtmosphere(EPOCH, src, band_inclination_rad=0.0, refresh_s=DAY_S, n_lat=2)
    h = np.array([400.0, 700.0]) * KM
    direct = _direct_mean(EPOCH + np.timedelta64(12, "h"), h, *ACTIVITY["low"], lats_deg=[0.0])
    np.testing.assert_allclose(eq.density_kgpm3(h, 0.0), direct, rtol=1e-3)
    lon, lat, w = horizontal_nodes(12, 8, math.radians(53.0))
    assert np.all(np.abs(lat) <= 53.0 + 1e-9) and w.sum() == pytest.approx(1.0)
    lon, lat, w = horizontal_nodes(12, 8)
    assert w.sum() == pytest.approx(1.0) and np.all(np.abs(lat) < 90.0)


def test_msis_daily_inputs_from_a_cycle_change_the_profile():
    model = NrlmsisAtmosphere(EPOCH, SolarCycleActivity(EPOCH), refresh_s=DAY_S)
    p0, p1 = model.profile(0.0), model.profile(400 * DAY_S)
    assert p1.f107_sfu != p0.f107_sfu and model.profiles_computed == 2


def test_msis_rejects_sources_changing_inside_an_interval():
    class HalfDaySource:
        def at(self, t_s):
            return ConstantSolarActivity(150, 150, 15).at(t_s)

        def change_times_s(self, t0_s, t1_s):
            k = np.arange(math.floor(t0_s / 43200.0) + 1, math.floor(t1_s / 43200.0) + 1)
            return k * 43200.0

    with pytest.raises(ValueError, match="inside the profile interval"):
        NrlmsisAtmosphere(EPOCH, HalfDaySource(), refresh_s=DAY_S).profile(0.0)


@pytest.mark.parametrize("kwargs, field", [({"refresh_s": 7000.0}, "refresh_s"),
                                           ({"band_inclination_rad": 4.0}, "band_inclination_rad"),
                                           ({"version": 1.0}, "version"), ({"n_lat": 1}, "n_lat"),
                                           ({"altitude_grid_m": [3.0, 2.0, 1.0, 0.0]}, "altitude_grid_m")])
def test_msis_rejects_bad_settings(kwargs, field):
    with pytest.raises(ValueError, match=field):
        NrlmsisAtmosphere(EPOCH, ConstantSolarActivity(150.0, 150.0, 15.0), **kwargs)


# -- factory ---------------------------------------------------------------------------------------
def test_factory_builds_every_model(tmp_path):
    exp = make_atmosphere({"model": "exponential", "rho0_kgpm3": 3.614e-14, "h0_m": 700e3,
                           "scale_height_m": 88667.0}, EPOCH)
    assert isinstance(exp, ExponentialAtmosphere) and exp.rho0_kgpm3 == 3.614e-14
    assert isinstance(make_atmosphere({"model": "vallado"}, EPOCH), ValladoAtmosphere)
    const = make_atmosphere({"model": "nrlmsis", "f107_sfu": 150, "f107a_sfu": 140, "ap": 15}, EPOCH)
    assert isinstance(const, NrlmsisAtmosphere) and const.name == "nrlmsis2.1"
    assert const.solar_activity == ConstantSolarActivity(150.0, 140.0, 15.0)
    (tmp_path / "sw.csv").write_text("date,f107_sfu,f107a_sfu,ap\n2026-02-28,100,100,5\n2026-03-01,110,100,5\n")
    table = make_atmosphere({"model": "nrlmsis", "solar_activity": {"kind": "table", "file": "sw.csv"},
                             "band_inclination_deg": 97.6, "refresh_s": 21600}, EPOCH, base_dir=tmp_path)
    assert isinstance(table.solar_activity, TableSolarActivity)
    assert table.band_inclination_rad == pytest.approx(math.radians(97.6)) and table.refresh_s == 21600.0
    # The spec the scenario loader writes for a model cycle.
    cycle = make_atmosphere({"model": "nrlmsis", "solar_activity": {
        "kind": "cycle", "f107_min_sfu": 70.0, "f107_max_sfu": 200.0, "cycle_min_epoch_utc": "2008-12-01T00:00:00Z",
        "cycle_period_s": 11.0 * 365.25 * DAY_S, "ap": 12.0}}, EPOCH)
    assert cycle.solar_activity.f107_max_sfu == 200.0 and cycle.solar_activity.ap_max == 12.0
    assert cycle.solar_activity.minimum_epoch == np.datetime64("2008-12-01", "ns")
    shaped = make_solar_activity({"kind": "cycle", "ap_min": 5, "ap_max": 30}, EPOCH)
    assert (shaped.ap_min, shaped.ap_max) == (5.0, 30.0) and shaped.f107_max_sfu == 180.0
    for m in (exp, const, table, cycle):
        assert isinstance(m, Atmosphere)


@pytest.mark.parametrize("spec, message", [
    ({"model": "exponential", "rho0_kgpm3": -1, "h0_m": 7e5, "scale_height_m": 8e4},
     "drag.atmosphere.rho0_kgpm3: must be > 0 kg/m^3, got -1"),
    ({"model": "exponential", "rho0_kgpm3": 1e-13, "h0_m": 7e5, "scale_height_m": 0},
     "drag.atmosphere.scale_height_m: must be > 0 m, got 0"),
    ({"model": "exponential", "rho0_kgpm3": 1e-13, "scale_height_m": 8e4}, "drag.atmosphere.h0_m: missing"),
    ({"model": "exponential", "rho0_kgpm3": "big", "h0_m": 7e5, "scale_height_m": 8e4},
     "drag.atmosphere.rho0_kgpm3: must be a finite number in kg/m^3, got 'big'"),
    ({"model": "vallado", "h0_m": 1.0}, "drag.atmosphere.h0_m: unknown key"),
    # issue 17: the exponential model's keys within their plausible ranges (sim.core.plausible), the density
    # checked against table 8-4 at the base altitude
    ({"model": "exponential", "rho0_kgpm3": 3.614e-14, "h0_m": 700e6, "scale_height_m": 88667.0},
     "drag.atmosphere.h0_m: must be in the plausible range [0, 2e+06] (SI), got 7e+08 (a base altitude"),
    ({"model": "exponential", "rho0_kgpm3": 1.225, "h0_m": -1.0, "scale_height_m": 8500.0},
     "drag.atmosphere.h0_m: must be in the plausible range [0, 2e+06] (SI), got -1"),
    ({"model": "exponential", "rho0_kgpm3": 3.614e-14, "h0_m": 700e3, "scale_height_m": 88.667},
     "drag.atmosphere.scale_height_m: must be in the plausible range [1000, 2e+06] (SI), got 88.667 (Earth's"),
    ({"model": "exponential", "rho0_kgpm3": 3.614e-14, "h0_m": 700e3, "scale_height_m": 88667e3},
     "drag.atmosphere.scale_height_m: must be in the plausible range [1000, 2e+06] (SI), got 8.8667e+07"),
    ({"model": "exponential", "rho0_kgpm3": 3.614e-11, "h0_m": 700e3, "scale_height_m": 88667.0},
     "drag.atmosphere.rho0_kgpm3: must be within a factor 100 of the mean atmosphere at the base altitude "
     "(h0_m = 700000: 3.614e-14 kg/m^3, Vallado table 8-4), got 3.614e-11 kg/m^3"),
    ({"model": "exponential", "rho0_kgpm3": 3.614e-17, "h0_m": 700e3, "scale_height_m": 88667.0},
     "drag.atmosphere.rho0_kgpm3: must be within a factor 100"),
    ({"model": "exponential", "rho0_kgpm3": 3.614e-14, "h0_m": 700.0, "scale_height_m": 88667.0},
     "drag.atmosphere.rho0_kgpm3: must be within a factor 100 of the mean atmosphere at the base altitude "
     "(h0_m = 700:"),
    ({"model": "jacchia"}, "drag.atmosphere.model: must be one of"),
    ({}, "drag.atmosphere.model: missing"),
    ({"model": "nrlmsis"}, "drag.atmosphere.solar_activity: missing"),
    ({"model": "nrlmsis", "f107_sfu": 150, "f107a_sfu": 150}, "drag.atmosphere.ap: missing"),
    ({"model": "nrlmsis", "f107_sfu": 0, "f107a_sfu": 150, "ap": 5}, "drag.atmosphere.f107_sfu: must be > 0 sfu"),
    ({"model": "nrlmsis", "f107_sfu": 150, "f107a_sfu": 150, "ap": 450},
     "drag.atmosphere.ap: must be <= 400 (Ap index), got 450"),
    ({"model": "nrlmsis", "f107_sfu": 150, "solar_activity": {"kind": "cycle"}},
     "drag.atmosphere.f107_sfu: give either"),
    ({"model": "nrlmsis", "solar_activity": {"kind": "cycle", "f107_min_sfu": 100, "f107_max_sfu": 50}},
     "drag.atmosphere.solar_activity.f107_max_sfu: must be >= 100 sfu, got 50"),
    ({"model": "nrlmsis", "solar_activity": {"kind": "cycle", "period": 11}},
     "drag.atmosphere.solar_activity.period: unknown key"),
    ({"model": "nrlmsis", "solar_activity": {"kind": "cycle", "cycle_period_s": 1e6}},
     "drag.atmosphere.solar_activity.cycle_period_s: must be >= 1.39968e+07 s, got 1e+06"),
    ({"model": "nrlmsis", "solar_activity": {"kind": "cycle", "ap": 5, "ap_max": 9}},
     "drag.atmosphere.solar_activity.ap: give either ap"),
    ({"model": "nrlmsis", "solar_activity": {"kind": "table", "file": "nowhere.csv"}},
     "drag.atmosphere.solar_activity.file: no such file"),
    ({"model": "nrlmsis", "solar_activity": {"kind": "sunspots"}}, "drag.atmosphere.solar_activity.kind"),
    ({"model": "nrlmsis", "solar_activity": {"kind": "cycle", "cycle_min_epoch_utc": "soon"}},
     "drag.atmosphere.solar_activity.cycle_min_epoch_utc: must be a UTC epoch"),
    ({"model": "nrlmsis", "f107_sfu": 150, "f107a_sfu": 150, "ap": 5, "refresh_s": 7000},
     "drag.atmosphere.refresh_s: must divide a day"),
    ({"model": "nrlmsis", "f107_sfu": 150, "f107a_sfu": 150, "ap": 5, "band_inclination_deg": 200},
     "drag.atmosphere.band_inclination_deg: must be <= 180 deg, got 200"),
    ({"model": "nrlmsis", "f107_sfu": 150, "f107a_sfu": 150, "ap": True},
     "drag.atmosphere.ap: must be a finite number"),
    ({"model": "nrlmsis", "f107_sfu": 150, "f107a_sfu": 150, "ap": 5, "version": 3},
     "drag.atmosphere.version: must be one of 2.1, 2.0, 0, got 3"),
])
def test_factory_errors_name_field_unit_and_value(spec, message):
    with pytest.raises(ValueError) as info:
        make_atmosphere(spec, EPOCH, "scenario.toml")
    text = str(info.value)
    assert text.startswith("scenario.toml: ") and message in text and "\n" not in text


@pytest.mark.parametrize("rho0_kgpm3, h0_m, scale_height_m", [
    (1.225, 0.0, 8500.0),  # sea level
    (3.614e-13, 700e3, 88667.0),  # ten times table 8-4 (the propagate examples)
    (6.967e-13, 500e3, 63822.0),  # the bundled scenarios' value
    (1e-16, 2e6, 2e6),  # the ends of the ranges
])
def test_factory_accepts_plausible_exponential_models(rho0_kgpm3, h0_m, scale_height_m):
    atm = make_atmosphere({"model": "exponential", "rho0_kgpm3": rho0_kgpm3, "h0_m": h0_m,
                           "scale_height_m": scale_height_m}, EPOCH)
    assert (atm.rho0_kgpm3, atm.h0_m, atm.scale_height_m) == (rho0_kgpm3, h0_m, scale_height_m)


def test_factory_default_message_has_no_source_prefix_and_is_a_config_error():
    src = make_solar_activity({"kind": "constant", "f107_sfu": 120, "f107a_sfu": 110, "ap": 9}, EPOCH)
    assert src.at(0.0) == (120.0, 110.0, 9.0)
    with pytest.raises(ConfigError) as info:
        make_atmosphere({"model": "exponential", "rho0_kgpm3": -1, "h0_m": 7e5, "scale_height_m": 8e4}, EPOCH)
    assert str(info.value) == "drag.atmosphere.rho0_kgpm3: must be > 0 kg/m^3, got -1"
    assert info.value.field == "drag.atmosphere.rho0_kgpm3"
    with pytest.raises(ValueError, match="^x.kind: missing"):
        make_solar_activity({}, EPOCH, path="x")
