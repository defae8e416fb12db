"""Linearised motion about a circular orbit, in Baranov's cylindrical deviations.

Reference: A. Baranov, *Spacecraft Manoeuvring in the Vicinity of a Near-Circular Orbit* (Cambridge
Scholars, 2022), section 1.1: equations in deviations (eqs. 1-5, 1-7), their solution (eq. 1-8,
after El'yasberg 1965) and the dimensionless coefficients k_ij (eq. 1-9).

The reference is a circular orbit of radius ``r0`` with speed ``V0 = sqrt(mu/r0)`` and angular rate
``lambda0 = V0/r0``. The deviation state, in this order and these units, is ::

    x = (dr_m, dvr_mps, dvt_mps, du_rad, z_m, vz_mps)

``dr`` radius deviation (of the projection onto the reference plane), ``dvr``/``dvt`` radial/transverse
velocity deviations, ``du`` angle in the reference plane (``r0 * du`` is the along-track distance,
positive ahead), ``z``/``vz`` out-of-plane distance and rate, positive along the reference angular
momentum (the RTN normal). Perturbing accelerations ``(S, T, W)`` are radial, transverse and normal;
impulses ``(dv_r, dv_t, dv_n)`` are RTN. Eqs. 1-5 and 1-7 read ::

    dvr' = lambda0^2 dr + 2 lambda0 dvt + S      dvt' = -lambda0 dvr + T      dr' = dvr
    du'  = (dvt - lambda0 dr) / r0               z''  = -lambda0^2 z + W

Every coefficient of eqs. 1-8/1-9 as printed was checked against these ODEs and the initial conditions
(tests/kernels/test_linear.py, complex-step derivative); no correction was needed. The closed-form response to
a constant acceleration (:func:`constant_acceleration_response`) is the integral of eq. 1-8 worked out
here, and is checked against both quadrature of eq. 1-8 and integration of eq. 1-5.

Shapes: states ``(6,)`` or ``(n, 6)``; ``r0_m`` is a scalar here except where a docstring says otherwise.
"""

from __future__ import annotations

import numpy as np

STATE_FIELDS = ("dr_m", "dvr_mps", "dvt_mps", "du_rad", "z_m", "vz_mps")
#: Outputs a response matrix can track: the state fields plus ``along_m = r0 * du``.
OUTPUT_FIELDS = (*STATE_FIELDS, "along_m")
DEFAULT_OUTPUTS = ("dr_m", "along_m", "z_m")


def _reference(r0_m, mu_m3ps2: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validated ``(r0, V0, lambda0)`` of the circular reference orbit."""
    r0 = np.asarray(r0_m, dtype=float)
    if not np.all(np.isfinite(r0)) or np.any(r0 < 6.0e6) or np.any(r0 > 5.0e8):
        raise ValueError(f"r0_m: reference radius must be in [6.0e6, 5.0e8] m, got {r0_m}")
    if not (np.isfinite(mu_m3ps2) and mu_m3ps2 > 0):
        raise ValueError(f"mu_m3ps2: must be > 0 m^3/s^2, got {mu_m3ps2}")
    v0 = np.sqrt(mu_m3ps2 / r0)
    return r0, v0, v0 / r0


def _times(t_s, name: str) -> np.ndarray:
    t = np.asarray(t_s, dtype=float)
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name}: times must be finite seconds, got non-finite values")
    return t


def _output_rows(outputs) -> list[int]:
    rows = []
    for name in outputs:
        if name not in OUTPUT_FIELDS:
            raise ValueError(f"outputs: unknown field {name!r}, expected names from {OUTPUT_FIELDS}")
        rows.append(OUTPUT_FIELDS.index(name))
    return rows


def system_matrices(r0_m: float, mu_m3ps2: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of ``x' = A x + B a`` with ``a = (S, T, W)`` in m/s^2 (Baranov eqs. 1-5, 1-7).

    Returns ``A`` (6, 6) in 1/s (and 1/m for the ``du`` row) and ``B`` (6, 3), dimensionless.
    """
    r0, _, lam = (float(v) for v in _reference(r0_m, mu_m3ps2))
    a = np.zeros((6, 6))
    a[0, 1] = 1.0
    a[1, 0], a[1, 2] = lam * lam, 2.0 * lam
    a[2, 1] = -lam
    a[3, 0], a[3, 2] = -lam / r0, 1.0 / r0
    a[4, 5] = 1.0
    a[5, 4] = -lam * lam
    b = np.zeros((6, 3))
    b[1, 0] = b[2, 1] = b[5, 2] = 1.0
    return a, b


def k_coefficients(phi_rad) -> np.ndarray:
    """Baranov's dimensionless coefficients k_ij (eq. 1-9) as matrices, shape ``phi.shape + (6, 6)``.

    They map the dimensionless initial deviations ``(dr0/r0, dvr0/V0, dvt0/V0, du0, z0/r0, vz0/V0)``
    to the same quantities at ``phi = lambda0 t``. Accepts complex ``phi`` (used for complex-step tests).
    """
    phi = np.asarray(phi_rad)
    c, s = np.cos(phi), np.sin(phi)
    k = np.zeros(phi.shape + (6, 6), dtype=np.result_type(phi, float))
    k[..., 0, 0], k[..., 0, 1], k[..., 0, 2] = 2.0 - c, s, 2.0 * (1.0 - c)
    k[..., 1, 0], k[..., 1, 1], k[..., 1, 2] = s, c, 2.0 * s
    k[..., 2, 0], k[..., 2, 1], k[..., 2, 2] = -(1.0 - c), -s, -(1.0 - 2.0 * c)
    k[..., 3, 0], k[..., 3, 1] = -(3.0 * phi - 2.0 * s), -2.0 * (1.0 - c)
    k[..., 3, 2] = -(3.0 * phi - 4.0 * s)
    k[..., 3, 3] = 1.0
    k[..., 4, 4], k[..., 4, 5] = c, s
    k[..., 5, 4], k[..., 5, 5] = -s, c
    return k


def _scales(r0, v0) -> np.ndarray:
    """Diagonal ``D = (r0, V0, V0, 1, r0, V0)`` with ``x = D x_dimensionless``; ``r0.shape + (6,)``."""
    one = np.ones_like(r0)
    return np.stack([r0, v0, v0, one, r0, v0], axis=-1)


def state_transition_matrix(r0_m: float, mu_m3ps2: float, dt_s) -> np.ndarray:
    """Dimensional transition matrix ``Phi(dt)`` with ``x(t0 + dt) = Phi x(t0)``; shape ``dt.shape + (6, 6)``.

    ``Phi_ij = D_i k_ij(lambda0 dt) / D_j`` with ``D = (r0, V0, V0, 1, r0, V0)`` (Baranov eq. 1-9).
    Valid for negative ``dt`` too (backward propagation).
    """
    r0, v0, lam = _reference(r0_m, mu_m3ps2)
    if r0.ndim:
        raise ValueError(f"r0_m: must be a scalar here, got shape {r0.shape}")
    dt = _times(dt_s, "dt_s")
    d = _scales(r0, v0)
    return d[:, None] * k_coefficients(lam * dt) / d[None, :]


def propagate_free(r0_m, mu_m3ps2: float, state, dt_s) -> np.ndarray:
    """Free (unforced) deviation states after ``dt_s``.

    Parameters
    ----------
    r0_m : scalar, or (n,) one reference radius per satellite, m.
    state : (6,) or (n, 6) deviation state at t0 (:data:`STATE_FIELDS`).
    dt_s : (m,) or scalar elapsed times, s; or (n, m), one row of times per state.

    Returns
    -------
    (m, 6) for a single state, (n, m, 6) for n states (a scalar ``dt_s`` drops the m axis).
    """
    r0, v0, lam = _reference(r0_m, mu_m3ps2)
    x = np.asarray(state, dtype=float)
    if x.shape[-1] != 6 or x.ndim not in (1, 2):
        raise ValueError(f"state: expected shape (6,) or (n, 6), got {x.shape}")
    dt = _times(dt_s, "dt_s")
    x2 = np.atleast_2d(x)
    if r0.ndim == 0 and dt.ndim <= 1:  # one reference and shared times: one transition matrix per time
        phi = state_transition_matrix(float(r0), mu_m3ps2, np.atleast_1d(dt))  # (m, 6, 6)
        out = np.moveaxis(phi @ x2.T, -1, 0)  # (n, m, 6)
        out = out[:, 0] if dt.ndim == 0 else out
        return out[0] if x.ndim == 1 else out
    r0b, v0b, lamb = (np.broadcast_to(v, (x2.shape[0],)) for v in (r0, v0, lam))
    d = _scales(r0b, v0b)  # (n, 6)
    dt2 = dt if dt.ndim == 2 else np.atleast_1d(dt)[None, :]  # (n, m) per-state times, or shared (m,)
    k = k_coefficients(lamb[:, None] * dt2)  # (n, m, 6, 6)
    out = np.einsum("ni,nmij,nj->nmi", d, k, x2 / d)
    out = out[:, 0] if dt.ndim == 0 else out
    return out[0] if x.ndim == 1 else out


def impulse_response_matrix(r0_m: float, mu_m3ps2: float, t_impulses_s, t_checks_s,
                            outputs=DEFAULT_OUTPUTS) -> np.ndarray:
    """Linear map from RTN impulses at given times to tracked deviations at check times.

    An impulse ``(dv_r, dv_t, dv_n)`` at ``t_i`` is a jump of ``(dvr, dvt, vz)``; at ``t >= t_i`` its
    effect is the velocity columns of eq. 1-9 at ``phi = lambda0 (t - t_i)``; before ``t_i`` it is zero
    (a check at exactly ``t_i`` sees the post-impulse state).

    Parameters
    ----------
    t_impulses_s : (k,) candidate impulse times, s.
    t_checks_s : (m,) check times, s (same origin).
    outputs : names from :data:`OUTPUT_FIELDS`, default ``("dr_m", "along_m", "z_m")``.

    Returns
    -------
    G : (m, n_out, k, 3) with ``y[c, o] = sum_{j, a} G[c, o, j, a] dv[j, a]`` in the output's unit per
        m/s. ``G.reshape(m * n_out, k * 3)`` is the planner's constraint block (zero where ``t < t_i``).

    Examples
    --------
    >>> g = impulse_response_matrix(6.9e6, 3.986004418e14, [0.0], [5000.0], outputs=("along_m",))
    >>> g.shape
    (1, 1, 1, 3)
    """
    r0, v0, lam = _reference(r0_m, mu_m3ps2)
    if r0.ndim:
        raise ValueError(f"r0_m: must be a scalar here, got shape {r0.shape}")
    ti = np.atleast_1d(_times(t_impulses_s, "t_impulses_s"))
    tc = np.atleast_1d(_times(t_checks_s, "t_checks_s"))
    if ti.ndim != 1 or tc.ndim != 1:
        raise ValueError(f"t_impulses_s, t_checks_s: expected 1-D arrays, got {ti.shape} and {tc.shape}")
    rows = _output_rows(outputs)
    dt = tc[:, None] - ti[None, :]  # (m, k)
    phi = lam * dt
    d = _scales(r0, v0)
    k = k_coefficients(phi)[..., :, [1, 2, 5]]  # velocity columns (m, k, 6, 3)
    full = d[:, None] * k / v0  # per m/s of impulse
    along = r0 * full[..., 3:4, :]
    full = np.concatenate([full, along], axis=-2)[..., rows, :]  # (m, k, n_out, 3)
    full = np.where((dt >= 0.0)[..., None, None], full, 0.0)
    return np.ascontiguousarray(full.transpose(0, 2, 1, 3))


def constant_acceleration_response(r0_m, mu_m3ps2: float, accel_stw_mps2, dt_s) -> np.ndarray:
    """Deviations produced by a constant ``(S, T, W)`` acting from 0 to ``dt`` from a zero state.

    The integrals of eq. 1-8 with constant S, T, W, ``phi = lambda0 dt`` (zero for ``dt <= 0``)::

        dr  = [S (1 - cos phi) + 2 T (phi - sin phi)] / lambda0^2
        dvr = [S sin phi + 2 T (1 - cos phi)] / lambda0
        dvt = -[S (1 - cos phi) + T (phi - 2 sin phi)] / lambda0
        du  = -[2 S (phi - sin phi) + T (3 phi^2 / 2 - 4 (1 - cos phi))] / (lambda0^2 r0)
        z   = W (1 - cos phi) / lambda0^2,        vz = W sin phi / lambda0

    so a constant along-track drag ``T < 0`` gives ``r0 du ~ -(3/2) T t^2`` (forward drift) over many
    revolutions, and a constant radial ``S`` gives a mean radius offset ``S / lambda0^2``.

    Parameters
    ----------
    r0_m : scalar, or (n,) matching ``accel_stw_mps2``.
    accel_stw_mps2 : (3,) or (n, 3) constant accelerations (S, T, W), m/s^2.
    dt_s : (m,) or scalar durations since the acceleration started, s; or (n, m), one row per acceleration.

    Returns
    -------
    (m, 6) for a single acceleration, (n, m, 6) for n (a scalar ``dt_s`` drops the m axis).
    """
    r0, v0, lam = _reference(r0_m, mu_m3ps2)
    acc = np.asarray(accel_stw_mps2, dtype=float)
    if acc.shape[-1] != 3 or acc.ndim not in (1, 2) or not np.all(np.isfinite(acc)):
        raise ValueError(f"accel_stw_mps2: expected finite (3,) or (n, 3) m/s^2, got shape {acc.shape}")
    dt = _times(dt_s, "dt_s")
    a2 = np.atleast_2d(acc)
    r0b, lamb = (np.broadcast_to(v, (a2.shape[0],))[:, None] for v in (r0, lam))
    dt2 = dt if dt.ndim == 2 else np.atleast_1d(dt)[None, :]  # (n, m) per-acceleration times, or shared (m,)
    phi = lamb * np.maximum(dt2, 0.0)  # (n, m)
    s_, t_, w_ = (a2[:, i : i + 1] for i in range(3))
    c, s = np.cos(phi), np.sin(phi)
    lam2 = lamb * lamb
    out = np.stack([
        (s_ * (1.0 - c) + 2.0 * t_ * (phi - s)) / lam2,
        (s_ * s + 2.0 * t_ * (1.0 - c)) / lamb,
        -(s_ * (1.0 - c) + t_ * (phi - 2.0 * s)) / lamb,
        -(2.0 * s_ * (phi - s) + t_ * (1.5 * phi * phi - 4.0 * (1.0 - c))) / (lam2 * r0b),
        w_ * (1.0 - c) / lam2,
        w_ * s / lamb,
    ], axis=-1)
    out = out[:, 0] if dt.ndim == 0 else out
    return out[0] if acc.ndim == 1 else out


def piecewise_acceleration_response_matrix(r0_m: float, mu_m3ps2: float, t_edges_s, t_checks_s,
                                           outputs=DEFAULT_OUTPUTS) -> np.ndarray:
    """Linear map from piecewise-constant ``(S, T, W)`` on intervals to tracked deviations.

    Interval ``j`` is ``[t_edges[j], t_edges[j+1])``; by linearity and time invariance its response
    is ``F(t - t_edges[j]) - F(t - t_edges[j+1])`` with ``F`` from :func:`constant_acceleration_response`.

    Returns (m, n_out, k, 3) for k intervals, in the output's unit per m/s^2.
    """
    edges = np.atleast_1d(_times(t_edges_s, "t_edges_s"))
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError(f"t_edges_s: need >= 2 strictly increasing times, got {edges}")
    tc = np.atleast_1d(_times(t_checks_s, "t_checks_s"))
    rows = _output_rows(outputs)
    r0 = float(_reference(r0_m, mu_m3ps2)[0])
    unit = np.eye(3)
    resp = constant_acceleration_response(r0, mu_m3ps2, unit, (tc[:, None] - edges[None, :]).ravel())
    resp = resp.reshape(3, tc.size, edges.size, 6)  # (axis, m, edge, field)
    resp = np.concatenate([resp, r0 * resp[..., 3:4]], axis=-1)[..., rows]
    cols = resp[:, :, :-1] - resp[:, :, 1:]  # (3, m, k, n_out)
    return np.ascontiguousarray(cols.transpose(1, 3, 2, 0))


def rtn_to_cylindrical(r0_m, mu_m3ps2: float, rel_rtn) -> np.ndarray:
    """Deviation state from an RTN relative state (first order).

    ``rel_rtn`` is ``(x, y, z, x', y', z')``: the deputy's position in the RTN frame of a reference on
    the circular orbit and its velocity seen in that rotating frame (as :func:`sim.kernels.frames.relative_rtn`
    returns). To first order ``dr = x``, ``du = y / r0``, ``dvr = x'``, ``dvt = y' + lambda0 x`` (from
    eq. 1-5, ``r0 du' = dvt - lambda0 dr``), ``z = z``, ``vz = z'``. Shapes ``(6,)`` or ``(n, 6)``.
    """
    r0, _, lam = _reference(r0_m, mu_m3ps2)
    s = np.asarray(rel_rtn, dtype=float)
    if s.shape[-1] != 6:
        raise ValueError(f"rel_rtn: expected shape (6,) or (n, 6), got {s.shape}")
    x, y, z, xd, yd, zd = np.moveaxis(s, -1, 0)
    return np.stack([x, xd, yd + lam * x, y / r0, z, zd], axis=-1)


def cylindrical_to_rtn(r0_m, mu_m3ps2: float, state) -> np.ndarray:
    """Inverse of :func:`rtn_to_cylindrical` (first order); shapes ``(6,)`` or ``(n, 6)``."""
    r0, _, lam = _reference(r0_m, mu_m3ps2)
    s = np.asarray(state, dtype=float)
    if s.shape[-1] != 6:
        raise ValueError(f"state: expected shape (6,) or (n, 6), got {s.shape}")
    dr, dvr, dvt, du, z, vz = np.moveaxis(s, -1, 0)
    return np.stack([dr, r0 * du, z, dvr, dvt - lam * dr, vz], axis=-1)


_LATITUDES = ("true", "mean")


def _latitude_term(latitude: str, ex, ey, cu, su):
    """``u_true - u_mean = 2 (ex sin u - ey cos u)`` to first order in e (equation of the centre)."""
    if latitude not in _LATITUDES:
        raise ValueError(f"latitude: expected one of {_LATITUDES}, got {latitude!r}")
    return 2.0 * (ex * su - ey * cu) if latitude == "mean" else 0.0


def element_differences_to_cylindrical(r0_m, mu_m3ps2: float, d_elements, i_ref_rad, u_ref_rad, *,
                                       latitude: str) -> np.ndarray:
    """Deviation state from nonsingular element differences w.r.t. a circular reference (first order).

    ``d_elements = (da_m, dex, dey, di_rad, draan_rad, du_rad)``: the deputy's elements minus the
    reference's ``(r0, 0, 0, i_ref, raan_ref, u_ref)``, so ``dex, dey`` are the deputy's ``ex, ey``.
    ``latitude`` says what ``du`` is a difference of: ``"true"`` argument of latitude (the convention
    of :mod:`sim.kernels.elements`) or ``"mean"`` one ``argp + M`` (averaged theories, relative orbital
    elements; constant in free motion apart from the Keplerian drift). ``u_ref_rad`` is the
    reference's argument of latitude (from its ascending node) at the epoch of the state::

        dr  = da - r0 (ex cos u + ey sin u)          dvr = V0 (ex sin u - ey cos u)
        dvt = -V0 da / (2 r0) + V0 (ex cos u + ey sin u)
        du  = du_el + cos(i) draan [+ 2 (ex sin u - ey cos u) if latitude == "mean"]
        z   = r0 (di sin u - sin(i) draan cos u)     vz  = V0 (di cos u + sin(i) draan sin u)

    Mean elements give the mean (short-period-free) motion; osculating ones the instantaneous state.
    Shapes ``(6,)`` or ``(n, 6)``; ``i_ref_rad``, ``u_ref_rad`` scalar or ``(n,)``.
    """
    r0, v0, _ = _reference(r0_m, mu_m3ps2)
    e = np.asarray(d_elements, dtype=float)
    if e.shape[-1] != 6:
        raise ValueError(f"d_elements: expected shape (6,) or (n, 6), got {e.shape}")
    da, ex, ey, di, dn, du = np.moveaxis(e, -1, 0)
    cu, su = np.cos(u_ref_rad), np.sin(u_ref_rad)
    ci, si = np.cos(i_ref_rad), np.sin(i_ref_rad)
    ecos = ex * cu + ey * su
    return np.stack([
        da - r0 * ecos,
        v0 * (ex * su - ey * cu),
        v0 * (ecos - da / (2.0 * r0)),
        du + ci * dn + _latitude_term(latitude, ex, ey, cu, su),
        r0 * (di * su - si * dn * cu),
        v0 * (di * cu + si * dn * su),
    ], axis=-1)


def cylindrical_to_element_differences(r0_m, mu_m3ps2: float, state, i_ref_rad, u_ref_rad, *,
                                       latitude: str) -> np.ndarray:
    """Inverse of :func:`element_differences_to_cylindrical` (first order).

    ``da = 2 dr + 2 dvt / lambda0`` (vis-viva), ``e cos = dr / r0 + 2 dvt / V0``, ``e sin = dvr / V0``;
    the plane from ``(z, vz)``. Needs ``|sin(i_ref)| >= 1e-6``: the node of an equatorial reference
    is undefined.
    """
    r0, v0, _ = _reference(r0_m, mu_m3ps2)
    s = np.asarray(state, dtype=float)
    if s.shape[-1] != 6:
        raise ValueError(f"state: expected shape (6,) or (n, 6), got {s.shape}")
    si = np.sin(i_ref_rad)
    if np.any(np.abs(si) < 1e-6):
        raise ValueError(f"i_ref_rad: need |sin(i)| >= 1e-6 (node defined), got {i_ref_rad} rad")
    dr, dvr, dvt, du, z, vz = np.moveaxis(s, -1, 0)
    cu, su = np.cos(u_ref_rad), np.sin(u_ref_rad)
    a_ = dr / r0
    b_ = dvt / v0
    ecos, esin = a_ + 2.0 * b_, dvr / v0
    ex, ey = ecos * cu + esin * su, ecos * su - esin * cu
    zr, vzr = z / r0, vz / v0
    dn = (vzr * su - zr * cu) / si
    return np.stack([
        2.0 * r0 * (a_ + b_),
        ex,
        ey,
        zr * su + vzr * cu,
        dn,
        du - np.cos(i_ref_rad) * dn - _latitude_term(latitude, ex, ey, cu, su),
    ], axis=-1)


def secular_drift_response(r0_m, mu_m3ps2: float, d_udot_radps, d_raandot_radps, i_ref_rad,
                           u_ref_rad, dt_s) -> np.ndarray:
    """Deviation states caused by secular rate differences (e.g. mean J2 drift) after ``dt_s``.

    The mean element differences grow as ``du = d_udot dt`` and ``draan = d_raandot dt`` and are
    mapped with :func:`element_differences_to_cylindrical` at ``u_ref(t) = u_ref_rad + lambda0 dt``: a linear
    along-track drift ``r0 (d_udot + cos i d_raandot) dt`` and a growing out-of-plane oscillation.
    Add it to :func:`propagate_free` for a satellite whose mean J2 rates differ from its reference's
    (the differences of :func:`sim.kernels.secular.secular_rates` at the two mean element sets).
    Returns ``dt.shape + (6,)``.
    """
    _, _, lam = _reference(r0_m, mu_m3ps2)
    dt = _times(dt_s, "dt_s")
    z = np.zeros_like(dt)
    d_el = np.stack([z, z, z, z, d_raandot_radps * dt, d_udot_radps * dt], axis=-1)
    return element_differences_to_cylindrical(r0_m, mu_m3ps2, d_el, i_ref_rad, u_ref_rad + lam * dt,
                                              latitude="mean")
