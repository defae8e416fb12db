"""Absolute station keeping (:class:`policies.keeping.AbsolutePolicy`): every box against its analytic optimum.

Short runs of one satellite: the along-track box with drag (time in box, cost against the drag floor, the
parabolic cadence, the logged fallback of an infeasible box); then (mean path, no drag unless said) each box
of the plane and the e-vector: the e box (a tangential pair at the argument of latitude of the e error,
``|dv| = (v/2) |de|``), the i box (one normal burn at the node, ``v |di|``), the RAAN box with and without an
i box (removing the inclination error that drives the node: ``v |di|`` once, not node pushes of
``v sin i |d raan|`` again and again), the LTAN box against the mean Sun and the ground-track box (the
``ground_track_tube_m`` key); the reference's e-vector against the mean propagator, and the planner's
node-rate calibration.
"""

from __future__ import annotations

import numpy as np
import pytest

from policies.keeping.model import ground_track_offset_m
from sim.core.constants import EarthModel
from sim.propagation.mean import propagate_mean
from tests.policies.scenarios import boxed, one_satellite, run_tables
from tests.tolerances import ONE_PERCENT

E = EarthModel()
MU = E.mu_m3ps2
DAY_S = 86400.0
BOX_M = 5000.0


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    return run_tables(tmp_path_factory.mktemp("keep"), boxed(60.0, BOX_M / 1e3))


def test_absolute_keeps_the_box_after_acquisition(single):
    summary, samples, _m, _e = single
    sat = summary["satellites"][0]
    assert sat["time_in_box_fraction"] == 1.0
    assert np.abs(samples["dev_along_track_m"]).max() <= BOX_M


def test_absolute_spends_close_to_the_drag_floor(single):
    sat = single[0]["satellites"][0]
    assert sat["drag_dv_mps"] > 0.5
    assert sat["dv_total_mps"] <= 1.05 * sat["drag_dv_mps"]
    # and it does not keep for free: at least 90 % of the drag impulse is made up
    assert sat["dv_total_mps"] >= 0.9 * sat["drag_dv_mps"]


def test_absolute_cadence_is_the_parabolic_cycle(single):
    """T = sqrt(32 W / (3 n |a_dot|)) with a_dot the measured mean decay rate between burns."""
    _s, samples, man, _e = single
    a = samples["mean_a_m"].to_numpy()
    t = samples["t_ns"].to_numpy() / 1e9
    da, dt = np.diff(a), np.diff(t)
    natural = da < 0
    a_dot = np.sum(da[natural]) / np.sum(dt[natural])
    n = np.sqrt(MU / np.mean(a) ** 3)
    cycle = np.sqrt(32 * BOX_M / (3 * n * abs(a_dot)))
    burns = np.sort(man["t_ns"].to_numpy()) / 1e9
    spacing = np.diff(burns)
    assert len(burns) >= 10
    assert np.mean(spacing) == pytest.approx(cycle, rel=0.10)


def test_infeasible_box_falls_back_with_an_event(tmp_path):
    """A burn limit far too small for the box makes every plan infeasible: logged fallback, no crash."""
    extra = "max_dv_per_burn_mps = 1e-5"
    summary, _s, man, events = run_tables(tmp_path, boxed(12.0, 2.0, extra), "inf")
    assert (events["kind"] == "plan_fallback").any()
    assert (man["kind"] == "fallback").any()
    assert summary["satellites"][0]["n_manoeuvres"] > 0


def test_reference_e_vector_turns_like_the_mean_propagator():
    """A nominal slot whose e-vector is not frozen (TerraSAR-X's J3-frozen e under J2 alone; an offset
    e-vector with J2..J4): the reference's e-vector follows the mean propagator's over a year (it turns about
    the frozen point instead of drifting off in a straight line)."""
    from policies.keeping import reference_mean

    nominal = np.array([[6883506.98, 0.0, 1.0747e-3, np.deg2rad(97.4285), 0.186, 0.0],
                        [E.re_m + 550e3, 2e-4, -1e-4, np.deg2rad(53.0), 0.0, 0.0]])
    t = np.array([30.0, 100.0, 365.0]) * DAY_S
    for earth in (E, E.with_zonals(4)):
        truth = propagate_mean(nominal, t, earth).elements[:, :, 1:3]
        ref = np.stack([reference_mean(nominal, ts, earth)[:, 1:3] for ts in t], axis=1)
        assert np.max(np.abs(ref - truth)) < 1e-7  # against |e| ~ 1e-3: the straight line is off by ~6e-3 in a year


# ---------------------------------------------------------------------------------------------- the windows

A0_M = E.re_m + 550e3
V0_MPS = float(np.sqrt(MU / A0_M))


def _run(tmp_path, name, text):
    summary, samples, man, _events = run_tables(tmp_path, text, name)
    return summary["satellites"][0], samples, man


def _burn_latitudes_rad(samples, man):
    """The satellite's mean argument of latitude at each burn (interpolated between samples)."""
    t = samples["t_ns"].to_numpy() / 1e9
    alpha = np.unwrap(samples["mean_alpha_rad"].to_numpy())
    return np.mod(np.interp(man["t_ns"].to_numpy() / 1e9, t, alpha), 2 * np.pi)


def _single(days, *, i_deg=53.0, drag="false", spacecraft="", policy=""):
    return one_satellite(days, name="window", i_deg=i_deg, drag=drag, spacecraft=spacecraft, policy=policy)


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
    assert np.max(np.abs(samples.loc[after, ["dev_ex", "dev_ey"]].to_numpy())) <= 1.05 * w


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
    assert abs(samples["dev_i_rad"].iloc[-1]) <= w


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
    assert np.max(np.abs(samples["dev_raan_rad"])) <= np.deg2rad(0.05)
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

    from sim.kernels.sun import local_time_of_ascending_node_s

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
    from policies.keeping import reference_mean
    from sim.jobs.assemble import build_setup
    from sim.jobs.run import load_run_scenario

    sat, samples, man = _run(tmp_path, "tsx", TSX.format(bias=0.003))
    a = 6883506.986154386
    v, di = np.sqrt(MU / a), np.deg2rad(0.003)
    first = samples.iloc[0]
    assert first["dev_ground_track_m"] > 250.0 and abs(first["dev_along_track_m"]) < 1.0
    # the inclination removed at the nodes, at least down to the tube, at most all of it, and a node offset
    # of up to the tube's plane share (the planner uses the whole plane window over the plane horizon)
    normal = float(np.sum(np.abs(man["dv_n_mps"])))
    assert v * (di - 250.0 / E.re_m) <= normal <= v * di + 2 * v * 70.0 / E.re_m
    u = _burn_latitudes_rad(samples, man)
    dvn = man["dv_n_mps"].to_numpy()
    node_burns = np.abs(np.cos(u)) > np.cos(np.deg2rad(3.0))
    assert np.sum(np.abs(dvn[node_burns])) >= v * (di - 250.0 / E.re_m)
    after = samples["t_ns"] > man["t_ns"].to_numpy()[np.abs(dvn) > 0.05 * np.max(np.abs(dvn))][-1] + 2 * 5700e9
    assert np.max(samples.loc[after, "dev_ground_track_m"]) <= 250.0
    assert np.all(samples["dev_ground_track_rms_m"] <= samples["dev_ground_track_m"] + 1e-9)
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
    np.testing.assert_allclose(samples["dev_ground_track_m"], np.max(np.abs(cross), axis=1), rtol=2e-3, atol=0.1)


def test_node_calibration_finds_an_unmodelled_node_rate():
    """The node-rate calibration of the absolute policy: a node that drifts 5e-13 rad/s faster than the model
    says (J2 alone: the secular theory against the flown field at TerraSAR-X's orbit), observed every 12 h with
    1e-8 rad of noise, is estimated to 5 % after four averaging times; an interval with a normal burn is skipped."""
    from policies.base import PolicyContext, make_policy
    from policies.keeping import NODE_CALIBRATION_S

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
            policy.planner.normal_burn_ns[0] = int((ts - 100.0) * 1e9)
        jump = 1e-5 if k >= 20 else 0.0
        node = (model + bias) * ts + jump + rng.normal() * 1e-8
        est = float(policy.planner.calibrate_node(ts, idx, np.array([node]), np.array([model]))[0])
    assert est == pytest.approx(bias, rel=0.05)
