"""Veselovskiy's plane-rotation model: variable-mass normal thrust, Kopnin's gamma variables, J2 free flight.

Pure kernels (numpy only) for the on-board algorithm of V. V. Veselovskiy, "A simple algorithm for rotating
the plane of an orbit in the central and noncentral gravitational field of the Earth" (Institute for Space
Research, USSR Academy of Sciences, report Pr-27, 1970; NASA TT F-13,613). Equation numbers below are the
report's. The planner that drives these kernels is :mod:`policies.plane_rotation.planner`.

Variables
---------
The *plane state* of a satellite is the array ``(gamma1, gamma2, gamma3, raan_rad, u_rad)``, shape ``(5,)``:

- ``gamma1 = sin i sin u``, ``gamma2 = sin i cos u``, ``gamma3 = cos i`` (eq. 2.9), with the invariant
  ``gamma1^2 + gamma2^2 + gamma3^2 = 1`` (eq. 2.10). They are the components of the inertial +Z axis in the
  satellite's RTN frame (``z.r_hat``, ``z.t_hat``, ``z.n_hat``), which is why they are regular at i = 0;
- ``raan_rad`` the node, integrated alongside (App. 1, eq. 7);
- ``u_rad`` the argument of latitude *unwrapped* (counts revolutions), ``u = atan2(gamma1, gamma2) mod 2 pi``.

The independent variable ``v`` is the angle the RTN frame has turned about its normal (the true anomaly of
the near-circular reference orbit), tied to time by ``t = t0' v`` with ``t0' = 1 / (sqrt(mu p0) y0^2)``
(eqs. 2.3, 3.47): ``t0'`` is ``1 / nu0_radps`` below.

Equations of the plane (eq. 2.1 in the gamma variables, App. 1 and App. 3, eqs. 1-3, 9)
-----------------------------------------------------------------------------------------
Derived again because the printed ones are partly garbled: the RTN frame turns with angular velocity
``omega = (r a_n / h) r_hat + (h / r^2) n_hat`` (a_n: acceleration along ``n_hat``), so the components of
the fixed +Z axis obey ``d gamma / dt = -omega x gamma``; dividing by ``h / r^2`` (``d/dv``)::

    gamma1' = gamma2
    gamma2' = -gamma1 + gamma3 kappa            kappa = k_z - 2 eps1 gamma1 gamma3
    gamma3' = -gamma2 kappa
    raan'   = gamma1 kappa / (1 - gamma3^2)
    u'      = 1 - gamma3 raan'                  (d v = d u + cos i d raan)

with ``k_z = a_n r^3 / h^2`` the normal "transfer" of eq. 2.2 (``j / (mu y^2)`` for a circular orbit,
``p y = 1``) and ``-2 eps1 gamma1 gamma3`` the normal part of J2 (eq. 3.2, ``k_z = -eps1 sin 2i sin u``),
``eps1 = eps (Re / r0)^2`` (eq. 3.8), ``eps = 3 J2 / 2`` (the report's 0.001623). In a central field a
force along ``r x v`` keeps ``|h|``, ``|r|`` and ``|v|`` unchanged, so a circular orbit stays circular and
these equations (with eps1 = 0) are exact. The report's potential (3.1) prints ``eps1 (1 - 3 sin^2 phi)``
where J2 gives ``eps1 / 3 (1 - 3 sin^2 phi)``; only the normal component above is used.

Thrust (eqs. 2.4, 2.5)
----------------------
``k = k0 / (1 - B tau)``: constant thrust ``F`` on a mass falling at ``mdot = F / (Isp g0)`` gives
``a = F / (m0 - mdot tau) = k0 / (1 - B tau)``, ``k0 = F / m0``, ``B = mdot / m0``; ``tau`` is the burn
clock (0 before switch-on, frozen after cut-off). Its integral is the rocket equation,
``int_0^tau k dtau = -(k0 / B) ln(1 - B tau) = Isp g0 ln(m0 / m)``.

Free flight in the J2 field (section 12, eq. 3.41)
--------------------------------------------------
After cut-off ``gamma1'' = -gamma1 (1 + 2 eps1 gamma3^2)`` (eq. 3.9); with gamma3 frozen at its value at
cut-off, ``K0^2 = 1 + 2 eps1 gamma30^2``, ``M0^2 = gamma10^2 + gamma20^2 / K0^2``,
``tan L0 = K0 gamma10 / gamma20``::

    gamma1 = M0 sin(K0 dv + L0),  gamma2 = M0 K0 cos(K0 dv + L0),
    gamma3^2 = 1 - M0^2 [1 + 2 eps1 gamma30^2 cos^2(K0 dv + L0)]

(the report prints the last as ``gamma3 = ...``: it is ``gamma3^2``, from eq. 2.10), to O(eps1^2) (the
report's bound ``1.24 eps1^2`` over a quarter revolution, section 11). The node (App. 3.6, 3.7):
``raan' = -2 eps1 gamma1^2 gamma3 / (1 - gamma3^2) = -2 eps1 sqrt(1 - M0^2) sin^2 psi + O(eps1^2)``,
``psi = K0 dv + L0``, whose integral from ``dv = 0`` is::

    raan(dv) - raan0 = -(eps1 sqrt(1 - M0^2) / K0) [(psi - L0) - (sin 2 psi - sin 2 L0) / 2]

The printed App. 3.7/3.8 omit the lower limit ``L0`` (the increment must vanish at ``dv = 0``); the root
``sqrt(1 - M0^2)`` carries the sign of ``gamma3`` (a retrograde orbit's node advances).

Prediction and cut-off functional (eqs. 2.7-2.8, 2.16-2.19, 3.42-3.44, App. 3.1-3.5)
-----------------------------------------------------------------------------------
B is where the predicted ground track meets the target latitude ``phi0`` (``gamma1z = sin phi0``) on the
chosen branch (ascending: ``gamma2 > 0``). From eq. 3.43, ``tan(u_B) = tan(psi_B) / K0`` and
``tan(u_B) = gamma1z / sqrt(1 - gamma1z^2 - gamma3^2)``, so (eq. 3.44; the OCR prints a ``+`` where the
difference of the two angles is meant)::

    dv_y = [atan2(K0 gamma1z, +-sqrt(1 - gamma1z^2 - gamma3^2)) - atan2(K0 gamma1, gamma2)] / K0

taken on the revolution of the targeted pass. By default B is put on the free-flight ellipse itself,
``sin psi_B = gamma1z / M0``, which is the same to O(eps1) but keeps B on the target latitude where the
track grazes it (see :func:`predict_encounter`). The satellite's right ascension at B is (App. 3.4)
``lambda_S = raan(dv_y) + atan2(gamma3_B sin psi_B, K0 cos psi_B)``; the target's is
``lambda_P(t) = lon_P + theta(t)`` (eq. 2.17, Earth rotation angle ``theta``). The encounter condition
(eq. 2.18) is that both reach B together::

    J(t) = wrap(lambda_S(B) - lambda_P(t + t0' dv_y)) = 0

(``t0' dv_y`` is the flight time to B; :mod:`policies.plane_rotation.time` offers a sharper relation).

and the miss is the central angle ``Delta`` between the two radius vectors at that time (eq. 2.19,
App. 3.5): ``cos Delta = sqrt((1 - gamma1z^2)(1 - M0^2 sin^2 psi_B)) cos(lambda_S - lambda_P)
+ gamma1z M0 sin psi_B``. The report writes the functional as ``cos Delta - 1 = 0`` (App. 3.2), whose root
is double (``Delta >= 0`` touches zero): the signed ``J`` has the same zero and changes sign there, so it is
the one root-found. With ``eps1 = 0`` all of this is the central-field algorithm of Appendix 1
(``K0 = 1``, ``M0 = sin i``, ``psi = u``, no node motion), as the report notes.
"""

from __future__ import annotations

import numpy as np

from sim.kernels.elements import wrap_pi

#: The report's eps is 3 J2 / 2 (0.001623 for its J2).
EPS_PER_J2 = 1.5
TWO_PI = 2.0 * np.pi


# -- variable-mass thrust (eqs. 2.4, 2.5, 2.20-2.24) ---------------------------------------------------

def thrust_acceleration_mps2(k0_mps2: float, b_per_s: float, tau_s):
    """Thrust acceleration of a satellite of variable mass, ``k = k0 / (1 - B tau)`` (eq. 2.4), m/s^2.

    Parameters
    ----------
    k0_mps2 : thrust over the mass at switch-on, ``F / m0``, m/s^2.
    b_per_s : relative mass flow ``B = mdot / m0 = F / (Isp g0 m0)``, 1/s (0: constant acceleration).
    tau_s : burn clock(s), s, with ``B tau < 1``; scalar or array.
    """
    tau = np.asarray(tau_s, dtype=float)
    if np.any(b_per_s * tau >= 1.0):
        raise ValueError(f"tau_s: burn clock must satisfy B tau < 1 (propellant left), got B = {b_per_s} "
                         f"1/s, max tau = {float(np.max(tau))} s")
    return k0_mps2 / (1.0 - b_per_s * tau)


def burn_clock_s(t_s, t_on_s: float, t_off_s: float):
    """The burn clock ``tau`` of eq. 2.5: 0 before switch-on, ``t - t_on`` during, ``t_off - t_on`` after."""
    return np.clip(np.asarray(t_s, dtype=float) - t_on_s, 0.0, t_off_s - t_on_s)


def burn_impulse_mps(k0_mps2: float, b_per_s: float, tau_s):
    """Velocity increment of a burn of length ``tau``: ``int_0^tau k0 / (1 - B s) ds`` (eq. 2.21), m/s.

    Equals ``-(k0 / B) ln(1 - B tau)`` (the rocket equation ``Isp g0 ln(m0 / m)``), ``k0 tau`` for B = 0.
    """
    tau = np.asarray(tau_s, dtype=float)
    if b_per_s == 0.0:
        return k0_mps2 * tau
    return -(k0_mps2 / b_per_s) * np.log1p(-b_per_s * tau)


def impulse_time_s(impulse_mps, k0_mps2: float, b_per_s: float):
    """Burn time that delivers ``impulse``: the inverse of :func:`burn_impulse_mps` (eq. 2.22), s.

    ``dt = (1 - exp(-P B / k0)) / B``; the limit B -> 0 is ``P / k0`` (eq. 2.24). The report's eq. 2.22 is
    this with ``P = P0 / 2`` (half the first approximation's impulse).
    """
    p = np.asarray(impulse_mps, dtype=float)
    if b_per_s == 0.0:
        return p / k0_mps2
    return -np.expm1(-p * b_per_s / k0_mps2) / b_per_s


def second_switch_on_s(t_on1_s: float, t_off1_s: float, k0_mps2: float, b_per_s: float,
                       variable_mass: bool = True) -> float:
    """Switch-on time of the second approximation: the first burn's impulse centred on ``t_on1``, s.

    The first approximation switches on at the impulsive optimum ``t_on1`` and cuts off at ``t_off1`` with
    impulse ``P0``. The second spreads ``P0`` equally about ``t_on1``: it switches on ``dt`` earlier, where
    ``dt`` delivers ``P0 / 2`` (eqs. 2.20-2.23, ``v_on2 = v_on1 - nu0 dt``). For constant thrust
    (``variable_mass=False``) ``dt = (t_off1 - t_on1) / 2`` (eqs. 2.24-2.26). The printed eq. 2.26,
    ``(3 pi + v_off1 - v_on1) / 2``, has the signs of the burn length swapped: centring needs
    ``(3 pi - (v_off1 - v_on1)) / 2 = v_on1 - (v_off1 - v_on1) / 2`` with ``v_on1 = 3 pi / 2``, the same
    rule as eq. 2.23 (the text's ``v_on2 = v_on1 + dv_on`` counts ``v`` the other way).
    """
    if not t_off1_s >= t_on1_s:
        raise ValueError(f"t_off1_s: must be >= t_on1_s ({t_on1_s} s), got {t_off1_s} s")
    if not variable_mass:
        return t_on1_s - 0.5 * (t_off1_s - t_on1_s)
    p0 = float(burn_impulse_mps(k0_mps2, b_per_s, t_off1_s - t_on1_s))
    return t_on1_s - float(impulse_time_s(0.5 * p0, k0_mps2, b_per_s))


# -- plane state <-> inertial vectors ------------------------------------------------------------------

def plane_state_from_eci(state_eci: np.ndarray) -> np.ndarray:
    """Plane state ``(gamma1, gamma2, gamma3, raan, u)`` from inertial states, ``(6,)`` -> ``(5,)`` or
    ``(n, 6)`` -> ``(n, 5)``; u in [0, 2 pi), raan in [0, 2 pi) (0 for an equatorial orbit)."""
    s = np.asarray(state_eci, dtype=float)
    single = s.ndim == 1
    s = np.atleast_2d(s)
    r, v = s[:, :3], s[:, 3:6]
    rhat = r / np.linalg.norm(r, axis=1, keepdims=True)
    h = np.cross(r, v)
    nhat = h / np.linalg.norm(h, axis=1, keepdims=True)
    that = np.cross(nhat, rhat)
    g1, g2, g3 = rhat[:, 2], that[:, 2], nhat[:, 2]
    raan = np.mod(np.arctan2(nhat[:, 0], -nhat[:, 1]), TWO_PI)
    raan = np.where(np.hypot(nhat[:, 0], nhat[:, 1]) < 1e-14, 0.0, raan)
    u = np.mod(np.arctan2(g1, g2), TWO_PI)
    out = np.stack([g1, g2, g3, raan, u], axis=1)
    return out[0] if single else out


def basis_from_plane_state(ps: np.ndarray) -> np.ndarray:
    """Inertial RTN unit vectors as rows ``(r_hat, t_hat, n_hat)``: ``(5,)`` -> ``(3, 3)``."""
    g1, g2, g3, raan, _ = np.asarray(ps, dtype=float)
    si = np.hypot(g1, g2)
    ci = g3
    u = np.arctan2(g1, g2)
    c_o, s_o, c_u, s_u = np.cos(raan), np.sin(raan), np.cos(u), np.sin(u)
    p = np.array([c_o, s_o, 0.0])
    q = np.array([-s_o * ci, c_o * ci, si])
    rhat = c_u * p + s_u * q
    that = -s_u * p + c_u * q
    return np.stack([rhat, that, np.cross(rhat, that)])


def rotate_plane(ps: np.ndarray, delta_rad: float) -> np.ndarray:
    """Plane state after an impulsive rotation of the velocity by ``delta`` toward ``+n_hat`` (about r_hat).

    ``t_hat -> cos d t_hat + sin d n_hat``, ``n_hat -> -sin d t_hat + cos d n_hat``: the instantaneous
    form of ``gamma2' = k gamma3``, ``gamma3' = -k gamma2``. Needs a non-equatorial result (node defined).
    """
    rhat, that, nhat = basis_from_plane_state(ps)
    c, s = np.cos(delta_rad), np.sin(delta_rad)
    t_new, n_new = c * that + s * nhat, -s * that + c * nhat
    g1, g2, g3 = rhat[2], t_new[2], n_new[2]
    raan = np.mod(np.arctan2(n_new[0], -n_new[1]), TWO_PI)
    u_w = np.arctan2(g1, g2)
    u = ps[4] + wrap_pi(u_w - ps[4])
    return np.array([g1, g2, g3, raan, u])


# -- equations of the plane ----------------------------------------------------------------------------

def plane_rhs(ps: np.ndarray, k_z: float, eps1: float) -> np.ndarray:
    """``d(plane state)/dv`` under normal transfer ``k_z`` and the J2 normal term (module docstring).

    Parameters
    ----------
    ps : (5,) plane state.
    k_z : normal thrust acceleration over ``h^2 / r^3`` (dimensionless; signed along ``r x v``).
    eps1 : ``(3/2) J2 (Re / r0)^2``; 0 for the central field.
    """
    g1, g2, g3 = ps[0], ps[1], ps[2]
    kappa = k_z - 2.0 * eps1 * g1 * g3
    sin2i = max(1.0 - g3 * g3, 1e-300)
    draan = g1 * kappa / sin2i
    return np.array([g2, -g1 + g3 * kappa, -g2 * kappa, draan, 1.0 - g3 * draan])


# -- free flight (eq. 3.41, App. 3.7) ------------------------------------------------------------------

def free_flight_constants(ps: np.ndarray, eps1: float) -> tuple[float, float, float]:
    """``(K0, M0, L0)`` of the free-flight solution from the plane state at its start (eq. 3.41)."""
    g1, g2, g3 = ps[0], ps[1], ps[2]
    k0 = np.sqrt(1.0 + 2.0 * eps1 * g3 * g3)
    m0 = np.sqrt(g1 * g1 + g2 * g2 / (k0 * k0))
    l0 = np.arctan2(k0 * g1, g2)
    return float(k0), float(m0), float(l0)


def _u_of_psi(psi, k0):
    """Argument of latitude on the free-flight ellipse, ``tan u = tan(psi) / K0``, continuous in psi."""
    return psi + wrap_pi(np.arctan2(np.sin(psi), k0 * np.cos(psi)) - psi)


def node_increment_rad(dv, eps1: float, k0: float, m0: float, l0: float, gamma3_sign: float = 1.0):
    """Node regression over free flight ``dv`` (App. 3.7 with its lower limit restored), rad."""
    psi = k0 * np.asarray(dv, dtype=float) + l0
    root = gamma3_sign * np.sqrt(max(1.0 - m0 * m0, 0.0))
    return -(eps1 * root / k0) * ((psi - l0) - 0.5 * (np.sin(2.0 * psi) - np.sin(2.0 * l0)))


def free_flight(ps0: np.ndarray, eps1: float, dv) -> np.ndarray:
    """Plane state after free flight ``dv`` (rad of v) from ``ps0``: eq. 3.41 and App. 3.7.

    Parameters
    ----------
    ps0 : (5,) plane state at the start.
    eps1 : J2 parameter (0: central field, exact Keplerian plane).
    dv : scalar or (k,) angles, rad.

    Returns
    -------
    (5,) or (k, 5) plane states; ``u`` continues ``ps0``'s unwrapped value.
    """
    k0, m0, l0 = free_flight_constants(ps0, eps1)
    d = np.asarray(dv, dtype=float)
    psi = k0 * d + l0
    g1 = m0 * np.sin(psi)
    g2 = m0 * k0 * np.cos(psi)
    sgn = 1.0 if ps0[2] >= 0 else -1.0
    g3 = sgn * np.sqrt(np.maximum(1.0 - m0 * m0 * (1.0 + 2.0 * eps1 * ps0[2] ** 2 * np.cos(psi) ** 2), 0.0))
    raan = ps0[3] + node_increment_rad(d, eps1, k0, m0, l0, sgn)
    u = ps0[4] + _u_of_psi(psi, k0) - _u_of_psi(l0, k0)
    return np.stack([g1, g2, g3, raan, u], axis=-1)


# -- prediction and the cut-off functional -------------------------------------------------------------

def target_pass_u_rad(gamma3: float, gamma1z: float, branch: int, revolution: int) -> float:
    """Unwrapped argument of latitude of the pass over latitude ``asin(gamma1z)``: eq. 2.8 on its branch.

    ``branch`` +1 for the ascending crossing (``gamma2 > 0``), -1 for the descending one; ``revolution``
    the number of whole turns to add. NaN when the orbit does not reach the latitude.
    """
    c2 = 1.0 - gamma1z * gamma1z - gamma3 * gamma3
    if c2 < 0.0:
        return float("nan")
    return float(np.arctan2(gamma1z, branch * np.sqrt(c2)) + TWO_PI * revolution)


def predict_encounter(ps: np.ndarray, eps1: float, gamma1z: float, branch: int, u_target_rad: float,
                      on_ellipse: bool = True) -> dict:
    """Free-flight prediction from ``ps`` to the pass B over the target latitude (eqs. 3.42-3.44, App. 3.4).

    B is located on the free-flight ellipse of eq. 3.41: ``sin psi_B = gamma1z / M0`` (``cos psi_B`` of the
    branch's sign), so that the predicted ``gamma1`` at B is exactly the target's. The report's eq. 3.44
    instead writes ``tan psi_B = K0 gamma1z / sqrt(1 - gamma1z^2 - gamma3^2)`` with ``gamma3`` at cut-off, not
    at B; the two agree to O(eps1), but where the track runs nearly along the latitude circle
    (``sin i`` close to ``|sin phi0|``) the printed form puts B off the target latitude by kilometres
    (measured: ~2 km at i = 51.6 deg, phi0 = -45 deg). ``on_ellipse=False`` gives the printed form.

    Parameters
    ----------
    ps : (5,) current plane state (taken as the initial conditions of free flight).
    eps1 : J2 parameter (0: Appendix 1, central field).
    gamma1z : sine of the target latitude.
    branch : +1 ascending, -1 descending crossing.
    u_target_rad : unwrapped argument of latitude of the targeted pass (selects the revolution; only its
        nearest-revolution value matters).
    on_ellipse : locate B by ``sin psi_B = gamma1z / M0`` (default) or by the printed eq. 3.44.

    Returns
    -------
    dict with ``dv_y`` (rad of v to B; NaN if the orbit misses the latitude), ``lambda_s`` (right ascension
    of the satellite at B, rad, unwrapped near the node), ``gamma1_b`` (``M0 sin psi_B``), ``raan_b``.
    """
    g3 = ps[2]
    c2 = 1.0 - gamma1z * gamma1z - g3 * g3
    if c2 < 0.0:
        nan = float("nan")
        return {"dv_y": nan, "lambda_s": nan, "gamma1_b": nan, "raan_b": nan}
    k0, m0, l0 = free_flight_constants(ps, eps1)
    du = float(np.arctan2(gamma1z, branch * np.sqrt(c2)))
    du = du + TWO_PI * np.round((u_target_rad - du) / TWO_PI) - ps[4]
    if on_ellipse:
        if abs(gamma1z) > m0:
            nan = float("nan")
            return {"dv_y": nan, "lambda_s": nan, "gamma1_b": nan, "raan_b": nan}
        psi = float(np.arcsin(gamma1z / m0))
        dpsi = (psi if branch > 0 else np.pi - psi) - l0
    else:
        dpsi = float(np.arctan2(k0 * gamma1z, branch * np.sqrt(c2)) - l0)
    dpsi = du + float(wrap_pi(dpsi - du))
    dv_y = dpsi / k0
    psi_b = l0 + dpsi
    sgn = 1.0 if g3 >= 0 else -1.0
    g3_b = sgn * np.sqrt(max(1.0 - m0 * m0 * (1.0 + 2.0 * eps1 * g3 * g3 * np.cos(psi_b) ** 2), 0.0))
    raan_b = ps[3] + float(node_increment_rad(dv_y, eps1, k0, m0, l0, sgn))
    lam = raan_b + float(np.arctan2(g3_b * np.sin(psi_b), k0 * np.cos(psi_b)))
    return {"dv_y": dv_y, "lambda_s": lam, "gamma1_b": m0 * float(np.sin(psi_b)), "raan_b": raan_b}


def cutoff_functional(ps: np.ndarray, t_s: float, eps1: float, nu0_radps: float, gamma1z: float, branch: int,
                      u_target_rad: float, target_lon_rad: float, theta0_rad: float,
                      earth_rotation_radps: float, time_of_arc=None,
                      on_ellipse: bool = True) -> tuple[float, float, float, float]:
    """The cut-off functional ``J`` (eq. 2.18 / App. 3.9-12), the miss angle ``Delta``, ``dv_y`` and the
    flight time to B, ``(J_rad, Delta_rad, dv_y_rad, dt_s)``.

    ``J = wrap(lambda_S(B) - lon_P - theta(t + dv_y / nu0))`` with ``theta(t) = theta0 + omega_E t``; the
    satellite and the rotating target reach B together when ``J = 0``. ``Delta`` (eq. 2.19, App. 3.5) is the
    central angle between them at the predicted time, rad. NaNs when the orbit misses the latitude.

    Parameters
    ----------
    ps : (5,) plane state at time ``t_s``.
    t_s : time, s (same origin as ``theta0_rad``).
    nu0_radps : ``1 / t0'``, rate of v, rad/s (the report's time relation ``t = t0' v``).
    time_of_arc : optional callable ``(t_s, dv) -> s``, the flight time over the arc ``dv`` from ``t_s``; it
        replaces ``dv / nu0_radps`` (a more accurate time relation than eq. 3.47).
    on_ellipse : how B is located (see :func:`predict_encounter`).
    target_lon_rad : Earth-fixed east longitude of the target, rad.
    theta0_rad : Earth rotation angle at t = 0, rad.
    earth_rotation_radps : Earth rotation rate (the report's Omega_3), rad/s.
    """
    pred = predict_encounter(ps, eps1, gamma1z, branch, u_target_rad, on_ellipse)
    dv_y = pred["dv_y"]
    if not np.isfinite(dv_y):
        return float("nan"), float("nan"), float("nan"), float("nan")
    dt = dv_y / nu0_radps if time_of_arc is None else time_of_arc(t_s, dv_y)
    lam_p = target_lon_rad + theta0_rad + earth_rotation_radps * (t_s + dt)
    j = float(wrap_pi(pred["lambda_s"] - lam_p))
    g1b = pred["gamma1_b"]
    cos_d = (np.sqrt(max((1.0 - gamma1z**2) * (1.0 - g1b**2), 0.0)) * np.cos(j) + gamma1z * g1b)
    return j, float(np.arccos(np.clip(cos_d, -1.0, 1.0))), dv_y, float(dt)
