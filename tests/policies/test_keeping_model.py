"""The keeping planner's linear model with its J2 coupling (:mod:`policies.keeping.model`), and the seam between
the planner and its references.

(1) The planner's impulse response with the secular J2 coupling (:meth:`policies.keeping.model.Grid.response`)
against the run's mean-element propagator: an impulse applied to mean elements by Gauss's equations, both
orbits propagated, the tracked differences compared. (2) The free drift's J2 terms likewise, and its closed
form for the along-track output. (3) The ground-track offset kernel against the geometry of two Earth-fixed
tracks. (4) The planner against a reference given through the :class:`policies.keeping.KeepingReference`
protocol.
"""

from __future__ import annotations

import numpy as np
import pytest

from policies.keeping.model import Grid, J2Coupling, free_drift, ground_track_offset_m
from sim.core.constants import EarthModel
from sim.kernels.secular import secular_rates
from sim.propagation.mean import propagate_mean
from tests.tolerances import ONE_CM, ONE_MM, ONE_PERCENT, TWO_PERCENT

E = EarthModel()
MU = E.mu_m3ps2
DAY_S = 86400.0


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


def test_along_track_drift_closed_form_equals_the_full_free_drift():
    """The phase-free closed form of the along-track output (used to probe the whole shell) is the
    along-track output of the full free drift (transition + drag + J2 + plane terms)."""
    from policies.keeping.model import J2Coupling, along_track_drift, free_drift

    rng = np.random.default_rng(3)
    r0, i0, n = 6.928e6, 0.925, 40
    x = rng.normal(size=(n, 6)) * [100.0, 0.1, 0.1, 1e-5, 100.0, 0.1]
    drag = -rng.uniform(1e-7, 1e-6, n)
    d_udot, d_raandot = rng.normal(size=(2, n)) * 1e-9
    u_now = rng.uniform(0.0, 2 * np.pi, n)
    coupling = J2Coupling(*(rng.normal(size=(5, n)) * [[1e-12], [1e-6], [1e-12], [1e-6], [1e-6]]))
    plane = {"d_idot": rng.normal(size=n) * 1e-12, "coupling": coupling}
    period = 2 * np.pi * np.sqrt(r0**3 / MU)
    shared = 0.25 * period * np.arange(80)
    per_sat = shared[None, :] + rng.uniform(0.0, 1e4, (n, 1))
    for t in (shared, per_sat):
        for kw in ({}, plane):
            full = free_drift(r0, MU, i0, t, x, drag, d_udot, d_raandot, u_now, **kw)[..., 0]
            fast = along_track_drift(r0, MU, i0, t, x, drag, d_udot, d_raandot, kw.get("d_idot"),
                                     kw.get("coupling"))
            np.testing.assert_allclose(fast, full, rtol=0, atol=1e-6)  # 1 um on ~100 km


# ---------------------------------------------------------------------------------------------- planner <-> reference

class _GivenReference:
    """A :class:`policies.keeping.KeepingReference` that is whatever the test says: mean elements ``ref`` (n, 6)
    and a constant along-track drag ``drag_mps2``, no plane rates, no mean-Sun node; it counts its calls."""

    ltan = None

    def __init__(self, ref: np.ndarray, drag_mps2: float) -> None:
        self.ref, self.drag_mps2, self.calls = ref, drag_mps2, 0

    def mean(self, view):
        self.calls += 1
        return self.ref

    def drag_t_mps2(self, view, idx, mean):
        return np.full(len(idx), self.drag_mps2)

    def plane_drag_rates(self, view, idx, mean):
        return np.zeros(len(idx)), np.zeros(len(idx))


def _planner_and_view(along_m: float, drag_mps2: float):
    """A one-satellite planner (5 km along-track box) against a :class:`_GivenReference` the satellite is
    ``along_m`` ahead of, and the view it plans from."""
    from policies.base import PolicyContext
    from policies.keeping import AbsolutePolicy, KeepingBoxes, KeepingPlanner
    from policies.keeping.outputs import BoxedOutputs
    from sim.engine.fleet import Fleet, make_view

    a0 = E.re_m + 550e3
    mean = np.array([[a0, 0.0, 0.0, np.deg2rad(53.0), 0.3, 1.0]])
    ref = mean.copy()
    ref[0, 5] -= along_m / a0
    ctx = PolicyContext(earth=E, epoch=np.datetime64("2026-01-01", "ns"), check_interval_s=DAY_S, seed=0, ids=("S",),
                        group=np.zeros(1), slot=np.arange(1), nominal_mean=mean)
    settings = AbsolutePolicy.make_config({})
    reference = _GivenReference(ref, drag_mps2)
    planner = KeepingPlanner("test", reference, BoxedOutputs(KeepingBoxes(along_track_m=5000.0), 0.97,
                                                             settings.horizon_factor), settings, ctx)
    fleet = Fleet(ids=ctx.ids, state_eci=np.zeros((1, 6)) + 1.0, mass_kg=np.full(1, 100.0),
                  dry_mass_kg=np.full(1, 90.0), cd_area_m2=np.ones(1), isp_s=np.full(1, 200.0),
                  thrust_n=np.full(1, np.nan), group=np.zeros(1), slot=np.arange(1), nominal_mean=mean)
    return planner, reference, make_view(fleet, int(1000.0 * 1e9), ctx.epoch, E, fleet.state_eci, mean, mean)


def test_planner_needs_no_plan_on_its_reference():
    """The planner sees the satellites only against its reference: on it, with no forcing, nothing is due."""
    planner, reference, view = _planner_and_view(0.0, 0.0)
    assert planner.plan(view) == []
    assert reference.calls == 1 and planner.n_plans == 0


def test_planner_raises_a_satellite_at_the_front_of_its_box():
    """A satellite at the front edge of its box under drag (it drifts forwards) gets one prograde keeping plan
    from the reference's forcing alone, and is not planned again before its burns are done."""
    planner, _reference, view = _planner_and_view(4900.0, -2e-7)
    rows = planner.plan(view)
    assert planner.n_plans == 1 and planner.n_fallbacks == 0
    assert rows and all(r["kind"] == "keeping" and r["policy"] == "test" and r["sat_id"] == "S" for r in rows)
    assert sum(r["dv_t_mps"] for r in rows) > 0.0
    assert planner.busy_until_ns[0] > max(r["t_ns"] for r in rows)
    assert planner.plan(view) == []


def test_both_policies_share_the_planner_keys_and_differ_in_their_reference():
    """Each policy declares its own keys followed by the one tuple of planner keys; their configs are planner
    settings; absolute keeping holds the slot, relative keeping the common mode."""
    from policies.base import PolicyContext
    from policies.keeping import (
        PLANNER_PARAMS,
        AbsolutePolicy,
        CommonModeReference,
        PlannerSettings,
        RelativePolicy,
        SlotReference,
    )

    n = len(PLANNER_PARAMS)
    nominal = np.array([[E.re_m + 550e3, 0.0, 0.0, np.deg2rad(53.0), 0.0, 0.0]])
    ctx = PolicyContext(earth=E, epoch=np.datetime64("2026-01-01", "ns"), check_interval_s=DAY_S, seed=0, ids=("S",),
                        group=np.zeros(1), slot=np.arange(1), nominal_mean=nominal)
    for cls, reference in ((AbsolutePolicy, SlotReference), (RelativePolicy, CommonModeReference)):
        assert cls.PARAMS[-n:] == PLANNER_PARAMS
        assert not {p.key for p in cls.PARAMS[:-n]} & {p.key for p in PLANNER_PARAMS}
        policy = cls(cls.make_config({"raan_window_deg" if cls is AbsolutePolicy else "raan_box_deg": 0.01}), ctx)
        assert isinstance(policy.config, PlannerSettings) and isinstance(policy.reference, reference)
        assert policy.planner.reference is policy.reference
        assert policy.boxes() == {"along_track_m": 10e3, "raan_rad": pytest.approx(np.deg2rad(0.01))}
        assert policy.planner.components == ("t", "n")
