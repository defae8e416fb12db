"""Tests for sim.conjunction.pc: 2-D probability of collision (Foster, Chan, Monte Carlo) and the case-file command.

Reference values: ``tests/reference/pc_cases.json`` (NASA CARA Analysis Tools, Orekit, Alfano 2009; see
``pc_cases_SOURCES.md``). Each case carries its own tolerance. Independent checks: the isotropic Pc as a
1-D integral in polar coordinates about the origin (Rice distribution), a brute-force polar quadrature
about the miss point in log space, and analytic limits.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, special

from sim.conjunction.pc import (
    PcStatus,
    cov_rtn_to_eci,
    encounter_plane,
    pc_chan_2d,
    pc_foster_2d,
    pc_from_case_file,
    pc_monte_carlo_2d,
    probability_of_collision,
)
from sim.core.constants import EARTH_ROTATION_RADPS
from sim.kernels.frames import rtn_basis
from tests.helpers import PC_CASES

#: Relative precision demanded against independent high-precision computations.
REL_1E9 = 1e-9
#: Precision of ln(Pc) (an absolute error in ln Pc is a relative error in Pc).
LOG_TOL = 1e-9
KM = 1000.0


def _key(case):
    return next((k for k in ("pc2d_foster_circle", "pc2d_noadj", "pc2d_circle") if k in case["expected"]), None)


def states(case):
    """SI inertial states and covariances of a full-state case (km cases scaled, RTN rotated, ITRF fixed)."""
    s = KM if case["units"]["position"] == "km" else 1.0
    r1, v1, r2, v2 = (np.array(case[k], dtype=float) * s for k in ("r1", "v1", "r2", "v2"))
    if case["frame"].startswith("ITRF"):
        # Earth-fixed velocities -> inertial (omega x r); a common rotation of both states leaves Pc unchanged.
        w = np.array([0.0, 0.0, EARTH_ROTATION_RADPS])
        v1, v2 = v1 + np.cross(w, r1), v2 + np.cross(w, r2)
    if "cov1_rtn" in case:
        c1 = cov_rtn_to_eci(np.array(case["cov1_rtn"]), r1, v1)
        c2 = cov_rtn_to_eci(np.array(case["cov2_rtn"]), r2, v2)
    else:
        c1, c2 = np.array(case["cov1_eci"]) * s * s, np.array(case["cov2_eci"]) * s * s
    return r1, v1, c1, r2, v2, c2, case["hbr"] * s


def computed_pc(case, **kw):
    if case["group"] == "orekit_encounter_plane":
        cov = np.diag([case["sigma_x"] ** 2, case["sigma_y"] ** 2])
        return pc_foster_2d([case["xm"], case["ym"]], cov, case["hbr"])
    return probability_of_collision(*states(case), **kw).estimate


def within(value, exp):
    ref = exp["value"]
    if "rel_tol" in exp and exp["rel_tol"] is not None:
        return abs(value - ref) <= exp["rel_tol"] * abs(ref)
    return abs(value - ref) <= exp["abs_tol"]


PC2D_CASES = [c for c in PC_CASES if _key(c) is not None]
FULL_STATE = [c for c in PC_CASES if c["group"] != "orekit_encounter_plane"]


def test_every_group_is_covered():
    groups = {c["group"] for c in PC2D_CASES} | {c["group"] for c in PC_CASES if c["group"] == "orekit_full_state"}
    assert groups == {"alfano2009", "cara_unit_inline", "cara_pc_method_cdms", "cara_sample_cdms",
                      "orekit_full_state", "orekit_encounter_plane"}
    assert len(PC2D_CASES) >= 95


@pytest.mark.parametrize("case", PC2D_CASES, ids=[c["id"] for c in PC2D_CASES])
def test_foster_matches_reference_case(case):
    exp = case["expected"][_key(case)]
    est = computed_pc(case)
    if exp["value"] is None:  # undefined in the source (zero relative velocity)
        assert np.isnan(est.pc)
        assert est.status & PcStatus.ZERO_RELATIVE_VELOCITY
        return
    assert not est.status & (PcStatus.INVALID_COVARIANCE | PcStatus.NOT_CONVERGED)
    assert within(float(est.pc), exp), (float(est.pc), exp["value"])


TCA_CASES = [c for c in PC_CASES if "pc2d_tca_adjusted" in c["expected"]]


@pytest.mark.parametrize("case", TCA_CASES, ids=[c["id"] for c in TCA_CASES])
def test_linear_tca_refinement_matches_cara(case):
    est = computed_pc(case, miss="tca")
    assert within(float(est.pc), case["expected"]["pc2d_tca_adjusted"])


ORE_FULL = [c for c in PC_CASES if c["group"] == "orekit_full_state"]


@pytest.mark.parametrize("case", ORE_FULL, ids=[c["id"] for c in ORE_FULL])
def test_orekit_full_state(case):
    exp = next(v for k, v in case["expected"].items() if k in ("orekit_alfano2005", "orekit_laas2015"))
    assert within(float(computed_pc(case).pc), exp)


def test_tiny_reference_pc_keeps_relative_precision():
    """The CARA CDM values down to 4e-168 (full-precision sources with a relative tolerance)."""
    tiny = [c for c in PC2D_CASES if c["expected"][_key(c)].get("rel_tol")
            and (c["expected"][_key(c)]["value"] or 1.0) < 1e-19]
    assert len(tiny) >= 5 and min(c["expected"][_key(c)]["value"] for c in tiny) < 1e-160
    for c in tiny:
        exp = c["expected"][_key(c)]
        assert abs(float(computed_pc(c).pc) / exp["value"] - 1.0) <= exp["rel_tol"], c["id"]


@pytest.mark.parametrize("case", FULL_STATE[::9], ids=[c["id"] for c in FULL_STATE[::9]])
def test_swapping_objects_leaves_pc_unchanged(case):
    r1, v1, c1, r2, v2, c2, hbr = states(case)
    a = probability_of_collision(r1, v1, c1, r2, v2, c2, hbr).estimate
    b = probability_of_collision(r2, v2, c2, r1, v1, c1, hbr).estimate
    np.testing.assert_allclose(b.log_pc, a.log_pc, rtol=0, atol=1e-11)


def test_batch_equals_single_calls():
    plane = [c for c in PC_CASES if c["group"] == "orekit_encounter_plane"]
    miss = np.array([[c["xm"], c["ym"]] for c in plane], dtype=float)
    cov = np.array([np.diag([c["sigma_x"] ** 2, c["sigma_y"] ** 2]) for c in plane])
    hbr = np.array([c["hbr"] for c in plane], dtype=float)
    batch = pc_foster_2d(miss, cov, hbr)
    assert batch.pc.shape == (len(plane),)
    single = [float(pc_foster_2d(m, c, h).pc) for m, c, h in zip(miss, cov, hbr, strict=True)]
    np.testing.assert_allclose(batch.pc, single, rtol=1e-12)
    states_batch = [states(c) for c in FULL_STATE[:6]]
    args = [np.array([s[i] for s in states_batch]) for i in range(7)]
    many = probability_of_collision(*args).estimate
    one = [float(probability_of_collision(*s).pc) for s in states_batch]
    np.testing.assert_allclose(many.pc, one, rtol=1e-12)


# ------------------------------------------------------------------ independent high-precision checks

def iso_log_pc(d, radius, sigma):
    """ln Pc for N(0, sigma^2 I) and a disk (centre distance d > radius): Rice density times the arc fraction,
    Pc = int rho/s^2 exp(-rho^2/2s^2) acos((rho^2 + d^2 - R^2)/(2 rho d))/pi d rho, scaled in log space."""
    r0 = d - radius

    def f(s):
        rho = r0 + s
        c = np.clip((rho * rho + d * d - radius * radius) / (2 * rho * d), -1.0, 1.0)
        return rho / sigma**2 * np.exp(-s * (2 * r0 + s) / (2 * sigma**2)) * np.arccos(c) / np.pi

    scale = sigma * sigma / max(r0, sigma)
    edges = [0.0] + [scale * 4.0**j for j in range(-6, 40) if scale * 4.0**j < 2 * radius] + [2 * radius]
    total = sum(integrate.quad(f, a, b, epsabs=0, epsrel=1e-13, limit=200)[0]
                for a, b in zip(edges[:-1], edges[1:], strict=True))
    return math.log(total) - r0 * r0 / (2 * sigma**2)


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
@pytest.mark.parametrize(("sigma", "radius", "k"), [(1.0, 20.0, 3.0), (1.0, 20.0, 30.0), (100.0, 10.0, 60.0),
                                                    (0.01, 20.0, 10.0), (0.01, 20.0, 60.0), (1.0, 300.0, 40.0)])
def test_isotropic_tiny_pc_against_rice_integral(sigma, radius, k):
    d = radius + k * sigma
    ref = iso_log_pc(d, radius, sigma)
    est = pc_foster_2d([0.6 * d, 0.8 * d], np.eye(2) * sigma**2, radius)
    assert abs(float(est.log_pc) - ref) <= LOG_TOL
    if k >= 30:
        assert ref < math.log(1e-30)


def brute_log_pc(miss, s1, s2, radius, n_r=500, n_t=1000):
    """ln Pc by a tensor rule on the disk in polar coordinates about the miss point, principal axes."""
    x, w = np.polynomial.legendre.leggauss(n_r)
    rho, w_rho = 0.5 * (x + 1) * radius, 0.5 * w * radius
    t = np.arange(n_t) * 2 * np.pi / n_t
    px = miss[0] + rho[:, None] * np.cos(t)
    pz = miss[1] + rho[:, None] * np.sin(t)
    log_f = -0.5 * ((px / s1) ** 2 + (pz / s2) ** 2) - np.log(2 * np.pi * s1 * s2)
    return special.logsumexp(log_f + np.log(rho * w_rho * 2 * np.pi / n_t)[:, None])


@pytest.mark.parametrize(("s1", "s2", "radius", "miss"), [
    (300.0, 30.0, 10.0, (2000.0, 150.0)),   # 6e-18
    (50.0, 1.0, 5.0, (100.0, 40.0)),        # 1e-271
    (20.0, 2.0, 1.0, (0.0, 150.0)),         # 1e-1210, beyond the double range: only ln Pc is finite
    (5.0, 5.0, 0.5, (-120.0, 60.0)),        # 5e-159
])
def test_anisotropic_tiny_pc_against_brute_force(s1, s2, radius, miss):
    ref = brute_log_pc(np.array(miss), s1, s2, radius)
    assert abs(ref - brute_log_pc(np.array(miss), s1, s2, radius, 700, 1400)) < 1e-11  # converged
    est = pc_foster_2d(miss, np.diag([s1**2, s2**2]), radius)
    assert abs(float(est.log_pc) - ref) <= LOG_TOL
    assert np.isfinite(est.log_pc)


def test_analytic_limits():
    # Zero miss, isotropic: Pc = 1 - exp(-R^2 / 2 s^2).
    for radius in (0.01, 1.0, 5.0, 30.0):
        est = pc_foster_2d([0.0, 0.0], np.eye(2) * 4.0, radius)
        assert float(est.pc) == pytest.approx(-math.expm1(-radius**2 / 8.0), rel=REL_1E9)
    # Small disk: Pc -> pi R^2 N(m; C) (1 + O(R^2/s^2)).
    cov = np.array([[400.0, 150.0], [150.0, 100.0]])
    miss = np.array([30.0, -10.0])
    dens = math.exp(-0.5 * miss @ np.linalg.solve(cov, miss)) / (2 * math.pi * math.sqrt(np.linalg.det(cov)))
    assert float(pc_foster_2d(miss, cov, 1e-3).pc) == pytest.approx(math.pi * 1e-6 * dens, rel=1e-7)
    # Disk much larger than the cloud, cloud well inside: Pc -> 1.
    assert float(pc_foster_2d([1.0, 2.0], np.eye(2), 1e4).pc) == pytest.approx(1.0, abs=1e-15)


def test_rotation_and_reflection_invariance():
    cov = np.array([[900.0, -200.0], [-200.0, 120.0]])
    miss = np.array([80.0, 35.0])
    base = float(pc_foster_2d(miss, cov, 12.0).log_pc)
    for ang in np.linspace(0.1, 3.0, 5):
        rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
        est = pc_foster_2d(rot @ miss, rot @ cov @ rot.T, 12.0)
        assert float(est.log_pc) == pytest.approx(base, abs=1e-10)
    flip = np.diag([1.0, -1.0])
    assert float(pc_foster_2d(flip @ miss, flip @ cov @ flip, 12.0).log_pc) == pytest.approx(base, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.5, 500.0), st.floats(0.01, 1.0), st.floats(0.0, 3.1), st.floats(0.0, 3000.0),
       st.floats(0.1, 100.0))
def test_pc_is_a_probability_and_grows_with_hbr(s1, ratio, ang, dist, radius):
    c, s = math.cos(ang), math.sin(ang)
    rot = np.array([[c, -s], [s, c]])
    cov = rot @ np.diag([s1**2, (ratio * s1) ** 2]) @ rot.T
    est = pc_foster_2d([[dist, 0.0]] * 2, [cov, cov], [radius, 1.5 * radius])
    assert np.all((est.pc >= 0) & (est.pc <= 1))
    assert est.log_pc[1] >= est.log_pc[0] - 1e-12
    assert not np.any(est.status & PcStatus.NOT_CONVERGED)


# ------------------------------------------------------------------ Chan and Monte Carlo

def test_chan_is_exact_for_isotropic_covariance():
    for sigma, radius, d in [(10.0, 2.0, 0.0), (10.0, 2.0, 35.0), (100.0, 20.0, 900.0), (3.0, 8.0, 12.0)]:
        f = pc_foster_2d([d, 0.0], np.eye(2) * sigma**2, radius)
        c = pc_chan_2d([0.0, d], np.eye(2) * sigma**2, radius)
        assert float(c.log_pc) == pytest.approx(float(f.log_pc), abs=1e-9)


def test_chan_answers_misses_beyond_double_precision_of_its_series():
    """A miss of 1e20-1e28 sigmas: the series' peak cannot be located in double precision (this once
    looped for ever); the Rician-integral form must answer, and equal Foster for an isotropic covariance."""
    for d in (1e22, 1e26, 1e30):
        f = pc_foster_2d([d, 0.0], np.eye(2) * 1e4, 20.0)
        c = pc_chan_2d([0.0, d], np.eye(2) * 1e4, 20.0)
        assert np.isfinite(float(c.log_pc)) and float(c.pc) == 0.0
        assert float(c.log_pc) == pytest.approx(float(f.log_pc), rel=1e-12)


def test_chan_agrees_with_foster_in_its_regime():
    """Chan's equal-area disk is good when R is small against the minor sigma (Chan 2008, ch. 5)."""
    plane = [c for c in PC_CASES if c["group"] == "orekit_encounter_plane"]
    n_checked = 0
    for c in plane:
        sig = np.array([c["sigma_x"], c["sigma_y"]])
        if c["hbr"] / sig.min() > 0.2:
            continue
        cov, miss = np.diag(sig**2), [c["xm"], c["ym"]]
        ratio = float(pc_chan_2d(miss, cov, c["hbr"]).pc / pc_foster_2d(miss, cov, c["hbr"]).pc)
        assert abs(ratio - 1.0) < 0.025, c["id"]
        n_checked += 1
    assert n_checked >= 15


@pytest.mark.parametrize("case_id", ["cara_sample_OmitronTestCase_Test01_HighPc", "alfano09_case03"])
def test_monte_carlo_brackets_foster(case_id):
    case = next(c for c in PC_CASES if c["id"] == case_id)
    res = probability_of_collision(*states(case), method="montecarlo", n_samples=400_000, rng=2024)
    foster = float(probability_of_collision(*states(case)).pc)
    mc = res.estimate
    assert mc.trials == 400_000 and mc.ci_low <= mc.pc <= mc.ci_high
    assert mc.ci_low <= foster <= mc.ci_high
    # Binomial width: the 95% half-width is about 1.96 sqrt(p (1 - p) / n).
    assert (mc.ci_high - mc.ci_low) / 2 == pytest.approx(1.96 * math.sqrt(foster * (1 - foster) / mc.trials),
                                                        rel=0.05)


def test_monte_carlo_is_reproducible_with_a_seed():
    a = pc_monte_carlo_2d([5.0, 0.0], np.eye(2) * 25.0, 4.0, n_samples=50_000, rng=7)
    b = pc_monte_carlo_2d([5.0, 0.0], np.eye(2) * 25.0, 4.0, n_samples=50_000,
                          rng=np.random.default_rng(7))
    assert a.hits == b.hits > 0


# ------------------------------------------------------------------ robustness

def test_npd_cases_give_zero_with_a_remediation_flag():
    for cid in ("cara_npd_covariance", "cara_sample_OmitronTestCase_Test07_NonPDCovariance"):
        est = computed_pc(next(c for c in PC_CASES if c["id"] == cid))
        assert est.status & PcStatus.REMEDIATED
        assert 0.0 <= float(est.pc) <= 1e-10


def test_invalid_covariance_is_nan_not_a_crash():
    est = pc_foster_2d([[10.0, 0.0], [10.0, 0.0], [10.0, 0.0]],
                       [-np.eye(2), np.full((2, 2), np.nan), np.eye(2)], 5.0)
    assert np.isnan(est.pc[:2]).all() and np.all(est.status[:2] & PcStatus.INVALID_COVARIANCE)
    assert 0 < est.pc[2] < 1 and est.status[2] == 0


def test_zero_relative_velocity_gives_nan_and_a_flag():
    r = np.array([7e6, 0.0, 0.0])
    v = np.array([0.0, 7.5e3, 0.0])
    res = probability_of_collision(r, v, np.eye(3) * 100, r + [0, 0, 50.0], v, np.eye(3) * 100, 10.0)
    assert np.isnan(res.pc) and res.estimate.status & PcStatus.ZERO_RELATIVE_VELOCITY
    mc = probability_of_collision(r, v, np.eye(3), r, v, np.eye(3), 10.0, method="montecarlo", n_samples=10)
    assert np.isnan(mc.pc)


def test_hbr_zero_huge_miss_and_degenerate_geometry():
    assert float(pc_foster_2d([1.0, 0.0], np.eye(2), 0.0).pc) == 0.0
    huge = pc_foster_2d([1e7, 0.0], np.eye(2) * 1e4, 20.0)
    assert float(huge.pc) == 0.0 and -6e9 < float(huge.log_pc) < -4e9 and huge.status == 0
    # Zero miss and miss along dv: the frame falls back to any z normal to dv, Pc still defined.
    r = np.array([7e6, 0.0, 0.0])
    res = probability_of_collision(r, [0, 7.5e3, 0], np.eye(3) * 400, r, [0, 0, 7.5e3], np.eye(3) * 400, 20.0)
    assert float(res.pc) == pytest.approx(-math.expm1(-400 / 1600), rel=REL_1E9)


def test_negative_hbr_is_rejected():
    with pytest.raises(ValueError, match="hbr_m"):
        pc_foster_2d([1.0, 0.0], np.eye(2), -1.0)


# ------------------------------------------------------------------ frames

def test_encounter_frame_follows_cara_convention():
    case = next(c for c in PC_CASES if c["id"] == "alfano09_case05")
    r1, v1, c1, r2, v2, c2, _ = states(case)
    plane = encounter_plane(r1, v1, c1, r2, v2, c2)
    x, y, z = plane.basis
    np.testing.assert_allclose(plane.basis @ plane.basis.T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(y, (v1 - v2) / np.linalg.norm(v1 - v2), atol=1e-15)
    assert np.dot(r1 - r2, x) > 0 and abs(np.dot(r1 - r2, z)) < 1e-9 * np.linalg.norm(r1 - r2)
    assert plane.miss_xz_m[0] == pytest.approx(np.linalg.norm(r1 - r2), rel=1e-15)
    assert encounter_plane(r1, v1, c1, r2, v2, c2, miss="tca").miss_xz_m[0] <= plane.miss_xz_m[0]


def test_cov_rtn_to_eci():
    rng = np.random.default_rng(3)
    state = np.array([7.0e6, 1.0e5, -2.0e5, 10.0, 7.4e3, 1.2e3])
    a = rng.normal(size=(6, 6))
    cov = a @ a.T
    eci = cov_rtn_to_eci(cov, state[:3], state[3:])
    basis = rtn_basis(state)  # rows r, t, n
    np.testing.assert_allclose(basis @ eci[:3, :3] @ basis.T, cov[:3, :3], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(cov_rtn_to_eci(cov[:3, :3], state[:3], state[3:]), eci[:3, :3], atol=1e-12)
    np.testing.assert_allclose(np.linalg.eigvalsh(eci), np.linalg.eigvalsh(cov), rtol=1e-10)
    batch = cov_rtn_to_eci(np.stack([cov, cov]), np.stack([state[:3]] * 2), np.stack([state[3:]] * 2))
    np.testing.assert_allclose(batch[1], eci, atol=1e-12)
    # r along x and v along y: RTN is the inertial frame itself.
    np.testing.assert_allclose(cov_rtn_to_eci(cov, [7e6, 0, 0], [0, 7.5e3, 0]), cov, atol=1e-12)


# ------------------------------------------------------------------ keepsim pc CASE.json

GOOD_CASE = {"r1_m": [7.0e6, 0.0, 0.0], "v1_mps": [0.0, 7.5e3, 0.0], "cov1_m2": np.diag([1e4, 4e4, 1e4]).tolist(),
             "r2_m": [7.0e6, 0.0, 60.0], "v2_mps": [0.0, 0.0, 7.5e3], "cov2_m2": np.eye(6).tolist(), "hbr_m": 20.0}


def _write(tmp_path, data, name="case.json"):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def test_case_file_methods(tmp_path):
    path = _write(tmp_path, GOOD_CASE)
    out = pc_from_case_file(path)
    assert {"pc", "method", "miss_distance_m"} <= out.keys() and out["method"] == "foster"
    assert out["miss_distance_m"] == pytest.approx(60.0) and out["status"] == []
    json.dumps(out, allow_nan=False)
    chan = pc_from_case_file(_write(tmp_path, {**GOOD_CASE, "method": "chan"}, "c.json"))
    assert chan["pc"] == pytest.approx(out["pc"], rel=0.05)
    mc = pc_from_case_file(_write(tmp_path, {**GOOD_CASE, "method": "montecarlo", "n_samples": 200_000},
                                  "m.json"))
    assert mc["ci95"][0] <= out["pc"] <= mc["ci95"][1] and mc["trials"] == 200_000
    rtn = pc_from_case_file(_write(tmp_path, {**GOOD_CASE, "cov_frame": "rtn"}, "r.json"))
    assert 0 < rtn["pc"] < 1


def test_case_file_undefined_pc_is_json_null(tmp_path):
    out = pc_from_case_file(_write(tmp_path, {**GOOD_CASE, "v2_mps": GOOD_CASE["v1_mps"]}))
    assert out["pc"] is None and "zero_relative_velocity" in out["status"]
    json.dumps(out, allow_nan=False)


@pytest.mark.parametrize(("patch", "message"), [
    ({"cov1_m2": [[1, 0, 0], [0, 1, 0]]}, "case.json: cov1_m2: expected a 3x3 or 6x6 matrix (m^2), got shape (2, 3)"),
    ({"r1_m": [1.0, 2.0]}, "case.json: r1_m: expected 3 numbers (m), got shape (2,)"),
    ({"v2_mps": ["a", 1, 2]}, "case.json: v2_mps: expected numbers"),
    ({"v2_mps": [True, 1, 2]}, "case.json: v2_mps: expected numbers"),
    ({"hbr_m": -1.0}, "case.json: hbr_m: expected a finite hard-body radius >= 0 m, got -1.0"),
    ({"hbr_m": "20"}, "case.json: hbr_m:"),
    ({"cov2_m2": [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]}, "case.json: cov2_m2: matrix is not symmetric"),
    ({"cov2_m2": [[-1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "case.json: cov2_m2: variances (diagonal) must be >= 0"),
    ({"method": "alfano"}, "case.json: method: expected one of foster, chan, montecarlo"),
    ({"n_samples": 0}, "case.json: n_samples:"),
    ({"hbr": 20.0}, "case.json: hbr: unknown field"),
    ({"cov_frame": "tnw"}, "case.json: cov_frame:"),
    # issue 17: unit mistakes and numbers as strings were accepted
    ({"r1_m": [7000.0, 0.0, 0.0]}, "case.json: r1_m: altitude |r| - Re must be in [100, 100000] km, got -6371.14 km"),
    ({"r2_m": [7.0e9, 0.0, 0.0]}, "case.json: r2_m: altitude |r| - Re must be in [100, 100000] km"),
    ({"v1_mps": [0.0, 7.5, 0.0]}, "case.json: v1_mps: speed must be >= 100 m/s for an orbiting object, got 7.5 m/s"),
    ({"v2_mps": [0.0, 0.0, 7.5e4]}, "case.json: v2_mps: speed 75000 m/s is not bound to the Earth"),
    ({"r1_m": ["7000000.0", 0, 0]}, "case.json: r1_m: expected numbers (m), got '7000000.0'"),
    ({"cov1_m2": [["1e4", 0, 0], [0, 1, 0], [0, 0, 1]]}, "case.json: cov1_m2: expected numbers (m^2), got '1e4'"),
])
def test_case_file_errors(tmp_path, patch, message):
    with pytest.raises(ValueError) as err:
        pc_from_case_file(_write(tmp_path, {**GOOD_CASE, **patch}))
    assert str(err.value).startswith(str(tmp_path / "case.json")[: -len("case.json")] + message)
    assert "\n" not in str(err.value)


def test_case_file_structural_errors(tmp_path):
    missing = {k: v for k, v in GOOD_CASE.items() if k != "cov2_m2"}
    with pytest.raises(ValueError, match=r"case.json: cov2_m2: missing field"):
        pc_from_case_file(_write(tmp_path, missing))
    with pytest.raises(ValueError, match=r"case.json: r1_m: expected finite numbers"):
        pc_from_case_file(_write(tmp_path, json.dumps(GOOD_CASE).replace("7000000.0, 0.0, 0.0", "NaN, 0, 0", 1)))
    with pytest.raises(ValueError, match=r"bad.json: not valid JSON .* line 1"):
        pc_from_case_file(_write(tmp_path, "{'r1_m': 1}", "bad.json"))
    with pytest.raises(ValueError, match=r"list.json: expected a JSON object"):
        pc_from_case_file(_write(tmp_path, "[1, 2]", "list.json"))
    with pytest.raises(ValueError, match=r"nope.json: cannot read"):
        pc_from_case_file(tmp_path / "nope.json")


# -- decided cases and non-PSD inputs (the exact answers every method must give) -----------------------------
R_HIT = np.array([7000e3 + 50.0, 0.0, 0.0])  # 50 m radial miss of the primary at 7000 km
R1, V1, V2 = np.array([7000e3, 0.0, 0.0]), np.array([0.0, 7500.0, 0.0]), np.array([0.0, 0.0, 7500.0])
ISO_100 = np.eye(3) * 100.0  # 10 m per axis


@pytest.mark.parametrize("method", ["foster", "chan", "montecarlo"])
def test_a_zero_covariance_is_a_certain_hit_or_miss(method):
    import warnings

    zero = np.zeros((3, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        hit = probability_of_collision(R1, V1, zero, R_HIT, V2, zero, 100.0, method=method)
        miss = probability_of_collision(R1, V1, zero, R_HIT, V2, zero, 20.0, method=method)
    assert (hit.pc, miss.pc) == (1.0, 0.0)
    for res in (hit, miss):
        assert int(np.asarray(res.estimate.status)) & PcStatus.DETERMINED


@pytest.mark.parametrize("method", ["foster", "chan", "montecarlo"])
def test_a_huge_hard_body_radius_gives_one_without_overflow(method):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = probability_of_collision(R1, V1, ISO_100, R_HIT, V2, ISO_100, 1e308, method=method)
    assert res.pc == 1.0 and int(np.asarray(res.estimate.status)) & PcStatus.DETERMINED


def test_saturation_threshold_respects_the_rayleigh_tail_bound():
    """Below the saturation radius Foster integrates, and ``1 - Pc`` stays under the bound
    ``exp(-rho^2 / (2 sigma_major^2))`` (rho: how far the circle reaches beyond the miss) that makes
    ``SATURATION_SIGMAS`` = 9 safe; at 9 sigma the value is exactly 1."""
    from sim.conjunction.pc.plane import SATURATION_SIGMAS

    miss, cov = np.array([30.0, 0.0]), np.diag([400.0, 100.0])  # sigma_major 20 m
    for k in (3.0, 5.0, 7.0):
        res = pc_foster_2d(miss, cov, 30.0 + k * 20.0)
        assert 0.0 < 1.0 - float(res.pc) <= math.exp(-k * k / 2.0)
        assert not int(res.status) & PcStatus.DETERMINED
    at = pc_foster_2d(miss, cov, 30.0 + SATURATION_SIGMAS * 20.0)
    assert float(at.pc) == 1.0 and int(at.status) & PcStatus.DETERMINED


@pytest.mark.parametrize("method", ["foster", "chan", "montecarlo"])
def test_a_non_psd_input_covariance_is_flagged(method):
    npd = np.array([[100.0, 200.0, 0.0], [200.0, 100.0, 0.0], [0.0, 0.0, 100.0]])  # eigenvalues 300, 100, -100
    flagged = probability_of_collision(R1, V1, npd, R_HIT, V2, ISO_100, 20.0, method=method)
    clean = probability_of_collision(R1, V1, ISO_100, R_HIT, V2, ISO_100, 20.0, method=method)
    assert int(np.asarray(flagged.estimate.status)) & PcStatus.NPD_INPUT
    assert not int(np.asarray(clean.estimate.status)) & PcStatus.NPD_INPUT
