"""Local time of the ascending node against the mean Sun (the mean Sun itself: tests/kernels/test_sun.py): the
sun-synchronous inclination of the run's own secular theory (checked by numerical
integration and, for the Moon, against the classical doubly averaged node rate), the absolute policy's
LTAN window and the samples' ``ltan_s`` column."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from constellations.sso import (
    frozen_eccentricity,
    sun_synchronous_inclination_rad,
    sun_synchronous_inclination_secular_rad,
    third_body_mean_rates,
)
from sim.core.constants import DEFAULT_EARTH, PRECESSION_RA_RADPS, SUN_SYNCHRONOUS_RATE_RADPS
from sim.kernels.mean_elements import cartesian_to_mean, mean_to_cartesian
from sim.kernels.secular import secular_rates
from sim.kernels.sun import (
    is_sun_synchronous,
    local_time_of_ascending_node_s,
    ltan_deviation_s,
    raan_for_ltan_rad,
)
from tests.tolerances import ONE_MS, TWO_PERCENT

E = DEFAULT_EARTH
DAY_S = 86400.0
YEAR_S = 365.25 * DAY_S
S_PER_RAD = DAY_S / (2 * np.pi)  # seconds of local time per radian of hour angle
TEN_MS = 1e-2
ONE_S_PER_YEAR = 1.0
EPOCH = "2026-03-01T00:00:00Z"
SCENARIO = Path(__file__).resolve().parents[2] / "constellations" / "scenarios" / "sso_microsat.toml"


# ----------------------------------------------------------------- sun-synchronous inclination, theory

@pytest.mark.parametrize("degree", [2, 4, 6])
@pytest.mark.parametrize("alt_km, e", [(400, 0.0), (600, 0.0), (800, 0.005), (1500, 0.0)])
def test_secular_inclination_gives_the_suns_rate_in_the_runs_theory(degree, alt_km, e):
    earth = E if degree == 2 else E.with_zonals(degree)
    a = earth.re_m + alt_km * 1e3
    i = sun_synchronous_inclination_secular_rad(a, e, earth)
    rate = secular_rates(np.array([a, 0.0, e, i, 0.0, 0.0]), earth)[4]
    assert rate == pytest.approx(SUN_SYNCHRONOUS_RATE_RADPS, rel=1e-10)
    # J2^2 and J4 move it from the first-order closed form by 1e-4..1e-3 rad
    assert 1e-5 < i - float(sun_synchronous_inclination_rad(a, e, earth)) < 1e-3


def test_secular_inclination_default_eccentricity_is_the_frozen_one():
    earth = E.with_zonals(4)
    a = earth.re_m + 600e3
    i = sun_synchronous_inclination_secular_rad(a, None, earth)
    e_frozen = float(np.hypot(*frozen_eccentricity(a, i, earth)))
    assert i == pytest.approx(sun_synchronous_inclination_secular_rad(a, e_frozen, earth), abs=1e-12)
    assert sun_synchronous_inclination_secular_rad(a, None, E) == sun_synchronous_inclination_secular_rad(a, 0.0, E)


def test_secular_inclination_validation():
    with pytest.raises(ValueError, match="a_m"):
        sun_synchronous_inclination_secular_rad(E.re_m - 1.0)
    with pytest.raises(ValueError, match="e: "):
        sun_synchronous_inclination_secular_rad(7e6, 0.2)
    with pytest.raises(ValueError, match="epoch"):
        sun_synchronous_inclination_secular_rad(7e6, third_body=("sun",), ltan_h=10.5)
    with pytest.raises(ValueError, match="ltan_h"):
        sun_synchronous_inclination_secular_rad(7e6, third_body=("moon",), epoch=EPOCH)
    with pytest.raises(ValueError, match="unknown body"):
        sun_synchronous_inclination_secular_rad(7e6, third_body=("jupiter",), epoch=EPOCH, ltan_h=10.5)


def test_is_sun_synchronous():
    a = E.re_m + 600e3
    i = sun_synchronous_inclination_secular_rad(a, 0.0, E)
    # 1 % of the Sun's rate is 0.08 deg of inclination here (d raan_dot / d i = n_sun tan i)
    di = 0.01 / abs(np.tan(i))
    rows = np.array([[a, 0, 0, i, 0, 0], [a, 0, 0, i + 0.8 * di, 0, 0], [a, 0, 0, i + 1.2 * di, 0, 0],
                     [a, 0, 0, np.deg2rad(53.0), 0, 0], [np.nan] * 6])
    assert is_sun_synchronous(rows, E).tolist() == [True, True, False, False, False]
    assert is_sun_synchronous(rows[0], E) is True


# ------------------------------------------------------------ sun-synchronous inclination, integration

@pytest.mark.parametrize("degree", [2, 4])
def test_uncontrolled_sso_keeps_its_mean_solar_ltan(degree):
    """Heyoka integration of the zonal field (no drag, no third body) for a year, daily samples: the mean
    RAAN of the secular-theory SSO follows the mean Sun to < 1 s of local time a year (measured 0.1-0.3 s),
    while the first-order inclination drifts by what the secular theory says (-60..-80 s/yr under J2 and
    J2^2, -250..-280 s/yr with J3, J4; at 600 km the issue's -239 s/yr with drag and the injection error)."""
    from sim.propagation.fleet import ForceModel, propagate_states

    earth = E if degree == 2 else E.with_zonals(degree)
    rows = []
    for alt_km in (400.0, 600.0, 800.0):
        a = earth.re_m + alt_km * 1e3
        for i in (sun_synchronous_inclination_secular_rad(a, None, earth),
                  float(sun_synchronous_inclination_rad(a, 0.0, earth))):
            ex, ey = frozen_eccentricity(a, i, earth) if degree > 2 else (0.0, 0.0)
            rows.append([a, ex, ey, i, float(raan_for_ltan_rad(10.5, EPOCH)), 0.0])
    mean0 = np.array(rows)
    t = np.arange(366) * DAY_S
    traj = propagate_states(ForceModel(earth), mean_to_cartesian(mean0, earth), t)
    mean = cartesian_to_mean(traj.state_eci.reshape(-1, 6), earth).reshape(len(mean0), t.size, 6)
    dev = ltan_deviation_s(mean[:, :, 4], 10.5 * 3600.0, EPOCH, t[None, :])
    drift = np.array([np.polyfit(t, d, 1)[0] for d in dev]) * YEAR_S  # s of local time per year
    theory = (secular_rates(mean0, earth)[:, 4] - SUN_SYNCHRONOUS_RATE_RADPS) * S_PER_RAD * YEAR_S
    secular, first_order = slice(0, None, 2), slice(1, None, 2)
    assert np.all(np.abs(drift[secular]) < ONE_S_PER_YEAR), drift
    np.testing.assert_allclose(drift[first_order], theory[first_order], atol=ONE_S_PER_YEAR)
    assert np.all(drift[first_order] < -50.0)


# ----------------------------------------------------------------------------------- third bodies

def _moon_inclination_and_inverse_cube(epoch, t_s):
    """Year means of the Moon's orbital inclination to keepsim's equator and of 1/d^3, from the ephemeris."""
    from sim.forces.third_body import position_m

    r = position_m("moon", np.datetime64(epoch.rstrip("Z"), "ns"), np.concatenate([t_s, t_s + 60.0]))
    r0, r1 = r[: t_s.size], r[t_s.size:]
    h = np.cross(r0, r1 - r0)
    inc = np.arccos(h[:, 2] / np.linalg.norm(h, axis=1))
    return float(np.mean(inc)), float(np.mean(np.linalg.norm(r0, axis=1) ** -3.0))


def test_moon_node_rate_against_the_doubly_averaged_theory():
    """The Moon's year-mean node rate on a sun-synchronous orbit against the classical doubly averaged
    result for a body on a circular orbit inclined by i_b to the equator, the satellite's node swept
    through all angles from the body's node (it turns once a year):
    raan_dot = -(3/4) (mu_b / (n d^3)) cos i (1 - 3/2 sin^2 i_b) (Vallado, 4th ed., sec. 9.6.2; with
    i_b = 23.44 deg it is SMAD's -0.00338 cos i / n deg/day). i_b (28.4 deg in 2026, the 18.6-year cycle)
    and <1/d^3> come from the ephemeris."""
    from sim.forces.third_body import MU_M3PS2

    earth = E.with_zonals(4)
    a = earth.re_m + 600e3
    i = sun_synchronous_inclination_secular_rad(a, 0.0, earth)
    got = third_body_mean_rates(a, 0.0, i, earth, ("moon",), EPOCH, 10.5)[4]
    i_b, inv_d3 = _moon_inclination_and_inverse_cube(EPOCH, np.linspace(0.0, YEAR_S, 2000))
    n = np.sqrt(earth.mu_m3ps2 / a**3)
    classical = -0.75 * MU_M3PS2["moon"] * inv_d3 / n * np.cos(i) * (1.0 - 1.5 * np.sin(i_b) ** 2)
    assert got == pytest.approx(classical, rel=TWO_PERCENT)


def test_third_bodies_enter_the_inclination():
    earth = E.with_zonals(4)
    a = earth.re_m + 600e3
    kw = {"epoch": EPOCH, "ltan_h": 10.5}
    i0 = sun_synchronous_inclination_secular_rad(a, 0.0, earth)
    i3 = sun_synchronous_inclination_secular_rad(a, 0.0, earth, third_body=("sun", "moon"), **kw)
    body = third_body_mean_rates(a, 0.0, i3, earth, ("sun", "moon"), EPOCH, 10.5)
    zonal = secular_rates(np.array([a, 0.0, 0.0, i3, 0.0, 0.0]), earth)[4]
    assert zonal + body[4] == pytest.approx(SUN_SYNCHRONOUS_RATE_RADPS, rel=1e-10)
    # the lunisolar node rate (~2.5 s/yr of local time) is made up by a slightly smaller |cos i|
    assert body[4] > 0 and -1e-5 < i3 - i0 < 0


# ------------------------------------------------------------------------------- the absolute policy

def _policy_and_nominal(ltan_h=10.5):
    from policies.base import PolicyContext, make_policy

    a = E.re_m + 600e3
    nominal = np.array([[a, 0.0, 0.0, float(sun_synchronous_inclination_rad(a, 0.0, E)),
                         float(raan_for_ltan_rad(ltan_h, EPOCH)), 0.3],
                        [a, 0.0, 0.0, np.deg2rad(53.0), 1.0, 0.0]])
    ctx = PolicyContext(earth=E, epoch=np.datetime64(EPOCH.rstrip("Z"), "ns"), check_interval_s=DAY_S, seed=1,
                        ids=("SSO", "W53"), group=np.array(["a", "b"], dtype=object), slot=np.zeros(2, dtype=int),
                        nominal_mean=nominal)
    return make_policy("absolute", {"along_track_box_km": 50.0, "ltan_window_s": 60.0}, ctx), nominal


def _view(nominal, mean, t_s):
    from sim.engine.fleet import Fleet, make_view

    n = len(nominal)
    fleet = Fleet(ids=("SSO", "W53")[:n], state_eci=mean_to_cartesian(mean, E), mass_kg=np.full(n, 60.0),
                  dry_mass_kg=np.full(n, 58.5), cd_area_m2=np.full(n, 0.88), isp_s=np.full(n, 70.0),
                  thrust_n=np.full(n, np.nan), group=np.array(["a", "b"][:n], dtype=object),
                  slot=np.zeros(n, dtype=int), nominal_mean=nominal)
    epoch = np.datetime64(EPOCH.rstrip("Z"), "ns")
    return fleet, make_view(fleet, int(round(t_s * 1e9)), epoch, E, fleet.state_eci, mean, mean)


def test_policy_ltan_deviation_is_against_the_mean_sun():
    """A satellite flying exactly the J2-moved nominal slot of a first-order SSO (the reference the policy
    used to measure LTAN against) is 120 days later off the mean Sun by the slot's own drift,
    (raan_dot - n_sun) t (-23 s at 600 km under J2 + J2^2), and the policy says so; its along-track
    deviation stays zero (the along-track reference is unchanged). The 53 deg satellite keeps the RAAN
    deviation from its J2-moved slot."""
    from policies.keeping import reference_mean

    policy, nominal = _policy_and_nominal()
    t = 120 * DAY_S
    on_j2_slot = reference_mean(nominal, t, E)
    on_j2_slot[1, 4] += 1e-4  # 1.375 s of hour angle off its slot
    _, view = _view(nominal, on_j2_slot, t)
    tracked = policy.tracked(view)
    expected = (secular_rates(nominal[0], E)[4] - SUN_SYNCHRONOUS_RATE_RADPS) * t * S_PER_RAD
    assert expected < -20.0
    # (the Almanac's mean Sun moves at 0.9856474 deg/day, n_sun is 0.98564736: 1.2 ms in 120 days)
    assert tracked["ltan_s"][0] == pytest.approx(expected, abs=TEN_MS)
    lt_now = local_time_of_ascending_node_s(on_j2_slot[0, 4], EPOCH, t)
    lt0 = local_time_of_ascending_node_s(nominal[0, 4], EPOCH, 0.0)
    assert tracked["ltan_s"][0] == pytest.approx(float(lt_now - lt0), abs=ONE_MS)
    assert tracked["ltan_s"][1] == pytest.approx(1e-4 * S_PER_RAD, abs=ONE_MS)
    along_w53 = nominal[1, 0] * np.cos(nominal[1, 3]) * 1e-4  # a cos i d raan
    np.testing.assert_allclose(tracked["along_track_m"], [0.0, along_w53], atol=1e-3)


def test_planned_inclination_change_turns_the_node():
    """The planner's response with the J2 coupling: a normal impulse at the ascending node tilts the plane
    by dv / v (Gauss) and from then on the node drifts at d raan_dot / d i times that (d/di of
    -3/2 n J2 (Re/a)^2 cos i = 3/2 n J2 (Re/a)^2 sin i); a tangential one raises a by 2 a dv / v and the node
    then drifts at d raan_dot / d a = -7/2 raan_dot / a times that. First-order J2, to 0.5 %."""
    from policies.keeping.model import Grid

    a = E.re_m + 600e3
    i = sun_synchronous_inclination_secular_rad(a, 0.0, E)
    n = np.sqrt(E.mu_m3ps2 / a**3)
    v = np.sqrt(E.mu_m3ps2 / a)
    kw = {"r0_m": a, "mu_m3ps2": E.mu_m3ps2, "i_ref_rad": i, "period_s": 2 * np.pi / n, "slots_per_orbit": 4,
          "window_orbits": 1, "max_orbits": 256}
    plain = Grid(**kw).response(("t", "n"))
    coupled = Grid(**kw, earth=E).response(("t", "n"))
    t = Grid(**kw).check_times_s[-1]
    per_i = 1.5 * n * E.j2 * (E.re_m / a) ** 2 * np.sin(i) / v * t  # rad per m/s
    assert coupled[-1, 5, 0, 1] - plain[-1, 5, 0, 1] == pytest.approx(per_i, rel=0.005)
    raan_dot = -1.5 * n * E.j2 * (E.re_m / a) ** 2 * np.cos(i)
    per_a = -3.5 * raan_dot / a * (2 * a / v) * t
    assert coupled[-1, 5, 0, 0] - plain[-1, 5, 0, 0] == pytest.approx(per_a, rel=0.005)
    # Baranov's model alone has neither: the node stays where the impulse left it
    assert abs(plain[-1, 5, 0, 1]) < 1e-12 and abs(plain[-1, 5, 0, 0]) < 1e-12
    # and the keeping policies' planner leaves the node's da coupling out (bounded by the along-track box)
    no_da = Grid(**kw, earth=E, node_from_da=False).response(("t", "n"))
    assert abs(no_da[-1, 5, 0, 0]) < 1e-12 and no_da[-1, 5, 0, 1] == coupled[-1, 5, 0, 1]


def test_samples_ltan_column_only_for_sun_synchronous_slots():
    from sim.engine.simulation import sample_columns

    _, nominal = _policy_and_nominal(ltan_h=22.25)
    fleet, view = _view(nominal, nominal, 3 * DAY_S)
    sim = SimpleNamespace(fleet=fleet, force=SimpleNamespace(earth=E),
                          config=SimpleNamespace(epoch=np.datetime64(EPOCH.rstrip("Z"), "ns")))
    cols = sample_columns(sim, view, {})
    want = local_time_of_ascending_node_s(nominal[0, 4], EPOCH, 3 * DAY_S)
    assert cols["ltan_s"][0] == pytest.approx(float(want), abs=ONE_MS)
    # an inertially fixed node 3 days on: 22:15 minus 3 x 236.547 s
    day_loss_s = (np.deg2rad(0.9856474) / DAY_S - PRECESSION_RA_RADPS) * DAY_S * S_PER_RAD
    assert cols["ltan_s"][0] == pytest.approx(22.25 * 3600.0 - 3 * day_loss_s, abs=ONE_MS)
    assert np.isnan(cols["ltan_s"][1])


# ------------------------------------------------------------------------------- the bundled scenario

def _run_scenario(tmp_path, name, days, extra_spacecraft="", third_bodies=True):
    from sim.jobs.run import run

    text = SCENARIO.read_text()
    if not third_bodies:
        text = text.replace('third_body = ["sun", "moon"]\n', "")
    if extra_spacecraft:
        text = text.replace("[spacecraft]\n", "[spacecraft]\n" + extra_spacecraft + "\n")
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    summary = run(path, tmp_path / name, years=days / 365.25, progress=False)
    samples = pd.read_parquet(tmp_path / name / "samples.parquet")
    manoeuvres = pd.read_parquet(tmp_path / name / "manoeuvres.parquet")
    return summary, samples, manoeuvres


def _nominal_ltan_dev_s(samples):
    t_s = samples["t_ns"].to_numpy() / 1e9
    lt = samples["ltan_s"].to_numpy()
    return np.mod(lt - 10.5 * 3600.0 + 43200.0, DAY_S) - 43200.0, t_s


@pytest.mark.slow
def test_sso_microsat_holds_its_mean_solar_ltan(tmp_path):
    """120 days of the bundled scenario (the old first-order inclination drifted -239 s a year, -79 s in
    120 days; the Sun's tilt of the orbit adds a drift growing as t^2): the slot is the secular-theory SSO
    with the Sun and the Moon, the recorded mean-solar LTAN stays in the 60 s window and the ``ltan_s``
    column is the policy's ``ltan_s`` plus the nominal LTAN."""
    from sim.jobs.assemble import build_setup
    from sim.jobs.run import load_run_scenario

    scenario = load_run_scenario(SCENARIO)
    nominal = build_setup(scenario).fleet.nominal_mean[0]
    earth = E.with_zonals(4)
    i_secular = sun_synchronous_inclination_secular_rad(nominal[0], None, earth, third_body=("sun", "moon"),
                                                        epoch=scenario.epoch, ltan_h=10.5)
    assert nominal[3] == pytest.approx(i_secular, abs=1e-12), "sun-synchronous shells: inclination of the run's theory"
    _, samples, _ = _run_scenario(tmp_path, "sso", 120.0)
    dev, _ = _nominal_ltan_dev_s(samples)
    assert np.max(np.abs(dev)) <= 60.0
    np.testing.assert_allclose(dev, samples["dev_ltan_s"].to_numpy(), atol=ONE_MS)


@pytest.mark.slow
def test_ltan_window_held_by_inclination_trims(tmp_path):
    """(The scenario without the Sun and Moon, so that the inclination error is the bias alone.) An
    injection bias of -0.035 deg in inclination makes the node fall behind the mean Sun by ~380 s a
    year (d raan_dot / d i = n_sun tan i); over 80 days (-83 s uncontrolled) the policy holds the 60 s
    window, and it does so with inclination trims: its normal delta-v is within 1.5 times v |di| of the
    inclination error it had to undo (a direct RAAN correction costs v sin i d raan, 33 m/s per 60 s)."""
    _, samples, man = _run_scenario(tmp_path, "biased", 80.0, "injection_bias_i_deg = -0.035", third_bodies=False)
    dev, _ = _nominal_ltan_dev_s(samples)
    assert np.max(np.abs(dev)) <= 60.0
    np.testing.assert_allclose(dev, samples["dev_ltan_s"].to_numpy(), atol=ONE_MS)
    first = samples.iloc[0]
    earth = E.with_zonals(4)
    i_sso = sun_synchronous_inclination_secular_rad(float(first["mean_a_m"]), None, earth)
    v = np.sqrt(earth.mu_m3ps2 / first["mean_a_m"])
    normal_dv = float(np.sum(np.abs(man["dv_n_mps"])))
    assert 0.0 < normal_dv <= 1.5 * v * abs(float(first["mean_i_rad"]) - i_sso)
