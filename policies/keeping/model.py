"""The keeping model shared by the absolute and relative policies: deviations, free drift, responses.

A satellite is compared with a *reference* (its own slot for absolute keeping, the configuration for
relative keeping): a circular orbit of radius ``r0`` whose mean elements move with the J2 secular
rates. The deviation is Baranov's cylindrical state (``sim.kernels.linear``) built from the mean element
differences. Planning uses a grid tied to the reference's argument of latitude:

- burn *slots* every ``1/slots_per_orbit`` of an orbit over ``window_orbits`` orbits, starting at a
  reference ascending-node crossing ``t_w``;
- *checks* at fixed reference phases after ``t_w`` (every quarter orbit at first, then sparser).

Because slots and checks are fixed in the reference's phase, the response matrix (linear model,
Baranov eqs. 1-8/1-9) is the same for every satellite of a shell: it is built once and only the free
drift (a vector) changes per satellite. At a check the tracked outputs are linear in the cylindrical
state (:func:`tracked_from_state`): the mean element differences ``(da, dex, dey, di, draan)`` and the
along-track phase deviation ``a (d alpha + cos i d raan)``.

Free drift adds to the free state transition the response to the constant along-track drag
acceleration ``T = -1/2 rho B v^2 F`` (F: co-rotating atmosphere factor) and the secular drift of
the J2 rates' differences (``sim.kernels.linear.secular_drift_response``).

J2 coupling (:class:`J2Coupling`, :meth:`Grid.response`, :func:`free_drift`). Baranov's model is
Keplerian: after an impulse the mean ``a``, e-vector, ``i`` and node stay where the impulse put them and
only the phase drifts (``-3/2 n da``). Under J2 the element changes an impulse makes also change the secular
rates: ``da`` and ``di`` turn the node and the phase, and the e-vector deviation rotates at the perigee rate.
The planner's response is Baranov's plus the difference between the J2 and the Keplerian state transition
of the impulse's mean-ROE jump, ``[Phi_J2(t - t_j) - Phi_K(t - t_j)] droe_j`` with ``Phi_J2`` the near-
circular secular J2 STM of Koenig, Guffanti & D'Amico (JGCD 40(7), 2017; :func:`sim.kernels.roe.roe_stm_j2`) and
``Phi_K`` its Keplerian part (identity plus ``-3/2 n t`` from ``da`` to ``dlambda``). The tracked outputs
are the mean element differences, i.e. the ROE scaled: ``along = a dlambda``, ``da = a da/a``,
``(dex, dey)``, ``di = dix``, ``draan = diy / sin i``. The free drift is made consistent with the same
coefficients: the e-vector deviation rotates at the perigee rate, and the decay the drag gives ``a``
(``da/dt = 2 T / n``) and the inclination rate the rotating atmosphere (and, for sun-synchronous slots,
the Sun and Moon) gives ``i`` drift the node and the phase as ``t^2 / 2`` (the deviation the satellite
already has is in the secular rate differences, :func:`j2_rate_differences`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.core.constants import EarthModel
from sim.kernels.elements import wrap_pi
from sim.kernels.linear import (
    constant_acceleration_response,
    cylindrical_to_element_differences,
    element_differences_to_cylindrical,
    impulse_response_matrix,
    propagate_free,
    secular_drift_response,
    state_transition_matrix,
)
from sim.kernels.roe import roe_stm_j2
from sim.kernels.secular import secular_rates

OUTPUTS = ("along_m", "da_m", "dex", "dey", "di_rad", "draan_rad")
COMPONENTS = {"r": 0, "t": 1, "n": 2}


def tracked_from_state(x: np.ndarray, r0_m: float, mu_m3ps2: float, i_ref_rad, u_ref_rad) -> np.ndarray:
    """Tracked outputs (..., 6) in :data:`OUTPUTS` order from cylindrical states (..., 6) taken when the
    reference is at argument of latitude ``u_ref_rad`` (broadcast with the states' leading shape).

    The mean element differences come from :func:`sim.kernels.linear.cylindrical_to_element_differences`
    (mean latitude); the along-track output is ``r0 (d alpha + cos i d raan)``.
    """
    d = cylindrical_to_element_differences(r0_m, mu_m3ps2, x, i_ref_rad, u_ref_rad, latitude="mean")
    along = r0_m * (d[..., 5] + np.cos(i_ref_rad) * d[..., 4])
    return np.concatenate([along[..., None], d[..., :5]], axis=-1)


@dataclass(frozen=True)
class J2Coupling:
    """First-order secular J2 coupling of mean element changes into the rates (arrays (n,) or scalars).

    ``raan_per_da`` (1/(m s)) and ``raan_per_i`` (1/s): ``d raan_dot / d a`` and ``d raan_dot / d i``;
    ``phase_per_da`` (1/(m s)) and ``phase_per_i`` (1/s): the same for the phase ``lambda = alpha + cos i_ref
    raan`` (the J2 part only: the Keplerian ``-3/2 n / a`` is Baranov's); ``perigee_radps``: the rotation
    rate of the e-vector (deviation), ``omega_dot``. From the rows of :func:`sim.kernels.roe.roe_stm_j2` (Koenig,
    Guffanti & D'Amico 2017, near-circular): with ``kappa = 3/4 n J2 (Re/a)^2``, ``P = 3 cos^2 i - 1``,
    ``Q = 5 cos^2 i - 1`` ::

        raan_per_da  = 7/2 kappa sin 2i / (a sin i) = 7 kappa cos i / a   (= -7/2 raan_dot / a)
        raan_per_i   = 2 kappa sin^2 i / sin i      = 2 kappa sin i         (= -tan i raan_dot)
        phase_per_da = -7/2 kappa (1 + eta) P / a   = -7 kappa P / a        (eta = 1)
        phase_per_i  = -kappa (4 + 3 eta) sin 2i    = -7 kappa sin 2i
        perigee      = kappa Q

    Examples
    --------
    >>> from sim.core.constants import EarthModel
    >>> c = J2Coupling.at(6928137.0, np.deg2rad(53.0), EarthModel())
    >>> bool(c.raan_per_i > 0), bool(c.perigee_radps > 0)
    (True, True)
    """

    raan_per_da: np.ndarray
    raan_per_i: np.ndarray
    phase_per_da: np.ndarray
    phase_per_i: np.ndarray
    perigee_radps: np.ndarray

    @classmethod
    def at(cls, a_m, i_rad, earth: EarthModel) -> J2Coupling:
        """The coupling about circular references of radius ``a_m`` and inclination ``i_rad`` ((n,) or scalars),
        read off :func:`sim.kernels.roe.roe_stm_j2` at one second (its secular rows are linear in time)."""
        a = np.asarray(a_m, dtype=float)
        i = np.asarray(i_rad, dtype=float)
        chief = np.zeros(np.broadcast_shapes(a.shape, i.shape) + (6,))
        chief[..., 0], chief[..., 3] = a, i
        phi = roe_stm_j2(chief, [1.0], earth)[..., 0, :, :]
        n = np.sqrt(earth.mu_m3ps2 / chief[..., 0] ** 3)
        si = np.sin(chief[..., 3])
        return cls(raan_per_da=phi[..., 5, 0] / (chief[..., 0] * si), raan_per_i=phi[..., 5, 4] / si,
                   phase_per_da=(phi[..., 1, 0] + 1.5 * n) / chief[..., 0], phase_per_i=phi[..., 1, 4],
                   perigee_radps=np.arctan2(phi[..., 3, 2], phi[..., 2, 2]))

    def take(self, idx) -> J2Coupling:
        """The coupling of a subset (arrays indexed by ``idx``)."""
        return J2Coupling(*(np.asarray(v)[idx] for v in (self.raan_per_da, self.raan_per_i, self.phase_per_da,
                                                          self.phase_per_i, self.perigee_radps)))


#: Tracked outputs that belong to the orbital plane (inclination, node): they get the plane horizon.
PLANE_OUTPUTS = (4, 5)


def check_orbits(max_orbits: int, plane_orbits: int = 0) -> np.ndarray:
    """Check times in orbits after the window start: every quarter orbit for 2 orbits (where a burn's
    overshoot peaks), then uniformly to ``max_orbits`` with at most ~64 further rows (so the last
    constrained row is within 1/64 of any horizon: the horizon's end is where the box binds); with
    ``plane_orbits > max_orbits``, 32 more checks up to ``plane_orbits`` for the plane outputs (whose
    horizon is longer, see :meth:`policies.keeping.outputs.BoxedOutputs.plane_horizon`)."""
    step = max(1, int(np.ceil(max_orbits / 64)))
    later = np.arange(3, max_orbits + 1, step, dtype=float)
    out = [np.arange(1, 9) / 4.0, later]
    if plane_orbits > max_orbits:
        out.append(np.linspace(max_orbits, plane_orbits, 33)[1:])
    return np.concatenate(out)


@dataclass(frozen=True)
class Grid:
    """Slot and check grid of one planning problem (model times relative to the window start ``t_w``).

    ``period_s`` is the model period ``2 pi / lambda0``; checks fall on the reference's node.
    ``plane_orbits``: checks beyond ``max_orbits`` up to this many orbits (:func:`check_orbits`), for the plane
    outputs' longer horizon. ``earth``: with it the response includes the secular J2 coupling (see
    :meth:`response`); ``None``: Baranov's Keplerian model alone. ``node_from_da = False`` leaves out the
    node's coupling to ``da`` (see :meth:`response`). ``time_scale``: real seconds per model second (the
    planner's ``lambda0 / (alpha_dot + cos i raan_dot)`` of the reference, which keeps slots and checks at
    fixed reference phases), with which the secular J2 part is evaluated in real time.
    """

    r0_m: float
    mu_m3ps2: float
    i_ref_rad: float
    period_s: float
    slots_per_orbit: int
    window_orbits: int
    max_orbits: int
    plane_orbits: int = 0
    earth: EarthModel | None = None
    node_from_da: bool = True
    time_scale: float = 1.0

    @property
    def slot_times_s(self) -> np.ndarray:
        return np.arange(self.slots_per_orbit * self.window_orbits) * self.period_s / self.slots_per_orbit

    @property
    def slot_u_rad(self) -> np.ndarray:
        return np.mod(2 * np.pi * np.arange(self.slots_per_orbit * self.window_orbits) / self.slots_per_orbit,
                      2 * np.pi)

    @property
    def check_times_s(self) -> np.ndarray:
        return check_orbits(self.max_orbits, self.plane_orbits) * self.period_s

    def response(self, components: tuple[str, ...], outputs: tuple[int, ...] | None = None) -> np.ndarray:
        """Response ``(m, n_out, k, c)`` of the tracked outputs (indices into :data:`OUTPUTS`) to unit
        impulses (per m/s) at the slots, at the checks.

        Baranov's response (eqs. 1-8/1-9) gives the mean element differences an impulse leaves, which are
        constant after its slot in the Keplerian model: the mean-ROE jump ``droe = (da/a, ., dex, dey, di,
        sin i draan)``. With ``earth`` the J2 part of its secular transition is added,
        ``[Phi_J2(t_c - t_j) - Phi_K(t_c - t_j)] droe`` (:func:`sim.kernels.roe.roe_stm_j2` about the circular
        reference; Koenig, Guffanti & D'Amico 2017), so that::

            along += a [-7 kappa P da/a - 7 kappa sin 2i di] dt      (the J2 phase rates of da and di)
            draan += [7/2 kappa sin 2i da/a + 2 kappa sin^2 i di] dt / sin i
            (dex, dey) <- R(kappa Q dt) (dex, dey)                   (the e-vector turns at the perigee rate)

        with ``dt = t_c - t_j > 0``. The checks are at fixed reference phases, i.e. at real times ``time_scale``
        times the model's; the J2 transition is taken over the real interval and the Keplerian one Baranov's
        model has over the model interval, so that the phase drift of ``da`` is the real one (the two differ by
        ``-3/2 n da (time_scale - 1) dt``, the same order as the J2 part). This is what lets an inclination change
        hold a node box (and a sun-synchronous node's local time), and what tells the planner that an
        inclination error left alone keeps moving the node.

        ``node_from_da = False`` drops the ``da`` term of the node (the keeping policies): it is
        ``raan_per_da int da dt = -(raan_per_da / (3/2 n)) (Keplerian along-track drift)``, so while the
        along-track box ``W`` holds it is bounded by ``raan_per_da 2 W / (3/2 n)`` (3e-4 deg for a 10 km box at
        550 km and 53 deg), whereas the ``da`` of one plan, extrapolated over the plane outputs' horizon (which
        is longer than the along-track one, and over which the next along-track plans reverse it), would not be.
        """
        fields = ("dr_m", "dvr_mps", "dvt_mps", "du_rad", "z_m", "vz_mps")
        tc = self.check_times_s
        g = impulse_response_matrix(self.r0_m, self.mu_m3ps2, self.slot_times_s, tc, outputs=fields)
        g = g[..., [COMPONENTS[c] for c in components]]  # (m, 6 fields, k, c)
        u_check = (2 * np.pi * tc / self.period_s)[:, None, None]
        out = tracked_from_state(np.moveaxis(g, 1, -1), self.r0_m, self.mu_m3ps2, self.i_ref_rad, u_check)
        out = np.moveaxis(out, -1, 1)
        if self.earth is not None:
            out = out + self._j2_part(out, tc)
        if outputs is not None:
            out = out[:, list(outputs)]
        return np.ascontiguousarray(out)


    def _j2_part(self, out: np.ndarray, tc: np.ndarray) -> np.ndarray:
        """J2 secular part (m, 6, k, c) of the response to the impulses whose Keplerian response is ``out``."""
        since = tc[:, None] - self.slot_times_s[None, :]  # (m, k) model time
        after = since > 0
        since = np.where(after, since, 0.0)
        chief = np.array([self.r0_m, 0.0, 0.0, self.i_ref_rad, 0.0, 0.0])
        phi = roe_stm_j2(chief, (self.time_scale * since).ravel(), self.earth).reshape(since.shape + (6, 6))
        n = np.sqrt(self.earth.mu_m3ps2 / self.r0_m**3)
        phi[..., 1, 0] += 1.5 * n * since  # the Keplerian drift is Baranov's
        phi = phi - np.eye(6)
        if not self.node_from_da:
            phi[..., 5, 0] = 0.0
        si = np.sin(self.i_ref_rad)
        roe = np.stack([out[:, 1] / self.r0_m, out[:, 0] / self.r0_m, out[:, 2], out[:, 3], out[:, 4],
                        out[:, 5] * si], axis=1)  # (m, 6, k, c): the ROE the impulses left (0 before the slot)
        d = np.einsum("mkij,mjkc->mikc", phi, roe) * after[:, None, :, None]
        return np.stack([self.r0_m * d[:, 1], self.r0_m * d[:, 0], d[:, 2], d[:, 3], d[:, 4], d[:, 5] / si], axis=1)


def deviation_state(mean_sat: np.ndarray, mean_ref: np.ndarray, r0_m: float, mu_m3ps2: float) -> np.ndarray:
    """Cylindrical deviation states (n, 6) of satellites w.r.t. references, from mean elements (n, 6).

    The reference frame is the reference's plane; ``u_ref`` its mean argument of latitude.
    """
    d = np.array(mean_sat, dtype=float) - mean_ref
    d[:, 4:] = wrap_pi(d[:, 4:])
    d[:, 1] = mean_sat[:, 1] - mean_ref[:, 1]
    d[:, 2] = mean_sat[:, 2] - mean_ref[:, 2]
    return element_differences_to_cylindrical(r0_m, mu_m3ps2, d, mean_ref[:, 3], mean_ref[:, 5], latitude="mean")


def drag_along_track_mps2(mean_nonsingular: np.ndarray, ballistic_m2pkg: np.ndarray, atmosphere, earth, t_s: float):
    """Orbit-averaged along-track drag acceleration ``T`` (negative), m/s^2, per satellite (n,)."""
    if atmosphere is None:
        return np.zeros(len(mean_nonsingular))
    a, i = mean_nonsingular[:, 0], mean_nonsingular[:, 3]
    v = np.sqrt(earth.mu_m3ps2 / a)
    rho = atmosphere.density_kgpm3(a - earth.re_m, t_s)
    corot = (1.0 - earth.rotation_radps * a * np.cos(i) / v) ** 2
    return -0.5 * rho * ballistic_m2pkg * v * v * corot


def j2_rate_differences(mean_sat: np.ndarray, mean_ref: np.ndarray, earth) -> tuple[np.ndarray, np.ndarray]:
    """Differences of the secular (alpha, raan) rates not already in the Keplerian linear model.

    ``d_udot`` excludes the Keplerian ``-3/2 n da/a`` (Baranov's model has it); ``d_raandot`` is whole.
    """
    rs = secular_rates(mean_sat, earth)
    rr = secular_rates(mean_ref, earth)
    a_ref = mean_ref[:, 0]
    n_ref = np.sqrt(earth.mu_m3ps2 / a_ref**3)
    kepler = -1.5 * n_ref * (mean_sat[:, 0] - a_ref) / a_ref
    return (rs[:, 5] - rr[:, 5]) - kepler, rs[:, 4] - rr[:, 4]


def free_drift(r0_m: float, mu_m3ps2: float, i_ref_rad: float, t_checks_s: np.ndarray, x_now: np.ndarray,
               drag_t_mps2: np.ndarray, d_udot: np.ndarray, d_raandot: np.ndarray, u_ref_now: np.ndarray,
               d_idot: np.ndarray | None = None, coupling: J2Coupling | None = None) -> np.ndarray:
    """Tracked outputs (n, m, 6) at check times without burns, from deviation states ``x_now`` (n, 6).

    ``t_checks_s`` (n, m) are model times from now, one row per satellite (or (m,) shared by all);
    ``u_ref_now`` (n,) the reference's argument of latitude now (it advances at ``lambda0`` in model time).
    The free motion is Baranov's transition plus the responses to the constant along-track drag and to the
    secular J2 rate differences ``d_udot``, ``d_raandot`` (n,) of the deviation the satellite has now. With
    ``coupling`` (:class:`J2Coupling`, arrays (n,)) the J2 consequences of what changes over the horizon are
    added, with the coefficients of the planner's response (:meth:`Grid.response`): the e-vector deviation
    turns at the perigee rate, ``de(t) = R(omega_dot t) de(0)``; the drag decay ``da/dt = 2 T / lambda0``
    moves node and phase by ``1/2 (d rate / d a) (da/dt) t^2``; and ``d_idot`` (n,), the inclination rate
    of the rotating atmosphere's cross-wind (and of the Sun and Moon), grows ``di`` by ``d_idot t`` and
    moves node and phase by ``1/2 (d rate / d i) d_idot t^2``.
    """
    dt = np.asarray(t_checks_s, dtype=float)
    x = propagate_free(r0_m, mu_m3ps2, x_now, dt)  # shared (m,) times: one transition matrix per time
    dt = np.broadcast_to(dt, (len(x_now), dt.shape[-1]))
    acc = np.zeros((len(x_now), 3))
    acc[:, 1] = drag_t_mps2
    x = x + constant_acceleration_response(r0_m, mu_m3ps2, acc, dt)
    x = x + secular_drift_response(r0_m, mu_m3ps2, d_udot[:, None], d_raandot[:, None], i_ref_rad,
                                   u_ref_now[:, None], dt)
    lam0 = np.sqrt(mu_m3ps2 / r0_m**3)
    out = tracked_from_state(x, r0_m, mu_m3ps2, i_ref_rad, u_ref_now[:, None] + lam0 * dt)
    if coupling is None:
        return out
    n = len(x_now)

    def col(v) -> np.ndarray:  # (n, 1) from an (n,) array or a scalar
        return np.broadcast_to(np.asarray(v, dtype=float), (n,))[:, None]

    de_now = tracked_from_state(x_now, r0_m, mu_m3ps2, i_ref_rad, u_ref_now)[:, 2:4]  # (n, 2)
    rot = col(coupling.perigee_radps) * dt
    cr, sr = np.cos(rot) - 1.0, np.sin(rot)
    out[..., 2] += cr * de_now[:, :1] - sr * de_now[:, 1:]
    out[..., 3] += sr * de_now[:, :1] + cr * de_now[:, 1:]
    half_t2 = 0.5 * dt * dt
    a_dot = (2.0 / lam0) * col(drag_t_mps2)
    idot = col(0.0 if d_idot is None else d_idot)
    out[..., 4] += idot * dt
    out[..., 5] += (col(coupling.raan_per_da) * a_dot + col(coupling.raan_per_i) * idot) * half_t2
    out[..., 0] += r0_m * (col(coupling.phase_per_da) * a_dot + col(coupling.phase_per_i) * idot) * half_t2
    return out


def along_track_drift(r0_m: float, mu_m3ps2: float, i_ref_rad: float, t_checks_s: np.ndarray, x_now: np.ndarray,
                      drag_t_mps2: np.ndarray, d_udot: np.ndarray, d_raandot: np.ndarray,
                      d_idot: np.ndarray | None = None, coupling: J2Coupling | None = None) -> np.ndarray:
    """The along-track output (n, m) of :func:`free_drift` alone, in closed form.

    The along-track output ``r0 (d alpha + cos i d raan)`` of a cylindrical state is
    ``r0 (du - 2 dvr / V0)`` whatever the reference's phase (the equation-of-the-centre term
    ``2 (ex sin u - ey cos u)`` is ``2 dvr / V0``), so each part of the free motion gives it without the
    phase: the transition's rows of ``du`` and ``dvr`` (eq. 1-9) acting on ``x_now``; the constant
    along-track drag ``-(3/2) T t^2`` (its periodic terms cancel, eq. 1-8); the secular J2 rate
    differences ``r0 (d_udot + cos i d_raandot) t``; and with ``coupling`` the J2 phase drift of the drag
    decay and of the turning plane ``r0 (phase_per_da 2 T / lambda0 + phase_per_i d_idot) t^2 / 2``.
    ``t_checks_s`` as in :func:`free_drift`.
    """
    dt = np.asarray(t_checks_s, dtype=float)
    v0 = np.sqrt(mu_m3ps2 / r0_m)
    phi = state_transition_matrix(r0_m, mu_m3ps2, dt)  # (m, 6, 6) shared times, (n, m, 6, 6) per satellite
    row = r0_m * (phi[..., 3, :] - 2.0 * phi[..., 1, :] / v0)  # along-track output per unit initial state
    out = x_now @ row.T if dt.ndim == 1 else np.einsum("nmj,nj->nm", row, x_now)  # (n, m)
    dt = np.broadcast_to(dt, out.shape)
    out = out - 1.5 * drag_t_mps2[:, None] * dt * dt
    out = out + r0_m * (d_udot + np.cos(i_ref_rad) * d_raandot)[:, None] * dt
    if coupling is not None:
        a_dot = 2.0 * np.asarray(drag_t_mps2, dtype=float) / np.sqrt(mu_m3ps2 / r0_m**3)
        rate = coupling.phase_per_da * a_dot
        if d_idot is not None:
            rate = rate + coupling.phase_per_i * d_idot
        out = out + 0.5 * r0_m * np.broadcast_to(rate, (out.shape[0],))[:, None] * dt * dt
    return out


#: Arguments of latitude (half an orbit: the other half mirrors it) at which the ground-track box is
#: constrained; the largest of ``|A sin u + B cos u|`` over six samples is within 1/cos(15 deg) = 3.5 % of the
#: amplitude.
GROUND_TRACK_U_RAD = np.pi * np.arange(6) / 6.0


def ground_track_offset_m(along_m, di_rad, draan_rad, a_m, i_rad, n_radps, u_rad, earth, with_along: bool = True):
    """Cross-track distance (m) of the ground track from the reference's Earth-fixed track at argument of
    latitude ``u_rad`` (first order in the mean element differences, circular orbits).

    A satellite ahead by ``d lambda = along / a`` passes every inertial point ``d lambda / n`` earlier, when
    the Earth has turned ``q d lambda`` less (``q = omega_E / n``): its track is the reference's turned east
    by that angle, which acts like a node shift. With the plane's own offset (``di``, ``draan``) the
    displacement from the reference at ``u`` has the normal component ``a [di sin u - sin i cos u dOmega_E]``
    and the along-track one ``a cos i dOmega_E``, ``dOmega_E = draan + q (d lambda - cos i draan)``; the
    ground track's direction (inertial velocity minus the Earth's rotation) is
    ``(1 - q cos i) T + q sin i cos u N``, so the distance across it, scaled to the ground, is ::

        d(u) = Re [(1 - q cos i) di sin u - sin i cos u ((1 - q cos i) draan + q d lambda)]
               / sqrt((1 - q cos i)^2 + q^2 sin^2 i cos^2 u)

    At the node (``u = 0``) it is the equatorial offset ``-Re sin i ((1 - q cos i) draan + q d lambda) / (...)``;
    at the vertex ``Re di``. ``with_along = False`` drops the along-track (time) part. Shapes: ``along_m``,
    ``di_rad``, ``draan_rad``, ``a_m``, ``i_rad``, ``n_radps`` broadcast together to (...); with ``u_rad`` (K,) the
    result is (..., K).
    """
    def col(x) -> np.ndarray:  # (..., 1): broadcasts against the (K,) latitudes
        return np.asarray(x, dtype=float)[..., None]

    q = earth.rotation_radps / col(n_radps)
    ci, si = np.cos(col(i_rad)), np.sin(col(i_rad))
    u = np.asarray(u_rad, dtype=float)
    cu, su = np.cos(u), np.sin(u)
    f = 1.0 - q * ci
    node = f * col(draan_rad)
    if with_along:
        node = node + q * col(along_m) / col(a_m)
    num = f * col(di_rad) * su - si * cu * node
    return earth.re_m * num / np.sqrt(f * f + (q * si * cu) ** 2)

