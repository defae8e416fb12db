"""Formation flying without control: the ROE model against numerical propagation, the uncontrolled
TanDEM-X helix losing its e/i separation, the formation table and its Rerun replay."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from constellations.formation import tandem_formation
from sim.core.constants import DAY_S, DEFAULT_EARTH, EarthModel
from sim.forces.atmosphere.factory import make_atmosphere
from sim.kernels.frames import relative_rtn
from sim.kernels.mean_elements import cartesian_to_mean, mean_to_cartesian
from sim.kernels.roe import min_rn_separation_m, propagate_roe_j2, roe_from_mean, roe_stm_j2, rtn_from_roe
from sim.propagation.fleet import ForceModel, propagate_states
from sim.record.formation import (
    MEAN_COLUMNS,
    STATE_COLUMNS,
    formation_table,
    orbit_min_rn_separation_m,
    pairs_from_scenario,
)
from tests.tolerances import ONE_M, ONE_MM

SCENARIO = "constellations/scenarios/tandem_x_uncontrolled.toml"


def _samples_from_states(t_s: np.ndarray, ids, states: np.ndarray, earth: EarthModel) -> pd.DataFrame:
    """A samples table (t_ns, sat_id, states, mean elements) from (n, k, 6) trajectories."""
    rows = []
    for sid, traj in zip(ids, states, strict=True):
        mean = cartesian_to_mean(traj, earth)
        df = pd.DataFrame(traj, columns=list(STATE_COLUMNS))
        df[list(MEAN_COLUMNS)] = mean
        df.insert(0, "sat_id", sid)
        df.insert(0, "t_ns", np.round(t_s * 1e9).astype(np.int64))
        rows.append(df)
    return pd.concat(rows, ignore_index=True)


# ------------------------------------------------------------------- sim.kernels.roe against the numerical model

@pytest.fixture(scope="module")
def propagated():
    """TSX/TDX helix (a de = 300 m, a di = 1 km) propagated 30 days with J2 and drag (Vallado table)."""
    earth = DEFAULT_EARTH
    f = tandem_formation()
    atmosphere = make_atmosphere({"model": "vallado"}, f.epoch, "test")
    t = np.arange(0.0, 30 * DAY_S + 1.0, 3 * 3600.0)
    traj = propagate_states(ForceModel(earth, atmosphere), mean_to_cartesian(f.elements_mean, earth), t,
                            mass_kg=f.mass_kg, cd_area_m2=f.drag_area_m2 * f.drag_coefficient)
    assert np.all(traj.status == 0)
    mc, md = (cartesian_to_mean(traj.state_eci[k], earth) for k in range(2))
    return t, mc, md, traj


def test_roe_prediction_matches_numerical_propagation_over_30_days(propagated):
    """The J2 STM from the initial mean ROE predicts de, di and da of the numerically propagated pair:
    de rotates by ~100 deg (J2), yet stays within 2 m of the prediction; di and da within a metre.
    (The residues are the chief-eccentricity and differential-drag terms the near-circular STM leaves out.)"""
    t, mc, md, _ = propagated
    a0 = mc[0, 0]
    measured = roe_from_mean(mc, md) * mc[:, :1]
    predicted = propagate_roe_j2(roe_from_mean(mc[0], md[0]), mc[0], t) * a0
    turned = np.rad2deg(np.arctan2(measured[-1, 3], measured[-1, 2]) - np.arctan2(measured[0, 3], measured[0, 2]))
    assert abs(turned) > 90.0  # the model is exercised: de has turned by more than a right angle
    assert np.max(np.hypot(*(measured[:, 2:4] - predicted[:, 2:4]).T)) < 2.0 * ONE_M
    assert np.max(np.hypot(*(measured[:, 4:6] - predicted[:, 4:6]).T)) < 1.5 * ONE_M
    assert np.max(np.abs(measured[:, 0] - predicted[:, 0])) < 0.3 * ONE_M


def test_along_track_drift_follows_the_measured_da(propagated):
    """dlambda drifts by hundreds of metres (differential drag makes da ~ -0.2 m); integrating the STM's
    coupling dlambda' = phi_10 da with the measured da reproduces it to a few metres."""
    t, mc, md, _ = propagated
    measured = roe_from_mean(mc, md) * mc[:, :1]
    coupling = roe_stm_j2(mc[0], [1.0])[0, 1, 0]  # per second
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (measured[1:, 0] + measured[:-1, 0]) * np.diff(t))])
    model = measured[0, 1] + coupling * integral
    assert abs(measured[-1, 1] - measured[0, 1]) > 100.0
    assert np.max(np.abs(measured[:, 1] - model)) < 10.0 * ONE_M


def test_rtn_map_of_the_mean_roe_matches_the_osculating_geometry(propagated):
    """The helix in the chief RTN frame: linear map of the mean ROE vs the exact osculating difference."""
    _, mc, md, traj = propagated
    exact = relative_rtn(traj.state_eci[0], traj.state_eci[1])[:, :3]
    linear = rtn_from_roe(roe_from_mean(mc, md), mc[:, 0], mc[:, 5])[:, :3]
    # short-period J2 terms and the chief eccentricity (1e-3 x 1 km) leave metre-level differences
    assert np.max(np.abs(exact - linear)) < 10.0 * ONE_M
    assert np.max(np.abs(exact[:, 2])) > 990.0  # the 1 km cross-track amplitude is there


# ------------------------------------------------------------------------- uncontrolled D'Amico case

@pytest.fixture(scope="module")
def uncontrolled(tmp_path_factory):
    from sim.jobs.run import run
    from sim.record.parquet import read_table

    out = tmp_path_factory.mktemp("tandem_x_uncontrolled")
    summary = run(SCENARIO, out, years=30.0 / 365.25, progress=False)
    return out, summary, read_table(out, "samples")


def test_uncontrolled_de_rotates_at_the_j2_rate_and_safety_is_lost(uncontrolled):
    """D'Amico & Montenbruck case (a = 6892.945 km, i = 97 deg, a de = 300 m parallel to a di = 1 km):
    de turns at ~ -3.5 deg/day, the e/i angle passes 90 deg after ~26 days and the minimum radial-normal
    separation falls from 300 m towards zero."""
    from sim.io.scenario.loader import load_scenario

    out, summary, samples = uncontrolled
    scenario = load_scenario(SCENARIO)
    (pair,) = pairs_from_scenario(scenario)
    table = formation_table(samples, [(pair["chief"], pair["deputy"])], DEFAULT_EARTH, pair["limit_m"])
    days = table["t_ns"].to_numpy() / (DAY_S * 1e9)
    angle = np.unwrap(np.arctan2(table["de_y_m"], table["de_x_m"]))
    rate = np.polyfit(days, np.rad2deg(angle), 1)[0]
    chief = samples[samples["sat_id"] == "TSX"].iloc[0]
    kappa_q = roe_stm_j2(np.array([chief["mean_a_m"], 0, 0, chief["mean_i_rad"], 0, 0]), [1.0])[0, 3, 2]
    assert -3.6 < rate < -3.45
    assert rate == pytest.approx(np.rad2deg(kappa_q) * DAY_S, rel=5e-3)
    ei = table["ei_angle_deg"].to_numpy()
    t90 = days[np.argmax(ei >= 90.0)]
    assert 24.0 < t90 < 27.0
    sep = table["rn_sep_m"].to_numpy()
    assert sep[0] == pytest.approx(300.0, abs=2.0)
    assert np.min(sep[np.abs(days - t90) < 0.5]) < 15.0
    assert np.all(table["rn_limit_m"] == 150.0)
    assert summary["totals"]["n_manoeuvres"] == 0


def test_replay_shows_the_helix_and_the_separation(uncontrolled, tmp_path):
    """The Rerun recording of the run holds the deputy's RTN helix, de/di and the separation with its limit."""
    from sim.io.scenario.loader import load_scenario
    from sim.record.parquet import read_table
    from sim.record.rerun import read_rrd, write_rrd

    out, _, samples = uncontrolled
    scenario = load_scenario(SCENARIO)
    first = samples[samples["t_ns"] <= 2 * DAY_S * 1e9]
    table = formation_table(first, [("TSX", "TDX")], DEFAULT_EARTH, 150.0)
    path = tmp_path / "run.rrd"
    write_rrd(path, first, read_table(out, "manoeuvres"), read_table(out, "events"),
              {"epoch_utc": scenario.epoch_utc, "name": scenario.name}, formation=table)
    back = read_rrd(path)
    rtn = back["formation_rtn"]
    assert len(rtn) > len(table)  # drawn densely between the samples (sim.record.rerun.dense) ...
    at_samples = table[["t_ns"]].merge(rtn, on="t_ns", how="left")
    np.testing.assert_allclose(at_samples[["r_m", "t_m", "n_m"]].to_numpy(),  # ... and through every sample
                               table[["r_rtn_r_m", "r_rtn_t_m", "r_rtn_n_m"]].to_numpy(), atol=1e-3 * 1000)
    # the helix: normal amplitude ~ a di = 1 km, radial ~ a de = 300 m
    assert 950.0 < np.max(np.abs(rtn["n_m"])) < 1010.0
    assert 250.0 < np.max(np.abs(rtn["r_m"])) < 310.0
    np.testing.assert_allclose(back["formation_de"]["y_m"].to_numpy(), table["de_y_m"].to_numpy(), rtol=1e-6)
    np.testing.assert_allclose(back["formation/rn_sep"]["rn_sep_m"].to_numpy(), table["rn_sep_m"].to_numpy(),
                               rtol=1e-6)
    assert np.all(back["formation/rn_limit"]["rn_limit_m"] == 150.0)
    origins = set(back["blueprint"]["space_origin"].dropna())
    assert {"formation/rtn", "formation/roe", "plots/formation"} <= origins


# ----------------------------------------------------------------------------------- the table kernels

@settings(max_examples=40, deadline=None)
@given(st.floats(0, 2e-4), st.floats(0, 2 * np.pi), st.floats(0, 2e-4), st.floats(0, 2 * np.pi))
def test_orbit_minimum_agrees_with_the_closed_form_for_zero_da(de, phi, di, theta):
    roe = np.array([0.0, 0.0, de * np.cos(phi), de * np.sin(phi), di * np.cos(theta), di * np.sin(theta)])
    a = 6892.945e3
    assert orbit_min_rn_separation_m(roe, a) == pytest.approx(min_rn_separation_m(roe, a), abs=ONE_MM, rel=1e-6)


def test_orbit_minimum_with_a_radial_offset():
    """da shifts the radial coordinate: for the parallel helix the minimum drops by about |a da|."""
    a = 6892.945e3
    roe = np.array([0.0, 0.0, 0.0, 300.0, 0.0, 1000.0]) / a
    base = float(orbit_min_rn_separation_m(roe, a))
    for da_m in (20.0, -20.0):
        shifted = float(orbit_min_rn_separation_m(roe + np.array([da_m / a, 0, 0, 0, 0, 0]), a))
        u = np.linspace(0, 2 * np.pi, 200001)
        brute = a * np.min(np.hypot(da_m / a - roe[3] * np.sin(u), roe[4] * np.sin(u) - roe[5] * np.cos(u)))
        assert shifted == pytest.approx(brute, abs=ONE_MM)
        assert base - 21.0 < shifted < base - 19.0
    batch = orbit_min_rn_separation_m(np.stack([roe, roe]), np.array([a, a]))
    assert batch.shape == (2,)


def test_formation_table_columns_and_targets():
    earth = DEFAULT_EARTH
    f = tandem_formation()
    t = np.array([0.0, 600.0])
    traj = propagate_states(ForceModel(earth, None), mean_to_cartesian(f.elements_mean, earth), t)
    samples = _samples_from_states(t, f.ids, traj.state_eci, earth)
    table = formation_table(samples, [{"chief": "TSX", "deputy": "TDX"}], earth, 150.0,
                            targets={("TSX", "TDX"): f.roe})
    from sim.record.rerun.recorder import FORMATION_COLUMNS

    assert set(FORMATION_COLUMNS) | {"rn_limit_m", "target_r_m", "target_t_m", "target_n_m"} <= set(table.columns)
    assert len(table) == 2 and list(table["t_ns"]) == [0, 600_000_000_000]
    np.testing.assert_allclose(table[["r_rtn_r_m", "r_rtn_t_m", "r_rtn_n_m"]].to_numpy(),
                               relative_rtn(traj.state_eci[0], traj.state_eci[1])[:, :3])
    assert table["de_y_m"].iloc[0] == pytest.approx(300.0, abs=ONE_MM)
    assert table["di_y_m"].iloc[0] == pytest.approx(1000.0, abs=ONE_MM)
    # the target position is the ROE map at the chief's mean latitude: the actual helix within metres
    err = table[["r_rtn_r_m", "r_rtn_t_m", "r_rtn_n_m"]].to_numpy() - table[["target_r_m", "target_t_m",
                                                                              "target_n_m"]].to_numpy()
    assert np.max(np.abs(err)) < 10.0 * ONE_M
    # without mean columns the table computes them (same answer)
    again = formation_table(samples[["t_ns", "sat_id", *STATE_COLUMNS]], [("TSX", "TDX")], earth)
    np.testing.assert_allclose(again["de_y_m"], table["de_y_m"], atol=1e-6)
    assert "rn_limit_m" not in again


def test_formation_table_misuse_raises():
    f = tandem_formation()
    traj = propagate_states(ForceModel(DEFAULT_EARTH, None), mean_to_cartesian(f.elements_mean, DEFAULT_EARTH),
                            np.array([0.0]))
    samples = _samples_from_states(np.array([0.0]), f.ids, traj.state_eci, DEFAULT_EARTH)
    with pytest.raises(ValueError, match="pairs: satellite 'XX'"):
        formation_table(samples, [("TSX", "XX")])
    with pytest.raises(ValueError, match="chief and deputy must differ"):
        formation_table(samples, [("TSX", "TSX")])
    with pytest.raises(ValueError, match="limit_m"):
        formation_table(samples, [("TSX", "TDX")], limit_m=-1.0)
    with pytest.raises(ValueError, match="samples: missing columns"):
        formation_table(samples.drop(columns=["x_m"]), [("TSX", "TDX")])
    with pytest.raises(ValueError, match="n_grid"):
        orbit_min_rn_separation_m(np.zeros(6), 7e6, n_grid=3)
