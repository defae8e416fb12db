"""Whole-fleet propagation as users call it: states in SI, output times, force model, spacecraft.

:func:`propagate_states` wraps :func:`sim.propagation.numerical.propagate_fleet` with what a run needs
around the integrator: packing the spacecraft into runtime parameters, refreshing each satellite's
local density fit when the satellite leaves the altitude span it was made for or the atmosphere's
inputs change, constant-thrust arcs, and (optionally) a surface stop: a satellite found below a floor
altitude is stopped there rather than propagated through the Earth. With third bodies or SRP the
equations depend on time: every caller of :func:`propagate_fleet` packs the lanes' clocks with
:func:`pack_ephemeris_pars`.

Example
-------
>>> import numpy as np
>>> from sim.core.constants import EarthModel
>>> from sim.propagation.fleet import ForceModel, propagate_states
>>> a = 6378137.0 + 550e3; v = np.sqrt(3.986004418e14 / a)
>>> traj = propagate_states(ForceModel(EarthModel(), None), np.array([[a, 0, 0, 0, v, 0]]),
...                         np.array([0.0, 600.0]))
>>> traj.state_eci.shape
(1, 2, 6)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.core.constants import G0_MPS2, EarthModel
from sim.core.time import j2000_tt_s
from sim.forces.atmosphere import Atmosphere, LocalFit
from sim.forces.third_body import check_bodies, inertial_rotation
from sim.kernels.elements import cartesian_to_nonsingular
from sim.kernels.frames import geodetic_lat_lon_height
from sim.propagation.dynamics import Dynamics
from sim.propagation.numerical import DEFAULT_TOL, STATUS_OK, STATUS_REENTERED, propagate_fleet

#: Margin added on each side of a satellite's altitude span when its density fit is made, m.
FIT_MARGIN_M = 5_000.0


@dataclass(frozen=True)
class ForceModel:
    """Force model of a run.

    Attributes
    ----------
    earth : Earth constants (gravity field, shape, rotation).
    atmosphere : density model (None: no drag).
    tol : integrator tolerance.
    third_body : bodies whose point-mass gravity acts, a sub-tuple of :data:`sim.forces.third_body.BODIES`
        in that order (``()``: none).
    srp : solar radiation pressure on (cannonball, conical shadow; per-satellite ``C_R A``).
    epoch : UTC epoch of the run's time 0 (the ephemerides' time origin); required with third bodies or SRP.
    """

    earth: EarthModel
    atmosphere: Atmosphere | None = None
    tol: float = DEFAULT_TOL
    third_body: tuple[str, ...] = ()
    srp: bool = False
    epoch: np.datetime64 | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "third_body", check_bodies(tuple(self.third_body)))
        if (self.third_body or self.srp) and self.epoch is None:
            raise ValueError("epoch: a force model with third bodies or SRP needs the UTC epoch of its time 0")

    @property
    def drag(self) -> bool:
        return self.atmosphere is not None

    @property
    def ephemeris(self) -> bool:
        """Whether the equations of motion depend on time (third bodies or SRP)."""
        return bool(self.third_body) or self.srp

    def dynamics(self, thrust: bool = False, drag_dv: bool = False) -> Dynamics:
        return Dynamics(self.earth, drag=self.drag, thrust=thrust, drag_dv=drag_dv and self.drag,
                        third_body=self.third_body, srp=self.srp)


@dataclass(frozen=True)
class ConstantThrust:
    """Constant thrust over a whole propagation call, per satellite.

    Exactly one of ``thrust_rtn_n`` (direction fixed in the satellite's RTN frame) or ``thrust_eci_n``
    (fixed in the inertial frame) is given, shape (n, 3) in newtons; ``isp_s`` shape (n,) or scalar.
    """

    isp_s: np.ndarray | float
    thrust_rtn_n: np.ndarray | None = None
    thrust_eci_n: np.ndarray | None = None


@dataclass
class Trajectory:
    """Propagation output: ``state_eci`` (n, k, 6) m and m/s at ``t_s`` (k,), ``mass_kg`` (n, k),
    ``drag_dv_mps`` (n, k) or None, ``status`` (n,) codes of :mod:`sim.propagation.numerical`, and with a
    floor altitude ``t_stop_s`` (n,): the time each satellite was found below it, s (NaN: never; None: no floor)."""

    t_s: np.ndarray
    state_eci: np.ndarray
    mass_kg: np.ndarray
    drag_dv_mps: np.ndarray | None
    status: np.ndarray
    t_stop_s: np.ndarray | None = None


def altitude_span_m(state_eci: np.ndarray, earth: EarthModel) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest altitude each osculating orbit reaches, m (shapes (n,)).

    Perigee/apogee of the osculating ellipse; for an ellipsoidal Earth widened by the polar flattening
    the orbit's latitude range sweeps.
    """
    el = cartesian_to_nonsingular(np.atleast_2d(state_eci), earth.mu_m3ps2)
    a, e = el[:, 0], np.hypot(el[:, 1], el[:, 2])
    lo = a * (1.0 - e) - earth.re_m
    hi = a * (1.0 + e) - earth.re_m
    if earth.earth_shape == "ellipsoid":
        sin_i = np.abs(np.sin(el[:, 3]))
        lo = lo + 0.0
        hi = hi + earth.re_m * earth.flattening * sin_i**2
    return lo, hi


def surface_altitude_m(r_eci_m: np.ndarray, earth: EarthModel) -> np.ndarray:
    """Altitude above ``earth``'s shape (sphere: ``|r| - Re``; ellipsoid: geodetic height), m; ``r_eci_m``
    (..., 3) m, the result (...). The height is the same in any frame rotated about the pole (ECI or ECEF)."""
    r = np.asarray(r_eci_m, dtype=float)
    if earth.earth_shape == "ellipsoid":
        return geodetic_lat_lon_height(r, earth.re_m, earth.flattening)[2]
    return np.linalg.norm(r, axis=-1) - earth.re_m


def density_fit(atmosphere: Atmosphere, state_eci: np.ndarray, earth: EarthModel, t_s: float,
                decay_margin_m: float = 0.0) -> LocalFit:
    """Local log-density fit for each satellite over its altitude span (plus margins)."""
    lo, hi = altitude_span_m(state_eci, earth)
    return atmosphere.local_fit(lo - FIT_MARGIN_M - decay_margin_m, hi + FIT_MARGIN_M, t_s)


def pack_drag_pars(fit: LocalFit, drag_coef: np.ndarray) -> np.ndarray:
    """Runtime drag parameters (n, 5): the drag coefficient (``C_D A / m`` without thrust, ``C_D A`` with
    thrust, see :class:`sim.propagation.dynamics.Dynamics`) then the density fit."""
    return np.stack([np.asarray(drag_coef, dtype=float) * np.ones_like(fit.h_ref_m), fit.h_ref_m,
                     fit.c0, fit.c1_per_m, fit.c2_per_m2], axis=1)


def pack_thrust_pars(n: int, thrust: ConstantThrust | None) -> np.ndarray:
    """Runtime thrust parameters (n, 7) in :data:`sim.propagation.dynamics.THRUST_PARS` order."""
    out = np.zeros((n, 7))
    if thrust is None:
        return out
    isp = np.broadcast_to(np.asarray(thrust.isp_s, dtype=float), (n,))
    if np.any(isp <= 0):
        raise ValueError("isp_s: must be > 0 s")
    if (thrust.thrust_rtn_n is None) == (thrust.thrust_eci_n is None):
        raise ValueError("thrust: give exactly one of thrust_rtn_n or thrust_eci_n (N)")
    if thrust.thrust_rtn_n is not None:
        f = np.broadcast_to(np.asarray(thrust.thrust_rtn_n, dtype=float), (n, 3))
        out[:, 0:3] = f
    else:
        f = np.broadcast_to(np.asarray(thrust.thrust_eci_n, dtype=float), (n, 3))
        out[:, 3:6] = f
    out[:, 6] = np.linalg.norm(f, axis=1) / (isp * G0_MPS2)
    return out


def pack_ephemeris_pars(force: ForceModel, t0_s, srp_coef=None) -> np.ndarray:
    """Runtime parameters of the time-dependent terms (n, 10), or (n, 11) with SRP, in
    :attr:`sim.propagation.dynamics.Dynamics.ephemeris_par_names` order; (n, 0) when the force model has none.

    Parameters
    ----------
    force : the force model (its ``epoch`` is the UTC time 0 of ``t0_s``).
    t0_s : (n,) or scalar, each lane's time at its local integrator time 0, s since ``force.epoch``
        (the satellite's own clock); becomes ``t_tt_s = j2000_tt_s(epoch) + t0_s``, the TT seconds since
        J2000 of the ephemerides.
    srp_coef : (n,) or scalar SRP coefficient: ``C_R A / m`` (m^2/kg) without thrust, ``C_R A`` (m^2) with
        thrust (divided by the mass state); needed when ``force.srp``.
    """
    if force.srp and srp_coef is None:
        raise ValueError("srp_coef: a force model with SRP needs C_R A/m (m^2/kg) or C_R A (m^2) per satellite")
    t0, coef = np.broadcast_arrays(np.atleast_1d(np.asarray(t0_s, dtype=float)),
                                   np.atleast_1d(np.asarray(0.0 if srp_coef is None else srp_coef, dtype=float)))
    if t0.ndim != 1:
        raise ValueError(f"t0_s: expected a scalar or an (n,) array of seconds, got shape {t0.shape}")
    if not force.ephemeris:
        return np.zeros((t0.size, 0))

    cols = [j2000_tt_s(force.epoch) + t0, np.broadcast_to(inertial_rotation(force.epoch).reshape(1, 9), (t0.size, 9))]
    if force.srp:
        cols.append(coef)
    return np.column_stack(cols)


def propagate_states(force: ForceModel, state_eci: np.ndarray, t_out_s: np.ndarray,
                     mass_kg: np.ndarray | float = 1.0, cd_area_m2: np.ndarray | float = 0.0,
                     t0_s: float = 0.0, thrust: ConstantThrust | None = None,
                     track_drag_dv: bool = False, refresh_s: float = 86400.0,
                     cr_area_m2: np.ndarray | float = 0.0, floor_altitude_m: float | None = None) -> Trajectory:
    """Propagate every satellite from ``state_eci`` (at time 0 of ``t_out_s``) to each output time.

    Parameters
    ----------
    force : Earth model, atmosphere and tolerance.
    state_eci : (n, 6) inertial states at the first output time ``t_out_s[0]``, m and m/s.
    t_out_s : (k,) increasing output times, s (relative; the first is the initial epoch).
    mass_kg, cd_area_m2 : (n,) or scalar wet mass (kg) and drag coefficient times area (m^2).
    t0_s : time of ``t_out_s[0]`` since the scenario epoch (``force.epoch``: the time origin of
        time-dependent atmospheres and of the Sun and Moon), s.
    thrust : constant thrust applied over the whole span (finite burn), or None.
    track_drag_dv : also integrate the along-track drag impulse.
    refresh_s : longest span a density fit is used before it is redone, s.
    cr_area_m2 : (n,) or scalar radiation-pressure coefficient times sunlit area, m^2 (used with ``force.srp``).
    floor_altitude_m : surface stop, m (None: none, a satellite is propagated through the Earth). A satellite
        whose altitude (:func:`surface_altitude_m`) is below it at an output time or at the end of an integration
        segment stops there: status :data:`~sim.propagation.numerical.STATUS_REENTERED`, NaN rows from that
        output time on, ``t_stop_s`` that time. Segments end at output times, at density-fit refreshes and,
        under drag, before any satellite decays by more than half the fit margin (2.5 km) at its current
        rate, so the check is that fine.
    """
    s0 = np.atleast_2d(np.asarray(state_eci, dtype=float))
    n = s0.shape[0]
    t = np.asarray(t_out_s, dtype=float)
    if t.ndim != 1 or t.size == 0 or np.any(np.diff(t) < 0):
        raise ValueError("t_out_s: must be a non-empty increasing 1-D array of seconds")
    dyn = force.dynamics(thrust=thrust is not None, drag_dv=track_drag_dv)
    n_state = len(dyn.state_names)
    mass = np.broadcast_to(np.asarray(mass_kg, dtype=float), (n,)).copy()
    if np.any(~(mass > 0)):
        raise ValueError("mass_kg: must be > 0 kg")
    y = np.zeros((n, n_state))
    y[:, :6] = s0
    if dyn.thrust:
        y[:, 6] = mass
    cd_area = np.broadcast_to(np.asarray(cd_area_m2, dtype=float), (n,))
    drag_coef = cd_area if dyn.thrust else cd_area / mass
    cr_area = np.broadcast_to(np.asarray(cr_area_m2, dtype=float), (n,))
    srp_coef = cr_area if dyn.thrust else cr_area / mass
    thrust_pars = pack_thrust_pars(n, thrust) if thrust is not None else None
    out = np.full((n, t.size, n_state), np.nan)
    out[:, 0] = y
    status = np.zeros(n, dtype=np.int8)
    t_stop = None if floor_altitude_m is None else np.full(n, np.nan)
    tc = t[0]
    k = 0  # index of the last output written
    while k < t.size - 1:
        live = status == STATUS_OK
        if not np.any(live):
            break
        limit = tc + refresh_s
        parts = []
        t_abs = t0_s + (tc - t[0])  # time of this segment's start since the epoch
        if force.drag:
            fit = density_fit(force.atmosphere, y[live, :6], force.earth, t_abs)
            span = _decay_limited_span_s(fit, y[live], cd_area[live] / mass[live], force.earth)
            limit = min(limit, tc + (fit.valid_until_s - t_abs), tc + span)
            parts.append(pack_drag_pars(fit, drag_coef[live]))
        if thrust_pars is not None:
            parts.append(thrust_pars[live])
        if force.ephemeris:
            parts.append(pack_ephemeris_pars(force, t_abs, srp_coef[live]))
        pars = np.concatenate(parts, axis=1) if parts else None
        j = int(np.searchsorted(t, limit, side="right")) - 1
        if j <= k:
            seg_end, grid = limit, None
        else:
            seg_end, grid = t[j], t[k + 1:j + 1] - tc
        res = propagate_fleet(dyn, y[live], pars, float(seg_end - tc), t_grid_s=grid, tol=force.tol)
        y[live] = res.y_end
        k_seg = k
        if grid is not None:
            seg = np.full((n, grid.size, n_state), np.nan)
            seg[live] = res.y_grid
            out[:, k + 1:j + 1] = seg
            k = j
        st = status[live]
        failed = res.status != STATUS_OK
        st[failed] = res.status[failed]
        status[live] = st
        if floor_altitude_m is not None:
            _stop_below_floor(out, y, status, t_stop, t, k_seg, k, seg_end, floor_altitude_m, force.earth)
        y[status != STATUS_OK] = np.nan
        tc = seg_end
    names = dyn.state_names
    mass_out = out[:, :, names.index("mass_kg")] if dyn.thrust else np.repeat(mass[:, None], t.size, axis=1)
    return Trajectory(t_s=t, state_eci=out[:, :, :6], mass_kg=mass_out,
                      drag_dv_mps=out[:, :, names.index("drag_dv_mps")] if dyn.drag_dv else None, status=status,
                      t_stop_s=t_stop)


def _stop_below_floor(out: np.ndarray, y: np.ndarray, status: np.ndarray, t_stop: np.ndarray, t: np.ndarray,
                      k0: int, k1: int, seg_end: float, floor_m: float, earth: EarthModel) -> None:
    """Stop the live satellites found below ``floor_m`` on the segment's output rows ``k0 + 1 .. k1`` of ``out``
    (n, k, n_state) or at its end ``y`` (n, n_state): NaN rows from the first row below on, status
    ``STATUS_REENTERED``, ``t_stop`` the time of that row (or ``seg_end``). Arrays are updated in place."""
    live = np.flatnonzero(status == STATUS_OK)
    with np.errstate(invalid="ignore"):
        below_rows = surface_altitude_m(out[live, k0 + 1:k1 + 1, :3], earth) < floor_m  # (m, k1 - k0)
        below_end = surface_altitude_m(y[live, :3], earth) < floor_m
    for j in np.flatnonzero(below_rows.any(axis=1) | below_end):
        i = live[j]
        first = k0 + 1 + int(np.argmax(below_rows[j])) if below_rows[j].any() else k1 + 1
        out[i, first:] = np.nan
        t_stop[i] = t[first] if first <= k1 else seg_end
        status[i] = STATUS_REENTERED


def _decay_limited_span_s(fit: LocalFit, y: np.ndarray, ballistic_m2pkg: np.ndarray, earth: EarthModel) -> float:
    """Longest span over which no satellite decays by more than the fit margin (da/dt = -rho B sqrt(mu a))."""
    r = np.linalg.norm(y[:, :3], axis=1)
    h = r - earth.re_m
    rho = fit.density_kgpm3(h)
    b = ballistic_m2pkg
    rate = np.max(rho * b * np.sqrt(earth.mu_m3ps2 * r)) if y.size else 0.0
    return float(0.5 * FIT_MARGIN_M / rate) if rate > 0 else np.inf


def finite_burn_dv_mps(isp_s: float, mass0_kg: float, mass1_kg: float) -> float:
    """Ideal velocity change of a burn, Tsiolkovsky: ``Isp g0 ln(m0/m1)``, m/s."""
    return float(isp_s * G0_MPS2 * np.log(mass0_kg / mass1_kg))
