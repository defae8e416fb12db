"""Tests of constellations.walker: Walker delta/star geometry, ids, validation and symmetry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from constellations.walker import combine, walker, walker_delta, walker_star
from sim.core.constants import DEFAULT_EARTH
from sim.kernels.elements import nonsingular_to_cartesian, wrap_pi
from tests.tolerances import ONE_MM

ANGLE_TOL = 1e-12
MU = DEFAULT_EARTH.mu_m3ps2


def _angle_diff(a, b):
    return wrap_pi(np.asarray(a) - np.asarray(b))


def _check_geometry(c, span):
    t, p, f = c.total, c.planes, c.phasing
    s = t // p
    el = c.elements_mean
    assert el.shape == (t, 6) and len(c) == t and len(set(c.ids)) == t
    raan = el[:, 4].reshape(p, s)
    alpha = el[:, 5].reshape(p, s)
    # every plane has one RAAN, planes spaced span / P
    np.testing.assert_allclose(_angle_diff(raan, raan[:, :1]), 0.0, atol=ANGLE_TOL)
    np.testing.assert_allclose(_angle_diff(raan[1:, 0], raan[:-1, 0]), span / p, atol=ANGLE_TOL)
    # in-plane spacing 2 pi / S
    if s > 1:
        np.testing.assert_allclose(_angle_diff(alpha[:, 1:], alpha[:, :-1]), _angle_diff(2 * np.pi / s, 0),
                                   atol=ANGLE_TOL)
    # inter-plane phase offset 2 pi F / T between corresponding satellites of adjacent planes
    if p > 1:
        np.testing.assert_allclose(_angle_diff(alpha[1:], alpha[:-1]), _angle_diff(2 * np.pi * f / t, 0),
                                   atol=ANGLE_TOL)
    np.testing.assert_array_equal(c.plane, np.repeat(np.arange(p), s))
    np.testing.assert_array_equal(c.slot, np.tile(np.arange(s), p))


def test_gps_like_24_3_1():
    c = walker_delta(np.deg2rad(56.0), 24, 3, 1, altitude_m=20_180e3, raan0_rad=0.1, alpha0_rad=0.2)
    _check_geometry(c, 2 * np.pi)
    assert c.ids[0] == "P1-S01" and c.ids[7] == "P1-S08" and c.ids[8] == "P2-S01" and c.ids[-1] == "P3-S08"
    assert c.elements_mean[0, 4] == pytest.approx(0.1) and c.elements_mean[0, 5] == pytest.approx(0.2)
    np.testing.assert_allclose(c.elements_mean[:, 0], DEFAULT_EARTH.re_m + 20_180e3)
    np.testing.assert_allclose(c.elements_mean[:, 1:3], 0.0)
    np.testing.assert_allclose(c.elements_mean[:, 3], np.deg2rad(56.0))


def test_starlink_like_1584_as_72_by_22():
    c = walker_delta(np.deg2rad(53.0), 1584, 72, 17, altitude_m=550e3)
    _check_geometry(c, 2 * np.pi)
    assert c.planes * (c.total // c.planes) == 1584 == 72 * 22
    assert c.ids[0] == "P01-S01" and c.ids[-1] == "P72-S22"
    assert np.rad2deg(_angle_diff(c.elements_mean[22, 4], c.elements_mean[0, 4])) == pytest.approx(5.0)


def test_star_pattern_spans_180_deg():
    c = walker_star(np.deg2rad(86.4), 66, 6, 2, altitude_m=780e3)
    _check_geometry(c, np.pi)
    raan = np.unique(np.round(c.elements_mean[:, 4], 12))
    assert raan.size == 6 and np.ptp(raan) == pytest.approx(np.pi * 5 / 6)


def test_combine_shells_and_prefixes():
    a = walker_delta(np.deg2rad(53.0), 20, 4, 1, 550e3, id_prefix="S1-")
    b = walker_delta(np.deg2rad(70.0), 12, 3, 0, 570e3, id_prefix="S2-")
    c = combine(a, b)
    assert len(c) == 32 and c.ids[0] == "S1-P1-S01" and c.ids[-1] == "S2-P3-S04"
    np.testing.assert_array_equal(c.elements_mean[:20], a.elements_mean)
    with pytest.raises(ValueError, match="id_prefix"):
        combine(a, a)


@pytest.mark.parametrize("kwargs, field", [
    (dict(total=25, planes=3, phasing=1), "total"),
    (dict(total=24, planes=3, phasing=3), "phasing"),
    (dict(total=24, planes=3, phasing=-1), "phasing"),
    (dict(total=24, planes=0, phasing=0), "planes"),
    (dict(total=24, planes=3, phasing=1, inclination_rad=3.5), "inclination_rad"),
    (dict(total=24, planes=3, phasing=1, altitude_m=100e3), "altitude_m"),
    (dict(total=24, planes=3, phasing=1, pattern="rosette"), "pattern"),
    (dict(total=24.5, planes=3, phasing=1), "total"),
])
def test_validation_messages_name_the_field(kwargs, field):
    args = dict(inclination_rad=1.0, altitude_m=700e3) | kwargs
    with pytest.raises(ValueError, match=field):
        walker(**args)


def test_arrays_are_read_only():
    c = walker_delta(1.0, 6, 2, 1, 700e3)
    with pytest.raises(ValueError):
        c.elements_mean[0, 0] = 0.0


# ----------------------------------------------------------------------------------------- symmetry

def _positions(c, t_s):
    """Keplerian (two-body) positions of the circular pattern at times t_s: (n_sat, n_t, 3)."""
    a = c.elements_mean[0, 0]
    n = np.sqrt(MU / a**3)
    el = np.repeat(c.elements_mean[:, None, :], t_s.size, axis=1)
    el[..., 5] = el[..., 5] + n * t_s
    return nonsingular_to_cartesian(el.reshape(-1, 6), MU)[:, :3].reshape(len(c), t_s.size, 3)


@settings(max_examples=15, deadline=None)
@given(st.integers(2, 6), st.integers(1, 6), st.data(), st.floats(0.3, 2.8))
def test_delta_pattern_min_distance_is_symmetric_across_planes(p, s, data, inc):
    """A delta pattern maps onto itself under (raan + 2 pi/P, alpha + 2 pi F/T) -- a rotation about Z
    plus a time shift -- and under (alpha + 2 pi/S). Hence, sampled on a grid invariant under those
    time shifts (step = period / (T m)), the closest approach between planes p and p + d depends only
    on d, and every satellite has the same nearest-neighbour closest approach."""
    f = data.draw(st.integers(0, p - 1))
    c = walker_delta(inc, p * s, p, f, altitude_m=1000e3)
    t_total = p * s
    period = 2 * np.pi / np.sqrt(MU / c.elements_mean[0, 0] ** 3)
    t_s = np.arange(t_total * 8) * period / (t_total * 8)
    r = _positions(c, t_s)
    dist = np.linalg.norm(r[:, None] - r[None, :], axis=-1)  # (T, T, n_t)
    dmin = dist.min(axis=-1)
    dmin[np.eye(len(c), dtype=bool)] = np.inf
    per_sat = dmin.min(axis=1)
    np.testing.assert_allclose(per_sat, per_sat[0], atol=ONE_MM)
    plane = c.plane
    for d in range(p):
        vals = [dmin[np.ix_(plane == q, plane == (q + d) % p)].min() for q in range(p)]
        np.testing.assert_allclose(vals, vals[0], atol=ONE_MM)


def test_star_pattern_breaks_that_symmetry_at_its_seam():
    """The same check fails for a star pattern: planes 0 and P-1 face each other across the seam
    (RAAN gap pi - pi/P, not pi/P), so the symmetry test above is able to fail."""
    def plane_pair_minima(c):
        period = 2 * np.pi / np.sqrt(MU / c.elements_mean[0, 0] ** 3)
        t_s = np.arange(c.total * 8) * period / (c.total * 8)
        r = _positions(c, t_s)
        dmin = np.linalg.norm(r[:, None] - r[None, :], axis=-1).min(axis=-1)
        return [dmin[np.ix_(c.plane == q, c.plane == (q + 1) % c.planes)].min() for q in range(c.planes)]

    star = plane_pair_minima(walker_star(1.0, 8, 4, 1, altitude_m=1000e3))
    delta = plane_pair_minima(walker_delta(1.0, 8, 4, 1, altitude_m=1000e3))
    assert np.ptp(star) > 1000e3
    assert np.ptp(delta) < ONE_MM
