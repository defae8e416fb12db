"""The references of keeping: what a satellite is held against, and the forcing of its deviations.

A keeping policy is a :class:`policies.keeping.planner.KeepingPlanner` plus a *reference*
(:class:`KeepingReference`): the mean elements the satellites are compared with now, the along-track
forcing and the plane rates that act on their deviations from it, and (sun-synchronous slots with an LTAN
box) the mean-Sun motion of the reference's node. Two references exist:

- :class:`SlotReference` (absolute keeping): each satellite's nominal slot moved with the J2 secular rates
  (:func:`reference_mean`), the RAAN of sun-synchronous slots on the mean Sun when an LTAN box is held
  (:class:`LtanReference`); the forcing is the satellite's own drag;
- :class:`policies.keeping.common_mode.CommonModeReference` (relative keeping): the slots carried by their
  shell's common mode; the forcing is the drag relative to the shell's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from constellations.sso import third_body_mean_rates
from sim.core.constants import SUN_SYNCHRONOUS_RATE_RADPS
from sim.engine import FleetView
from sim.kernels.elements import wrap_pi
from sim.kernels.secular import secular_rates
from sim.kernels.sun import (
    is_sun_synchronous,
    local_time_of_ascending_node_s,
    ltan_deviation_s,
    sun_right_ascension_in_frame_rad,
)
from sim.propagation.mean import drag_rates


def reference_mean(nominal: np.ndarray, t_s: float, earth) -> np.ndarray:
    """Reference slots at ``t_s`` (n, 6): nominal mean elements moved with the secular rates of the zonal field
    (no drag) of :func:`sim.kernels.secular.secular_rates`.

    ``a`` and ``i`` are constant, node and mean latitude move at their rates; the e-vector, whose rates are
    affine in it (``e' = A e + b``: the perigee's rotation, with zonals about the frozen point), moves on the
    solution of that linear equation, ``e(t) = e* + expm(A t) (e0 - e*)``, ``e* = -A^-1 b`` (the rotation
    about the frozen point of Eckstein & Hechler's near-circular theory; a nominal e-vector that is not frozen
    turns instead of drifting off in a straight line). ``A`` and ``b`` are read off the rates by differences.
    """
    nominal = np.asarray(nominal, dtype=float)
    rates = secular_rates(nominal, earth)
    out = nominal + rates * t_s
    e0 = nominal[:, 1:3]
    if not np.any(e0) and not np.any(rates[:, 1:3]):
        return out  # circular and frozen at e = 0 (J2 alone): nothing turns
    eps = 1e-5
    probe = np.repeat(nominal[:, None, :], 3, axis=1)
    probe[:, :, 1:3] = 0.0
    probe[:, 1, 1] = eps
    probe[:, 2, 2] = eps
    r = secular_rates(probe.reshape(-1, 6), earth).reshape(-1, 3, 6)[:, :, 1:3]
    b = r[:, 0]  # (n, 2)
    p = -(r[:, 2, 0] - b[:, 0]) / eps  # ex' = -p ey + b_x
    q = (r[:, 1, 1] - b[:, 1]) / eps  # ey' = q ex + b_y
    w2 = p * q
    with np.errstate(divide="ignore", invalid="ignore"):
        star = np.stack([np.where(q != 0, -b[:, 1] / q, 0.0), np.where(p != 0, b[:, 0] / p, 0.0)], axis=1)
        w = np.sqrt(np.abs(w2))
        wt = w * t_s
        cos = np.where(w2 > 0, np.cos(wt), np.cosh(wt))
        sinc = np.where(wt > 1e-12, np.where(w2 > 0, np.sin(wt), np.sinh(wt)) / np.where(w > 0, w, 1.0), t_s)
    turning = np.abs(w2) * t_s * t_s > 1e-18  # otherwise the straight line is exact to rounding
    d = e0 - star
    e_t = star + np.stack([cos * d[:, 0] - p * sinc * d[:, 1], q * sinc * d[:, 0] + cos * d[:, 1]], axis=1)
    out[:, 1:3] = np.where(turning[:, None], e_t, out[:, 1:3])
    return out


@dataclass(frozen=True)
class LtanReference:
    """The mean-Sun reference of the sun-synchronous slots (arrays (n,) over the fleet).

    ``sso``: which nominal slots are sun-synchronous (:func:`sim.kernels.sun.is_sun_synchronous`);
    ``ltan0_s``: their nominal mean-solar LTAN at the epoch, s of day; ``raan_rate_offset_radps``: the
    slot's own LTAN drift in the run's theory, ``raan'_zonal + <raan'_third_body> - n_sun`` (zero for a slot
    from :func:`constellations.sso.sun_synchronous_inclination_secular_rad`), added to the planner's node
    drift; ``alpha_rate_offset_radps = -cos i (raan'_zonal - n_sun)``, the mean-latitude rate that keeps the
    along-track reference of :func:`reference_mean`; ``idot_radps``: the year-mean inclination rate of the
    run's third bodies (:func:`constellations.sso.third_body_mean_rates`), added to the planner's
    inclination drift (whose J2 consequence on the node is the t^2 local-time drift of a sun-synchronous
    orbit); ``body_raan_radps``: the third bodies' year-mean node rate alone. Zero where not sun-synchronous.
    """

    sso: np.ndarray
    ltan0_s: np.ndarray
    raan0_rad: np.ndarray
    raan_rate_offset_radps: np.ndarray
    alpha_rate_offset_radps: np.ndarray
    idot_radps: np.ndarray
    body_raan_radps: np.ndarray

    @classmethod
    def build(cls, context) -> LtanReference:
        nominal = np.asarray(context.nominal_mean, dtype=float)
        earth = context.earth
        sso = is_sun_synchronous(nominal, earth)
        ltan0 = np.where(sso, local_time_of_ascending_node_s(nominal[:, 4], context.epoch, 0.0), np.nan)
        zonal = secular_rates(nominal, earth)[:, 4]
        body = np.zeros((len(nominal), 6))
        bodies = tuple(context.third_body)
        rates: dict[tuple, np.ndarray] = {}
        for k in np.flatnonzero(sso) if bodies else ():
            a, e, i = float(nominal[k, 0]), float(np.hypot(nominal[k, 1], nominal[k, 2])), float(nominal[k, 3])
            key = (round(a, 0), round(e, 7), round(i, 8), round(float(ltan0[k]), 0))
            if key not in rates:  # one year-mean per distinct slot orbit (the planes of a shell differ in LTAN)
                rates[key] = third_body_mean_rates(a, e, i, earth, bodies, context.epoch, ltan0[k] / 3600.0)
            body[k] = rates[key]
        off = zonal - SUN_SYNCHRONOUS_RATE_RADPS
        return cls(sso=sso, ltan0_s=ltan0, raan0_rad=nominal[:, 4].copy(),
                   raan_rate_offset_radps=np.where(sso, off + body[:, 4], 0.0),
                   alpha_rate_offset_radps=np.where(sso, -np.cos(nominal[:, 3]) * off, 0.0),
                   idot_radps=np.where(sso, body[:, 3], 0.0), body_raan_radps=np.where(sso, body[:, 4], 0.0))

    def apply(self, ref: np.ndarray, epoch, t_s: float) -> np.ndarray:
        """References (n, 6) with the sun-synchronous slots' RAAN on the mean Sun: the nominal RAAN plus the
        mean Sun's motion since the epoch, the mean latitude moved by ``-cos i`` times the RAAN's change (the
        along-track reference ``alpha + cos i raan`` is kept)."""
        if not np.any(self.sso):
            return ref

        k = self.sso
        sun_moved = sun_right_ascension_in_frame_rad(epoch, t_s, "mean") - sun_right_ascension_in_frame_rad(
            epoch, 0.0, "mean")  # in keepsim's fixed frame, like the local time the box measures
        d = wrap_pi(self.raan0_rad[k] + sun_moved - ref[k, 4])  # |d| < pi for 50 years at 1 % off the Sun's rate
        out = ref.copy()
        out[k, 4] += d
        out[k, 5] -= np.cos(ref[k, 3]) * d
        return out

    def deviation_s(self, raan_rad: np.ndarray, d_raan_rad: np.ndarray, epoch, t_s: float) -> np.ndarray:
        """``ltan_s`` (n,): mean-solar LTAN minus the nominal's at the epoch where sun-synchronous, else the
        RAAN deviation ``d_raan_rad`` from the J2-moved slot in seconds of hour angle."""

        out = np.asarray(d_raan_rad, dtype=float) * 86400.0 / (2 * np.pi)
        if np.any(self.sso):
            out = out.copy()
            out[self.sso] = ltan_deviation_s(raan_rad[self.sso], self.ltan0_s[self.sso], epoch, t_s)
        return out


class KeepingReference(Protocol):
    """What a keeping planner holds its satellites against (the seam between the planner and a policy).

    ``ltan``: the mean-Sun reference of sun-synchronous slots when the reference's node follows the mean Sun
    (its rate offsets enter the planner's drift model), else ``None``.
    """

    ltan: LtanReference | None

    def mean(self, view: FleetView) -> np.ndarray:
        """The satellites' reference mean elements now, (n, 6) nonsingular."""

    def drag_t_mps2(self, view: FleetView, idx: np.ndarray, mean: np.ndarray) -> np.ndarray:
        """Along-track drag acceleration ``T`` (len(idx),) acting on the deviations from the reference, m/s^2."""

    def plane_drag_rates(self, view: FleetView, idx: np.ndarray, mean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(di/dt, draan/dt)`` (len(idx),) the rotating atmosphere gives the deviations' plane, rad/s."""


def orbit_drag_t_mps2(atmosphere, view: FleetView, idx: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """Along-track drag acceleration T (n,) of satellites ``idx`` at their mean elements ``mean``, m/s^2.

    The equivalent constant ``T = (n/2) da/dt`` of the mean propagator's orbit-averaged drag decay
    (:func:`sim.propagation.mean.drag_rates`: the density along the flown, osculating radius, the rotating
    atmosphere's wind), so that the plans make up the decay the satellite has: the density at the mean
    semi-major axis alone (:func:`policies.keeping.model.drag_along_track_mps2`) overestimates it where the
    osculating radius is above the mean one (TerraSAR-X: by 7 %, and every cycle's burn overshot the box and
    was taken back by a retrograde one).
    """
    if atmosphere is None:
        return np.zeros(len(idx))

    ballistic = view.cd_area_m2[idx] / view.mass_kg[idx]
    rates = drag_rates(mean, view.earth, ballistic, atmosphere, view.t_s)
    return 0.5 * np.sqrt(view.earth.mu_m3ps2 / mean[:, 0] ** 3) * rates[:, 0]


def orbit_plane_drag_rates(atmosphere, view: FleetView, idx: np.ndarray, mean: np.ndarray):
    """``(di/dt, draan/dt)`` (n,) the rotating atmosphere gives the planes of satellites ``idx``, rad/s."""
    if atmosphere is None:
        return np.zeros(len(idx)), np.zeros(len(idx))

    rates = drag_rates(mean, view.earth, view.cd_area_m2[idx] / view.mass_kg[idx], atmosphere, view.t_s)
    return rates[:, 3], rates[:, 4]


class SlotReference:
    """Absolute keeping's reference: every satellite's own nominal slot moved with the J2 secular rates
    (:func:`reference_mean`); with ``ltan`` the sun-synchronous slots' RAAN follows the mean Sun
    (:meth:`LtanReference.apply`). The forcing is each satellite's own drag."""

    def __init__(self, atmosphere, ltan: LtanReference | None = None) -> None:
        self.atmosphere = atmosphere
        self.ltan = ltan

    def mean(self, view: FleetView) -> np.ndarray:
        ref = reference_mean(view.nominal_mean, view.t_s, view.earth)
        return ref if self.ltan is None else self.ltan.apply(ref, view.epoch, view.t_s)

    def drag_t_mps2(self, view: FleetView, idx: np.ndarray, mean: np.ndarray) -> np.ndarray:
        return orbit_drag_t_mps2(self.atmosphere, view, idx, mean)

    def plane_drag_rates(self, view: FleetView, idx: np.ndarray, mean: np.ndarray):
        return orbit_plane_drag_rates(self.atmosphere, view, idx, mean)
