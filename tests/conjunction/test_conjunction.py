"""Screening kernels: TCA refinement, miss geometry, filters, and recall against brute force."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from constellations.debris import crossing_population
from sim.conjunction.screen import (
    ScreeningVolume,
    band_overlap,
    hermite,
    miss_geometry,
    radial_band_m,
    screen_grid,
)
from sim.core.constants import EARTH_MU_M3PS2
from sim.kernels.elements import keplerian_to_cartesian
from tests.tolerances import ONE_M, ONE_MM, ONE_MS

MU = EARTH_MU_M3PS2
EPOCH = np.datetime64("2026-01-01T00:00:00", "ns")


def _grid(step_s, span_s):
    return np.arange(0.0, span_s + 0.5 * step_s, step_s)


# ------------------------------------------------------------------------------ straight lines

@pytest.mark.parametrize("t_star", [1234.5678, 1200.0, 61.0, 1799.9])
def test_tca_of_straight_lines_is_exact(t_star):
    """Two objects in uniform motion: TCA -(dp.dv)/|dv|^2 and the miss are reproduced to ns and um."""
    t = _grid(60.0, 3600.0)
    v1, v2 = np.array([0.0, 7500.0, 0.0]), np.array([0.0, -3000.0, 6500.0])
    miss = np.array([120.0, 0.0, 0.0])  # normal to both velocities (along x)
    p1 = np.array([7.0e6, 0.0, 0.0]) - v1 * t_star
    p2 = np.array([7.0e6, 0.0, 0.0]) + miss - v2 * t_star
    r = np.stack([p1 + v1 * t[:, None], p2 + v2 * t[:, None]])
    v = np.stack([np.broadcast_to(v1, (t.size, 3)), np.broadcast_to(v2, (t.size, 3))])
    enc = screen_grid(r, v, t, ScreeningVolume(sphere_radius_m=1000.0))
    assert len(enc) == 1
    assert abs(enc.tca_s[0] - t_star) < 1e-6 * ONE_MS
    assert abs(enc.miss_m[0] - 120.0) < 1e-3 * ONE_MM
    assert enc.relative_speed_mps[0] == pytest.approx(np.linalg.norm(v1 - v2))


def test_straight_lines_outside_volume_are_not_returned():
    t = _grid(60.0, 3600.0)
    v1, v2 = np.array([0.0, 7500.0, 0.0]), np.array([0.0, 0.0, 7500.0])
    p1 = np.array([7.0e6, 0.0, 0.0]) - v1 * 1800.0
    p2 = np.array([7.0e6 + 1500.0, 0.0, 0.0]) - v2 * 1800.0  # 1.5 km radial miss > 0.5 km semi-axis
    r = np.stack([p1 + v1 * t[:, None], p2 + v2 * t[:, None]])
    v = np.stack([np.broadcast_to(v1, (t.size, 3)), np.broadcast_to(v2, (t.size, 3))])
    assert len(screen_grid(r, v, t, ScreeningVolume())) == 0
    both = screen_grid(r, v, t, ScreeningVolume(), keep_outside=True)
    assert len(both) == 1 and not both.in_volume[0]


# ------------------------------------------------------------------------------ two orbits

def _kepler_states(kep0, t):
    """Exact two-body states (m, m/s) on times t of an orbit given by Keplerian elements at t = 0."""
    a = kep0[0]
    n = np.sqrt(MU / a**3)
    kep = np.tile(kep0, (t.size, 1))
    kep[:, 5] = kep0[5] + n * t
    return keplerian_to_cartesian(kep, MU)


def test_tca_of_two_kepler_orbits_matches_a_fine_search():
    """Two crossing Kepler orbits (circular; e ~ 0.006): TCA within 1 ms, miss within 1 m of a fine search."""
    from scipy.optimize import minimize_scalar

    from sim.kernels.elements import cartesian_to_keplerian
    from sim.kernels.frames import rtn_basis

    a, t_meet = 6.928e6, 3600.0
    t = _grid(60.0, 2 * 3600.0)
    k1 = np.array([a, 0.0, np.radians(53.0), 0.0, 0.0, 0.0])
    s_meet = _kepler_states(k1, np.array([t_meet]))[0]
    basis = rtn_basis(s_meet)
    turn = np.radians(44.0)
    v2 = 1.003 * np.linalg.norm(s_meet[3:]) * (np.cos(turn) * basis[1] + np.sin(turn) * basis[2])
    k2 = cartesian_to_keplerian(np.r_[s_meet[:3] + 200.0 * basis[0] + 300.0 * basis[1], v2], MU)
    k2[5] -= np.sqrt(MU / k2[0] ** 3) * t_meet  # elements at t = 0
    s1, s2 = _kepler_states(k1, t), _kepler_states(k2, t)
    enc = screen_grid(np.stack([s1[:, :3], s2[:, :3]]), np.stack([s1[:, 3:], s2[:, 3:]]), t,
                      ScreeningVolume(sphere_radius_m=30e3))
    assert len(enc) == 1

    def dist(tt):
        return np.linalg.norm(_kepler_states(k1, np.array([tt]))[0, :3] - _kepler_states(k2, np.array([tt]))[0, :3])

    ref = minimize_scalar(dist, bounds=(t_meet - 60, t_meet + 60), method="bounded", options={"xatol": 1e-8})
    assert abs(enc.tca_s[0] - ref.x) < ONE_MS
    assert abs(enc.miss_m[0] - ref.fun) < ONE_M
    assert 150.0 < ref.fun < 360.0


# ------------------------------------------------------------------------------ geometry

def test_miss_geometry_rtn_and_encounter_plane():
    a = 6.9e6
    v = np.sqrt(MU / a)
    r1, v1 = np.array([a, 0.0, 0.0]), np.array([0.0, v, 0.0])
    offset_rtn = np.array([80.0, 0.0, -60.0])  # radial and cross-track: normal to the relative velocity below
    r2 = r1 + offset_rtn * np.array([1.0, 1.0, 1.0])  # RTN = (x, y, z) here
    v2 = np.array([0.0, -0.5 * v, 0.8 * v])
    v2[2] = 0.0  # relative velocity along -t only: the plane is spanned by r and n
    geo = miss_geometry(r1, v1, r2, v2)
    np.testing.assert_allclose(geo["miss_rtn_m"][0], offset_rtn, atol=ONE_MM)
    assert geo["miss_m"][0] == pytest.approx(100.0)
    np.testing.assert_allclose(geo["plane_basis"][0] @ (v1 - v2), 0.0, atol=1e-9)
    # xi is the radial direction projected on the plane: r1 - r2 has -80 m along it
    assert geo["miss_plane_m"][0, 0] == pytest.approx(-80.0)
    assert np.linalg.norm(geo["miss_plane_m"][0]) == pytest.approx(100.0)


def test_volume_ellipsoid_and_sphere():
    vol = ScreeningVolume()
    assert vol.bounding_radius_m == 20e3
    assert vol.contains([[400.0, 0, 0], [0, 16e3, 0], [0, 0, 19e3]]).all()
    assert not vol.contains([[600.0, 0, 0], [350.0, 10e3, 10e3]]).any()  # 0.49 + 0.35 + 0.25 > 1
    assert ScreeningVolume(sphere_radius_m=5e3).contains([3e3, 3e3, 2e3])
    with pytest.raises(ValueError, match="semi_axes_rtn_m"):
        ScreeningVolume(semi_axes_rtn_m=(1.0, -2.0, 3.0))
    with pytest.raises(ValueError, match="sphere_radius_m"):
        ScreeningVolume(sphere_radius_m=0.0)


def test_radial_band_single_and_batch():
    kep = np.array([[7.0e6, 0.02, 0.9, 0.1, 0.2, 0.3], [6.9e6, 0.0, 0.5, 0.0, 0.0, 1.0]])
    st_ = keplerian_to_cartesian(kep, MU)
    rp, ra = radial_band_m(st_, MU)
    np.testing.assert_allclose(rp, kep[:, 0] * (1 - kep[:, 1]), rtol=1e-12)
    np.testing.assert_allclose(ra, kep[:, 0] * (1 + kep[:, 1]), rtol=1e-12)
    rp0, ra0 = radial_band_m(st_[0], MU)
    assert np.ndim(rp0) == 0 and rp0 == pytest.approx(rp[0])
    assert band_overlap(6.9e6, 7.0e6, 7.01e6, 7.2e6, 20e3)
    assert not band_overlap(6.9e6, 7.0e6, 7.03e6, 7.2e6, 20e3)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.0, 1.0), st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=4))
def test_hermite_is_exact_for_cubics(tau, c):
    """The Hermite interpolant reproduces any cubic (position and velocity)."""
    h = 60.0
    p = lambda t: c[0] + c[1] * t + c[2] * t**2 / h + c[3] * t**3 / h**2  # noqa: E731
    dp = lambda t: c[1] + 2 * c[2] * t / h + 3 * c[3] * t**2 / h**2  # noqa: E731
    pos, vel = hermite(np.array([p(0.0)] * 3), np.array([dp(0.0)] * 3), np.array([p(h)] * 3),
                       np.array([dp(h)] * 3), h, tau)
    assert pos[0] == pytest.approx(p(tau * h), abs=1e-9)
    assert vel[0] == pytest.approx(dp(tau * h), abs=1e-9)


# ------------------------------------------------------------------------------ recall

def _brute_force(r, v, t, volume):
    """Every interior local minimum of the range on the fine grid, refined by a parabola, inside the volume."""
    out = []
    n = r.shape[0]
    h = t[1] - t[0]
    for i in range(n):
        for j in range(i + 1, n):
            d2 = np.sum((r[j] - r[i]) ** 2, axis=1)
            k = np.flatnonzero((d2[1:-1] < d2[:-2]) & (d2[1:-1] <= d2[2:])) + 1
            k = k[d2[k] < (1.2 * volume.bounding_radius_m) ** 2]
            for q in k:
                y0, y1, y2 = d2[q - 1], d2[q], d2[q + 1]
                frac = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
                tq = t[q] + frac * h
                w = frac if frac >= 0 else 1 + frac
                lo = q if frac >= 0 else q - 1
                r1, v1 = hermite(r[i, lo], v[i, lo], r[i, lo + 1], v[i, lo + 1], h, w)
                r2, v2 = hermite(r[j, lo], v[j, lo], r[j, lo + 1], v[j, lo + 1], h, w)
                geo = miss_geometry(r1, v1, r2, v2)
                if volume.contains(geo["miss_rtn_m"])[0]:
                    out.append((i, j, tq, float(geo["miss_m"][0])))
    return out


@pytest.mark.parametrize("volume", [ScreeningVolume(semi_axes_rtn_m=(5e3, 60e3, 60e3)),
                                    ScreeningVolume(sphere_radius_m=40e3)])
def test_recall_against_brute_force(volume):
    """Objects crossing a 550 km shell, 4 h: every approach inside the volume found by brute force on a
    1 s grid is found by the 60 s screening, with the same TCA (< 20 ms) and miss (< 2 m)."""
    from sim.io.tle import Catalogue, propagate_catalogue

    sats = crossing_population(36, 7, EPOCH, perigee_below_m=(0.0, 4e3), apogee_above_m=(0.0, 4e3))
    cat = Catalogue(tuple("" for _ in sats), tuple(str(s.satnum) for s in sats), tuple("" for _ in sats),
                    tuple(sats), np.array([EPOCH] * len(sats)))
    fine = np.arange(0.0, 4 * 3600.0 + 0.5, 1.0)
    st_ = propagate_catalogue(cat, EPOCH, fine).state_teme_m_mps
    truth = _brute_force(st_[..., :3], st_[..., 3:], fine, volume)
    truth = [x for x in truth if 120.0 < x[2] < fine[-1] - 120.0]
    assert len(truth) >= 10  # enough approaches for the comparison to mean something
    coarse = st_[:, ::60]
    enc = screen_grid(coarse[..., :3], coarse[..., 3:], fine[::60], volume)
    for i, j, tq, miss in truth:
        hit = np.flatnonzero((enc.i == i) & (enc.j == j) & (np.abs(enc.tca_s - tq) < 1.0))
        assert hit.size == 1, f"approach {i}-{j} at {tq:.1f} s (miss {miss:.0f} m) not found"
        assert abs(enc.tca_s[hit[0]] - tq) < 20 * ONE_MS
        assert abs(enc.miss_m[hit[0]] - miss) < 2 * ONE_M
    # and nothing the brute force does not know (away from the ends)
    inner = (enc.tca_s > 120.0) & (enc.tca_s < fine[-1] - 120.0)
    assert int(inner.sum()) == len(truth)


def test_primaries_only_screening_is_a_subset_of_all_pairs():
    from sim.io.tle import Catalogue, propagate_catalogue

    sats = crossing_population(30, 3, EPOCH, perigee_below_m=(0.0, 4e3), apogee_above_m=(0.0, 4e3))
    cat = Catalogue(tuple("" for _ in sats), tuple(str(s.satnum) for s in sats), tuple("" for _ in sats),
                    tuple(sats), np.array([EPOCH] * len(sats)))
    t = np.arange(0.0, 3 * 3600.0 + 1, 60.0)
    s = propagate_catalogue(cat, EPOCH, t).state_teme_m_mps
    vol = ScreeningVolume(sphere_radius_m=60e3)
    every = screen_grid(s[..., :3], s[..., 3:], t, vol)
    some = screen_grid(s[..., :3], s[..., 3:], t, vol, n_primary=5)
    expected = every.i < 5
    assert len(some) == int(expected.sum()) > 0
    np.testing.assert_allclose(np.sort(some.tca_s), np.sort(every.tca_s[expected]), atol=1e-6)
