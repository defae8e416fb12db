"""The secular rates of :mod:`sim.kernels.secular`: the first-order J2 rates at a known sun-synchronous
inclination, and the stepping's J2 part against the full mean-element theory."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.core.constants import EARTH_J2, EARTH_MU_M3PS2, EARTH_RE_M, SUN_MEAN_MOTION_RADPS, EarthModel
from sim.kernels.secular import j2_secular_part, j2_secular_rates_radps, secular_rates

EARTH = EarthModel()
RE = EARTH.re_m


def test_j2_rates_sun_synchronous_inclination():
    """The node rate equals the Sun's mean motion at the well-known SSO inclination (98.19 deg at 700 km)."""
    incs = np.radians(np.linspace(98.0, 98.4, 4001))
    earth = EarthModel(mu_m3ps2=EARTH_MU_M3PS2, re_m=EARTH_RE_M, j2=EARTH_J2)
    raan_dot, _, _ = j2_secular_rates_radps(EARTH_RE_M + 700e3, 0.0, incs, earth)
    i_sso = np.degrees(incs[np.argmin(np.abs(raan_dot - SUN_MEAN_MOTION_RADPS))])
    assert i_sso == pytest.approx(98.19, abs=0.02)


@settings(max_examples=60, deadline=None)
@given(alt_m=st.floats(200e3, 2000e3), e=st.floats(0.0, 0.09), inc_deg=st.floats(0.0, 180.0),
       argp=st.floats(0.0, 2 * np.pi))
def test_j2_secular_part_equals_library_secular_rates(alt_m, e, inc_deg, argp):
    m = np.array([[RE + alt_m, e * np.cos(argp), e * np.sin(argp), np.radians(inc_deg), 0.3, 1.0]])
    lib = secular_rates(m, EARTH)[0]
    w, raan_dot, alpha_dot = (x[0] for x in j2_secular_part(m[:, 0], np.array([e * e]), m[:, 3], EARTH))
    scale = abs(lib[5])
    assert raan_dot == pytest.approx(lib[4], rel=1e-13, abs=1e-15 * scale)
    assert alpha_dot == pytest.approx(lib[5], rel=1e-13)
    np.testing.assert_allclose([-w * m[0, 2], w * m[0, 1]], lib[1:3], rtol=1e-13, atol=1e-15 * scale * e)
