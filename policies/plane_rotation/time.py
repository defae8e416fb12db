"""The time relation ``t = f(v)`` of Veselovskiy's planner (eqs. 2.3, 3.45-3.55), and a sharper one.

``v`` is the angle the satellite's RTN frame has turned about its normal since planning time,
``dv = du + cos i d raan`` (the independent variable of the plane equations in
:mod:`policies.plane_rotation.model`). Two relations between ``v`` and time ``t``:

- ``"osculating"`` -- the report's: ``t = t0 + t0' v`` with ``t0' = 1 / (sqrt(mu p0) y0^2) = r0^2 / h0``
  from the osculating state at planning time (eq. 3.47). V. V. Veselovskiy ("A simple algorithm for
  rotating the plane of an orbit in the central and noncentral gravitational field of the Earth", 1970)
  shows this is the largest error of the J2 algorithm, ``|(dt)'/t0'| <= 3.5 eps`` (eq. 3.52), ~3 km on the
  ground over a quarter turn (eq. 3.55), and notes it shrinks if the orbit at the start of control is known
  better. Measured here it gives encounter-time errors of 3-10 s over 1-2 revolutions.
- ``"mean"`` -- that better knowledge: the mean elements of the state at planning time (Eckstein-Hechler,
  :mod:`sim.kernels.mean_elements`), propagated with their secular J2 rates and mapped back to osculating ``u`` and
  ``raan`` at each sample time; ``v(t) = u(t) - u(t0) + int cos i d raan``. It keeps the secular drift of the
  argument of latitude and the twice-per-revolution terms (``~eps``), leaving O(eps^2) and the (ignored)
  change of the J2 rates by the burn itself.

Both are objects with ``v(t)``, ``rate(t) = dv/dt``, ``arc_time(t, dv)`` (the flight time
over the arc ``dv`` starting at ``t``) and ``radius_m(t)`` (``r0``, or the osculating radius of the mean
model), in seconds, radians and metres. The planner scales the thrust into the plane equations with them,
``k_z = a_n r^3 / h^2 = a_n / (rate^2 r)``.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from sim.kernels.mean_elements import cartesian_to_mean, mean_to_osculating, mean_to_true_latitude_elements
from sim.kernels.secular import secular_rates

#: Sample spacing of the mean-element time table, s (the short-period terms have a half-orbit period) ...
TABLE_STEP_S = 20.0
#: ... and at most this many samples per orbital period: above a 10,000 s period (about 3,650 km up) the spacing
#: grows with the period, so the table holds at most ``SAMPLES_PER_PERIOD`` samples per revolution of the horizon
#: whatever the orbit and the Earth model (a period 3e4 times too long, from mu in km^3/s^2, once tabulated
#: 2.1e7 samples, gigabytes). A cubic spline through 500 samples a period interpolates a twice-per-revolution
#: term to 5e-9 of its amplitude (6e-8 with the 270 samples of 20 s in a 5,400 s LEO period).
SAMPLES_PER_PERIOD = 500


def table_step_s(period_s: float) -> float:
    """Spacing of the time table of an orbit of period ``period_s``: ``max(TABLE_STEP_S, period / 500)``, s."""
    return max(TABLE_STEP_S, period_s / SAMPLES_PER_PERIOD)


class LinearTime:
    """The report's ``t = t0 + v / nu0`` (eq. 3.47)."""

    kind = "osculating"

    def __init__(self, t0_s: float, nu0_radps: float, r0_m: float) -> None:
        if not nu0_radps > 0:
            raise ValueError(f"nu0_radps: must be > 0 rad/s, got {nu0_radps}")
        self.t0, self.nu0, self.r0 = float(t0_s), float(nu0_radps), float(r0_m)

    def radius_m(self, t_s) -> float:
        return self.r0

    def v(self, t_s):
        return self.nu0 * (np.asarray(t_s, dtype=float) - self.t0)

    def rate(self, t_s) -> float:
        return self.nu0

    def arc_time(self, t_s: float, dv_rad: float) -> float:
        return float(dv_rad) / self.nu0


class MeanElementTime:
    """``v(t)`` from the mean elements of the planning state (module docstring), tabulated and splined.

    Parameters
    ----------
    state_eci : (6,) inertial state at ``t0_s``, m and m/s.
    t0_s : planning time, s.
    horizon_s : span to tabulate after ``t0_s``, s.
    earth : :class:`sim.core.constants.EarthModel` (mu, Re, J2).

    ``samples`` is the length of the table: ``horizon / table_step_s(period) + 5``, at most
    ``SAMPLES_PER_PERIOD`` per period of the horizon plus 5.
    """

    kind = "mean"

    def __init__(self, state_eci: np.ndarray, t0_s: float, horizon_s: float, earth) -> None:
        mean0 = cartesian_to_mean(np.asarray(state_eci, dtype=float), earth)
        if not np.all(np.isfinite(mean0)):
            raise ValueError("state_eci: the mean elements of the planning state did not converge")
        rates = secular_rates(mean0, earth)
        step = table_step_s(2.0 * np.pi * np.sqrt(mean0[0] ** 3 / earth.mu_m3ps2))
        n = int(np.ceil(horizon_s / step)) + 4
        dt = step * np.arange(-2, n - 1)
        means = mean0[None, :] + dt[:, None] * rates[None, :]
        osc = mean_to_true_latitude_elements(mean_to_osculating(means, earth))
        u, raan, inc = np.unwrap(osc[:, 5]), np.unwrap(osc[:, 4]), osc[:, 3]
        a, ex, ey = osc[:, 0], osc[:, 1], osc[:, 2]
        radius = a * (1.0 - ex * ex - ey * ey) / (1.0 + ex * np.cos(u) + ey * np.sin(u))
        cos_i = np.cos(inc)
        turn = np.concatenate([[0.0], np.cumsum(0.5 * (cos_i[1:] + cos_i[:-1]) * np.diff(raan))])
        v = (u - u[0]) + turn
        v -= np.interp(0.0, dt, v)
        self.t0 = float(t0_s)
        self._v = CubicSpline(self.t0 + dt, v)
        self._dv = self._v.derivative()
        self._t = CubicSpline(v, self.t0 + dt)
        self._r = CubicSpline(self.t0 + dt, radius)
        self.nu0 = float(self._dv(self.t0))
        self.samples = dt.size

    def radius_m(self, t_s) -> float:
        return float(self._r(t_s))

    def v(self, t_s):
        return self._v(t_s)

    def rate(self, t_s) -> float:
        return float(self._dv(t_s))

    def arc_time(self, t_s: float, dv_rad: float) -> float:
        return float(self._t(self._v(t_s) + dv_rad)) - float(t_s)
