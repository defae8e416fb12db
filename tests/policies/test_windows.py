"""The keeping planner's J2 model and every window of the absolute policy against analytic optima.

(1) The planner's impulse response with the secular J2 coupling (:meth:`policies.keeping.model.Grid.response`)
against the run's mean-element propagator: an impulse applied to mean elements by Gauss's equations, both
orbits propagated, the tracked differences compared. (2) The free drift's J2 terms likewise. (3) The
ground-track offset kernel against the geometry of two Earth-fixed tracks. (4) Short runs of one satellite
(mean path) for each window: the e-window (a tangential pair at the argument of latitude of the e error,
``|dv| = (v/2) |de|``), the i-window (one normal burn at the node, ``v |di|``), the RAAN window with and
without an i window (removing the inclination error that drives the node: ``v |di|`` once, not node pushes
of ``v sin i |d raan|`` again and again), the LTAN window against the mean Sun and the ground-track tube.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from policies.keeping.model import Grid, J2Coupling, free_drift, ground_track_offset_m
from sim.core.constants import EarthModel
from sim.kernels.mean_elements import secular_rates
from sim.propagation.mean import propagate_mean

E = EarthModel()
MU = E.mu_m3ps2
DAY_S = 86400.0
ONE_PERCENT = 0.01
TWO_PERCENT = 0.02
ONE_CM = 1e-2
ONE_MM = 1e-3
ONE_NRAD = 1e-9


def _gauss_jump(ref: np.ndarray, u_rad: float, dv_rtn_mps) -> np.ndarray:
    """Mean elements after an impulse on a circular orbit at argument of latitude u (Gauss, first order):
    ``da = 2 a dv_t / v``, ``de = (2 cos u dv_t + sin u dv_r, 2 sin u dv_t - cos u dv_r) / v``,
    ``di = cos u dv_n / v``, ``d raan = sin u dv_n / (v sin i)``, ``d alpha = -2 dv_r / v - cos i d raan``."""
    a, i = ref[0], ref[3]
    v = np.sqrt(MU / a)
    dr, dt, dn = dv_rtn_mps
    cu, su = np.cos(u_rad), np.sin(u_rad)
    out = ref.copy()
    out[0] += 2 * a * dt / v
    out[1] += (2 * cu * dt + su * dr) / v
    out[2] += (2 * su * dt - cu * dr) / v
    out[3] += cu * dn / v
    draan = su * dn / (v * np.sin(i))
    out[4] += draan
    out[5] += -2 * dr / v - np.cos(i) * draan
    return out


def _tracked(sat: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Tracked outputs (along, da, dex, dey, di, draan) of mean elements (..., 6) against references."""
    d = sat - ref
    return np.stack([ref[..., 0] * (d[..., 5] + np.cos(ref[..., 3]) * d[..., 4]), d[..., 0], d[..., 1], d[..., 2],
                     d[..., 3], d[..., 4]], axis=-1)


@pytest.mark.parametrize("i_deg", [40.0, 97.4])
def test_j2_response_against_mean_propagation(i_deg):
    """Unit-direction impulses at each of four slots; checks out to 32 days. The Keplerian response misses
    the J2 coupling (the node turned by an inclination change, the phase by da and di, the e-vector
    rotation); the coupled one matches the propagated differences to 1 % of that coupling (first-order J2
    against the run's theory with J2^2 terms; the impulses are small enough for the model's linearity)."""
    a0, i0 = E.re_m + 520e3, np.deg2rad(i_deg)
    ref0 = np.array([a0, 0.0, 0.0, i0, 0.3, 0.0])
    lam0 = np.sqrt(MU / a0**3)
    rates = secular_rates(ref0, E)
    scale = lam0 / (rates[5] + np.cos(i0) * rates[4])
    kw = {"r0_m": a0, "mu_m3ps2": MU, "i_ref_rad": i0, "period_s": 2 * np.pi / lam0, "slots_per_orbit": 4,
          "window_orbits": 1, "max_orbits": 512}
    coupled = Grid(**kw, earth=E, time_scale=scale)
    kepler = Grid(**kw).response(("r", "t", "n"))
    g = coupled.response(("r", "t", "n"))
    t_real = coupled.check_times_s * scale
    sizes = np.array([0.01, 0.01, 0.1])  # m/s per component (radial, tangential, normal)
    for j, t_slot in enumerate(coupled.slot_times_s * scale):
        ref_at_slot = propagate_mean(ref0, [0.0, t_slot], E).elements[0, -1]
        for c in range(3):
            dv = np.zeros(3)
            dv[c] = sizes[c]
            sat0 = _gauss_jump(ref_at_slot, float(coupled.slot_u_rad[j]), dv)
            later = t_real > t_slot
            sat = propagate_mean(sat0, t_real[later], E, t0_s=t_slot).elements[0]
            ref = propagate_mean(ref_at_slot, t_real[later], E, t0_s=t_slot).elements[0]
            truth = _tracked(sat, ref)
            model = g[later, :, j, c] * sizes[c]
            j2_part = model - kepler[later, :, j, c] * sizes[c]
            floor = np.array([ONE_CM, ONE_CM, ONE_MM / a0, ONE_MM / a0, ONE_MM / a0, ONE_MM / a0])  # m, -, rad
            tol = ONE_PERCENT * np.max(np.abs(j2_part), axis=0) + floor
            err = np.max(np.abs(model - truth), axis=0)
            assert np.all(err < tol), f"slot {j} component {c}: error {err} against {tol}"
            if c == 2 and abs(np.cos(coupled.slot_u_rad[j])) > 0.5:  # di: the node coupling Kepler lacks
                assert np.max(np.abs(kepler[later, 5, j, c] * sizes[c] - truth[:, 5])) > 30 * tol[5]


def test_free_drift_turns_the_e_vector_and_the_node():
    """A satellite with an e-vector and an inclination offset, no burns, no drag: the free drift (with the
    J2 coupling and the secular rate differences) against the propagated mean elements over 20 days."""
    from policies.keeping.model import deviation_state, j2_rate_differences

    a0, i0 = E.re_m + 550e3, np.deg2rad(53.0)
    ref0 = np.array([[a0, 0.0, 0.0, i0, 0.0, 0.0]])
    sat0 = ref0 + [[0.0, 2e-4, -1e-4, 2e-4, 0.0, 0.0]]
    lam0 = np.sqrt(MU / a0**3)
    t = np.linspace(0.0, 20 * DAY_S, 41)
    rates = secular_rates(ref0, E)[0]
    tau = t * lam0 / (rates[5] + np.cos(i0) * rates[4])  # model time of the same reference phases
    truth = _tracked(propagate_mean(sat0, t, E).elements[0], propagate_mean(ref0, t, E).elements[0])
    x = deviation_state(sat0, ref0, a0, MU)
    d_udot, d_raandot = j2_rate_differences(sat0, ref0, E)
    coupling = J2Coupling.at(ref0[:, 0], ref0[:, 3], E)
    free = free_drift(a0, MU, i0, tau, x, np.zeros(1), d_udot, d_raandot, np.zeros(1), coupling=coupling)[0]
    plain = free_drift(a0, MU, i0, tau, x, np.zeros(1), d_udot, d_raandot, np.zeros(1))[0]
    de_err = np.hypot(*(free[:, 2:4] - truth[:, 2:4]).T)
    assert np.max(de_err) < TWO_PERCENT * np.hypot(2e-4, 1e-4)  # the rotation (~60 deg) is followed
    assert np.max(np.hypot(*(plain[:, 2:4] - truth[:, 2:4]).T)) > 0.5 * np.hypot(2e-4, 1e-4)  # and needed
    np.testing.assert_allclose(free[:, 5], truth[:, 5], rtol=0, atol=ONE_PERCENT * np.max(np.abs(truth[:, 5])))


def _track_point(elements: np.ndarray, t_s: float, u_rad: float) -> np.ndarray:
    """Earth-fixed unit vector of the sub-satellite point of a circular orbit (a, ., ., i, raan, .) at
    argument of latitude u, the Earth turned by omega_E t."""
    i, raan = elements[3], elements[4] - E.rotation_radps * t_s
    cu, su = np.cos(u_rad), np.sin(u_rad)
    return np.array([np.cos(raan) * cu - np.sin(raan) * np.cos(i) * su,
                     np.sin(raan) * cu + np.cos(raan) * np.cos(i) * su, np.sin(i) * su])


@pytest.mark.parametrize("i_deg", [53.0, 97.44])
def test_ground_track_offset_against_the_two_tracks(i_deg):
    """The first-order cross-track distance against the great-circle distance from the satellite's ground
    track point to the nearest point of the reference's Earth-fixed track (dense search), for plane and
    phase offsets of tens of metres to a kilometre, at twelve latitudes."""
    a0, i0 = E.re_m + 514e3, np.deg2rad(i_deg)
    n = np.sqrt(MU / a0**3)
    ref = np.array([a0, 0.0, 0.0, i0, 0.2, 0.0])
    rng = np.random.default_rng(5)
    for _ in range(4):
        di, draan, along = rng.normal(size=3) * [3e-5, 3e-5, 1000.0]
        sat = ref + [0.0, 0.0, 0.0, di, draan, 0.0]
        for u in np.linspace(0.0, 2 * np.pi, 12, endpoint=False):
            # the satellite's mean latitude is ahead of the reference's by d lambda - cos i d raan at equal time
            t = u / n
            dlam = along / a0
            p = _track_point(sat, t, u + dlam - np.cos(i0) * draan)
            uu = u + np.linspace(-0.01, 0.01, 20001)
            tt = uu / n
            track = np.stack([_track_point(ref, ti, ui) for ti, ui in zip(tt[::50], uu[::50], strict=True)])
            k = int(np.argmax(track @ p)) * 50
            fine = np.stack([_track_point(ref, ti, ui) for ti, ui in
                             zip(tt[max(k - 60, 0):k + 60], uu[max(k - 60, 0):k + 60], strict=True)])
            q = fine[int(np.argmax(fine @ p))]
            h = np.cross(q, _track_point(ref, tt[k] + 1.0, uu[k] + n * 1.0) - q)  # the track's local normal
            dist = E.re_m * np.arcsin(np.clip(np.dot(p, h / np.linalg.norm(h)), -1, 1))
            model = float(ground_track_offset_m(along, di, draan, a0, i0, n, [u], E)[0])
            assert abs(model - dist) < ONE_PERCENT * abs(dist) + 0.5, (u, model, dist)  # 0.5 m: the search's grid


def test_reference_e_vector_turns_like_the_mean_propagator():
    """A nominal slot whose e-vector is not frozen (TerraSAR-X's J3-frozen e under J2 alone; an offset
    e-vector with J2..J4): the reference's e-vector follows the mean propagator's over a year (it turns about
    the frozen point instead of drifting off in a straight line)."""
    from policies.keeping.absolute import reference_mean

    nominal = np.array([[6883506.98, 0.0, 1.0747e-3, np.deg2rad(97.4285), 0.186, 0.0],
                        [E.re_m + 550e3, 2e-4, -1e-4, np.deg2rad(53.0), 0.0, 0.0]])
    t = np.array([30.0, 100.0, 365.0]) * DAY_S
    for earth in (E, E.with_zonals(4)):
        truth = propagate_mean(nominal, t, earth).elements[:, :, 1:3]
        ref = np.stack([reference_mean(nominal, ts, earth)[:, 1:3] for ts in t], axis=1)
        assert np.max(np.abs(ref - truth)) < 1e-7  # against |e| ~ 1e-3: the straight line is off by ~6e-3 in a year


# ---------------------------------------------------------------------------------------------- the windows

SINGLE = """
[scenario]
name = "window"
epoch_utc = "2026-01-01T00:00:00Z"
duration_days = {days}
seed = 1
[force_model]
j2 = true
drag = {drag}
atmosphere = "exponential"
rho0_kgpm3 = 6.967e-13
h0_km = 500.0
scale_height_km = 63.822
[spacecraft]
mass_kg = 260.0
drag_area_m2 = 2.6
cd = 2.2
isp_s = 220.0
propellant_kg = 20.0
{spacecraft}
[[satellites]]
id = "SAT"
elements = "mean"
altitude_km = 550.0
e = 0.0
i_deg = {i_deg}
raan_deg = 0.0
argp_deg = 0.0
mean_anomaly_deg = 0.0
[policy]
kind = "absolute"
check_interval_s = 21600.0
[policy.absolute]
{policy}
[output]
sample_step_s = 1800.0
"""
A0_M = E.re_m + 550e3
V0_MPS = float(np.sqrt(MU / A0_M))


def _run(tmp_path, name, text):
    from sim.jobs.run import run

    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    summary = run(path, tmp_path / name, progress=False)
    return (summary["satellites"][0], pd.read_parquet(tmp_path / name / "samples.parquet"),
            pd.read_parquet(tmp_path / name / "manoeuvres.parquet"))


def _burn_latitudes_rad(samples, man):
    """The satellite's mean argument of latitude at each burn (interpolated between samples)."""
    t = samples["t_ns"].to_numpy() / 1e9
    alpha = np.unwrap(samples["mean_alpha_rad"].to_numpy())
    return np.mod(np.interp(man["t_ns"].to_numpy() / 1e9, t, alpha), 2 * np.pi)


def _single(days, *, i_deg=53.0, drag="false", spacecraft="", policy=""):
    return SINGLE.format(days=days, i_deg=i_deg, drag=drag, spacecraft=spacecraft, policy=policy)


def test_e_window_is_a_tangential_pair_at_the_argument_of_the_error(tmp_path):
    """An e-vector error of 1e-4 at 90 deg (critical inclination: the perigee does not turn) in a 2e-5
    window: the optimum is a tangential pair half an orbit apart, retrograde where the error vector points
    (u = 90 deg) and prograde opposite, each ``v |de_removed| / 4``: in all ``(v/2) |de_removed|``, with
    ``|de_removed|`` between ``|de| - sqrt(2) w`` (to the window's corner) and ``|de|``; the drag make-up
    (drag on, so that the along-track horizon is the parabolic cycle) is added to the prograde half."""
    de, w = 1e-4, 2e-5
    sat, samples, man = _run(tmp_path, "e", _single(
        3.0, i_deg=63.4349, drag="true", spacecraft=f"injection_bias_e = {de}\ninjection_bias_e_angle_deg = 90.0",
        policy=f"along_track_box_km = 10.0\necc_window = {w}\nslots_per_orbit = 12"))
    assert len(man) >= 2
    assert np.all(man["dv_n_mps"] == 0.0)
    total = float(np.sum(np.abs(man["dv_t_mps"])))
    assert 0.5 * V0_MPS * (de - np.sqrt(2) * w) <= total <= 0.5 * V0_MPS * de + sat["drag_dv_mps"]
    dv = man["dv_t_mps"].to_numpy()
    big = np.abs(dv) > 0.2 * np.max(np.abs(dv))
    assert np.count_nonzero(big) == 2
    u = _burn_latitudes_rad(samples, man)
    off = np.deg2rad(16.0)  # the slots are 30 deg apart
    retro, pro = big & (dv < 0), big & (dv > 0)
    assert np.all(np.abs(np.angle(np.exp(1j * (u[retro] - np.pi / 2)))) < off)
    assert np.all(np.abs(np.angle(np.exp(1j * (u[pro] + np.pi / 2)))) < off)
    assert abs(np.diff(man["t_ns"].to_numpy()[big])[0] / 1e9 * np.sqrt(MU / A0_M**3) - np.pi) < off
    after = samples["t_ns"] > man["t_ns"].to_numpy()[big][-1] + 2 * 5700e9
    assert np.max(np.abs(samples.loc[after, ["dev_ex_dev", "dev_ey_dev"]].to_numpy())) <= 1.05 * w


def test_i_window_is_one_normal_burn_at_the_node(tmp_path):
    """An inclination error of 0.01 deg in a 0.002 deg window: one normal burn at a node (``|cos u| = 1``)
    of ``v |di_removed|``, ``|di| - w <= |di_removed| <= |di|``."""
    di, w = np.deg2rad(0.01), np.deg2rad(0.002)
    sat, samples, man = _run(tmp_path, "i", _single(
        2.0, spacecraft="injection_bias_i_deg = 0.01", policy="along_track_box_km = 10.0\nincl_window_deg = 0.002"))
    normal = float(np.sum(np.abs(man["dv_n_mps"])))
    assert V0_MPS * (di - w) <= normal <= V0_MPS * di * (1 + ONE_PERCENT)
    big = np.abs(man["dv_n_mps"].to_numpy()) > 0.05 * np.max(np.abs(man["dv_n_mps"]))
    assert np.count_nonzero(big) <= 2  # one burn (split over the two nodes of the window at most)
    u = _burn_latitudes_rad(samples, man)
    assert np.all(np.abs(np.cos(u[big])) > np.cos(np.deg2rad(3.0)))
    assert abs(samples["dev_i_dev_rad"].iloc[-1]) <= w


@pytest.mark.parametrize("with_i_window", [False, True])
def test_raan_window_is_held_by_removing_the_inclination_error(tmp_path, with_i_window):
    """A common +0.04 deg inclination error moves the node by ``(d raan_dot / d i) di`` = 0.0037 deg/day at
    53 deg; a 0.05 deg RAAN window (with a loose along-track box so that the node binds first) is held by
    one inclination change of ``v |di|`` at the nodes, not by pushing the node back (``v sin i |d raan|`` per
    push, 11 m/s per window crossing); with an i window as well, the i window binds at once and the node
    never needs a push. Drag on: the total is within 1.2 x (v |di| + the drag make-up)."""
    di = np.deg2rad(0.04)
    policy = "along_track_box_km = 50.0\nraan_window_deg = 0.05\nmax_dv_per_burn_mps = 4.0"
    if with_i_window:
        policy += "\nincl_window_deg = 0.005"
    sat, samples, man = _run(tmp_path, f"raan{int(with_i_window)}", _single(
        16.0, drag="true", spacecraft="injection_bias_i_deg = 0.04", policy=policy))
    normal = float(np.sum(np.abs(man["dv_n_mps"])))
    removed = di - (np.deg2rad(0.005) if with_i_window else 0.0)
    assert 0.8 * V0_MPS * removed <= normal <= 1.05 * V0_MPS * di
    assert sat["dv_total_mps"] <= 1.2 * (V0_MPS * di + sat["drag_dv_mps"])
    assert sat["time_in_box_fraction"] == 1.0
    assert np.max(np.abs(samples["dev_raan_dev_rad"])) <= np.deg2rad(0.05)
    u = _burn_latitudes_rad(samples, man)
    big = np.abs(man["dv_n_mps"].to_numpy()) > 0.05 * np.max(np.abs(man["dv_n_mps"]))
    assert np.all(np.abs(np.cos(u[big])) > np.cos(np.deg2rad(3.0)))  # inclination burns, not node pushes


def test_along_track_box_alone_makes_no_normal_burns(tmp_path):
    """The control of the RAAN-window case: the same inclination error with the along-track box alone is held
    by tangential burns (the phase drift it causes is cancelled by a small offset in a), no normal burn."""
    sat, samples, man = _run(tmp_path, "along", _single(
        16.0, drag="true", spacecraft="injection_bias_i_deg = 0.04", policy="along_track_box_km = 50.0"))
    assert len(man) > 0 and np.all(man["dv_n_mps"] == 0.0)
    assert sat["time_in_box_fraction"] == 1.0


def test_ltan_window_is_held_against_the_mean_sun_by_an_inclination_trim(tmp_path):
    """The bundled sun-synchronous microsatellite without the Sun and Moon, a -0.01 deg inclination bias
    (its node falls behind the mean Sun by ``n_sun tan i |di|``, 0.3 s of local time a day) and a 2 s LTAN
    window: the local time measured against the mean Sun stays in the window and the normal delta-v is one
    inclination trim, ``v |di|`` (a direct node correction would cost ``v sin i`` per radian of node,
    0.55 m/s per second of local time, again at every crossing)."""
    from pathlib import Path

    from constellations.sso import local_time_of_ascending_node_s

    text = (Path(__file__).resolve().parents[2] / "constellations" / "scenarios" / "sso_microsat.toml").read_text()
    text = text.replace('third_body = ["sun", "moon"]\n', "").replace("injection_sigma_a_m = 50.0\n", "")
    text = text.replace("injection_sigma_i_deg = 0.002\n", "injection_bias_i_deg = -0.01\n")
    text = text.replace("ltan_window_s = 60.0", "ltan_window_s = 2.0").replace("duration_days = 365.0",
                                                                               "duration_days = 10.0")
    sat, samples, man = _run(tmp_path, "ltan", text)
    lt0 = local_time_of_ascending_node_s(float(samples["mean_raan_rad"].iloc[0]), np.datetime64("2026-03-01"), 0.0)
    dev = np.mod(samples["ltan_s"].to_numpy() - lt0 + 43200.0, DAY_S) - 43200.0
    assert np.max(np.abs(dev)) <= 2.0
    assert np.min(dev) < -1.0  # the window was reached: the trim was needed
    a = float(samples["mean_a_m"].iloc[0])
    di = np.deg2rad(0.01)
    normal = float(np.sum(np.abs(man["dv_n_mps"])))
    assert 0.7 * np.sqrt(MU / a) * di <= normal <= 1.1 * np.sqrt(MU / a) * di


TSX = """
[scenario]
name = "tsx"
epoch_utc = "2026-01-01T00:00:00Z"
duration_days = 4.0
seed = 1
[force_model]
j2 = true
drag = true
atmosphere = "vallado"
[spacecraft]
mass_kg = 1340.0
drag_area_m2 = 3.5
cd = 2.3
propellant_kg = 80.0
isp_s = 220.0
injection_bias_i_deg = {bias}
[[satellites]]
id = "TSX"
elements = "mean"
element_set = "nonsingular"
a_km = 6883.506986154386
ex = 0.0
ey = 0.0010747097402406438
i_deg = 97.42854239138687
raan_deg = 10.660534099999563
u_deg = -0.12315256980730008
[policy]
kind = "absolute"
check_interval_s = 43200.0
[policy.absolute]
ground_track_tube_m = 250.0
along_track_box_km = 3.0
[output]
sample_step_s = 600.0
"""


def test_ground_track_tube_holds_the_whole_orbit(tmp_path):
    """A TerraSAR-X-like repeat orbit with a 0.003 deg inclination error: at the node the ground track is on
    the reference's (no node error yet), but at the highest latitudes it is ``Re |di|`` = 334 m off, outside
    the 250 m tube. The tube at every latitude sees it, the plan removes the error with a normal burn at a node
    (``v |di|`` at most, at least down to the tube's plane share), and afterwards the largest cross-track
    distance over the orbit (the recorded column, an independent recomputation from the samples' mean
    elements agreeing) stays in the tube."""
    from policies.keeping.absolute import reference_mean
    from sim.jobs.assemble import build_setup
    from sim.jobs.run import load_run_scenario

    sat, samples, man = _run(tmp_path, "tsx", TSX.format(bias=0.003))
    a = 6883506.986154386
    v, di = np.sqrt(MU / a), np.deg2rad(0.003)
    first = samples.iloc[0]
    assert first["dev_ground_track_dev_m"] > 250.0 and abs(first["dev_along_track_dev_m"]) < 1.0
    # the inclination removed at the nodes, at least down to the tube, at most all of it, and a node offset
    # of up to the tube's plane share (the planner uses the whole plane window over the plane horizon)
    normal = float(np.sum(np.abs(man["dv_n_mps"])))
    assert v * (di - 250.0 / E.re_m) <= normal <= v * di + 2 * v * 70.0 / E.re_m
    u = _burn_latitudes_rad(samples, man)
    dvn = man["dv_n_mps"].to_numpy()
    node_burns = np.abs(np.cos(u)) > np.cos(np.deg2rad(3.0))
    assert np.sum(np.abs(dvn[node_burns])) >= v * (di - 250.0 / E.re_m)
    after = samples["t_ns"] > man["t_ns"].to_numpy()[np.abs(dvn) > 0.05 * np.max(np.abs(dvn))][-1] + 2 * 5700e9
    assert np.max(samples.loc[after, "dev_ground_track_dev_m"]) <= 250.0
    assert np.all(samples["dev_ground_track_rms_m"] <= samples["dev_ground_track_dev_m"] + 1e-9)
    # the recorded column against the kernel applied to the recorded mean elements, over a fine latitude grid
    path = tmp_path / "tsx.toml"
    nominal = build_setup(load_run_scenario(path)).fleet.nominal_mean
    t_s = samples["t_ns"].to_numpy() / 1e9
    ref = np.concatenate([reference_mean(nominal, t, E) for t in t_s])
    mean = samples[["mean_a_m", "mean_ex", "mean_ey", "mean_i_rad", "mean_raan_rad", "mean_alpha_rad"]].to_numpy()
    d = np.mod(mean - ref + np.pi, 2 * np.pi) - np.pi
    along = ref[:, 0] * (d[:, 5] + np.cos(ref[:, 3]) * d[:, 4])
    n = np.sqrt(MU / ref[:, 0] ** 3)
    cross = ground_track_offset_m(along, mean[:, 3] - ref[:, 3], d[:, 4], ref[:, 0], ref[:, 3], n,
                                  np.linspace(0.0, np.pi, 360), E)
    np.testing.assert_allclose(samples["dev_ground_track_dev_m"], np.max(np.abs(cross), axis=1), rtol=2e-3, atol=0.1)


def test_node_calibration_finds_an_unmodelled_node_rate():
    """The node-rate calibration of the absolute policy: a node that drifts 5e-13 rad/s faster than the model
    says (J2 alone: the secular theory against the flown field at TerraSAR-X's orbit), observed every 12 h with
    1e-8 rad of noise, is estimated to 5 % after four averaging times; an interval with a normal burn is skipped."""
    from policies.base import PolicyContext, make_policy
    from policies.keeping.absolute import NODE_CALIBRATION_S

    nominal = np.array([[A0_M, 0.0, 0.0, np.deg2rad(97.4), 0.0, 0.0]])
    ctx = PolicyContext(earth=E, epoch=np.datetime64("2026-01-01", "ns"), check_interval_s=43200.0, seed=0,
                        ids=("S",), group=np.zeros(1), slot=np.arange(1), nominal_mean=nominal)
    policy = make_policy("absolute", {"raan_window_deg": 0.001}, ctx)
    rng = np.random.default_rng(2)
    bias, model = 5e-13, 2e-12
    idx = np.array([0])
    t = np.arange(0.0, 4 * NODE_CALIBRATION_S, 43200.0)
    est = 0.0
    for k, ts in enumerate(t):
        if k == 20:  # a normal burn (it moves the node by 1e-5 rad) before this check: the interval is skipped
            policy._normal_burn_ns[0] = int((ts - 100.0) * 1e9)
        jump = 1e-5 if k >= 20 else 0.0
        node = (model + bias) * ts + jump + rng.normal() * 1e-8
        est = float(policy._calibrate_node(ts, idx, np.array([node]), np.array([model]))[0])
    assert est == pytest.approx(bias, rel=0.05)
