"""Absolute station keeping: every satellite held near its own reference slot, planned with OSQP.

The reference of a satellite is its nominal slot (mean elements at the epoch) moved with the J2
secular rates and no drag (Baranov's "absolute keeping", ch. 8.2). Tracked deviations (mean
elements, :mod:`policies.keeping.model`):

- along-track ``a (d alpha + cos i d raan)`` inside ``+/- along_track_box_km`` (always);
- semi-major-axis and eccentricity-vector windows (optional);
- inclination and RAAN windows (optional; corrected by normal burns at the right node), or for a
  sun-synchronous orbit a window on the local time of the ascending node against the MEAN Sun:
  ``ltan_dev_s`` is the mean-solar LTAN of the satellite's mean RAAN now minus its nominal slot's at the
  epoch (:func:`constellations.sso.ltan_deviation_s`). For those satellites (nominal mean node rate the
  Sun's mean motion within 1 %, :func:`constellations.sso.is_sun_synchronous`) the reference RAAN moves
  with the mean Sun, not with the J2 rate, and the reference's mean latitude takes the opposite
  ``cos i`` share so that the along-track reference is unchanged; the planner's node drift is then the
  satellite's zonal node rate (plus the year-mean lunisolar one, when the run has third bodies) minus
  ``n_sun``, so a slot whose node rate differs from the Sun's is seen to drift in LTAN. For other
  satellites ``ltan_dev_s`` is the RAAN deviation from the J2-moved slot, in seconds of hour angle;
- the ground-track tube variant for repeat-ground-track orbits: the distance of the ground track from the
  reference's Earth-fixed track at every latitude (:func:`policies.keeping.model.ground_track_offset_m`, from
  ``di``, ``draan`` and the along-track (time) offset turned into longitude by the Earth's rotation), held
  inside ``+/- tube`` at six arguments of latitude per check; tracked as its largest value over the orbit
  (``ground_track_dev_m``, boxed) and its RMS over the orbit (``ground_track_rms_m``).

At every check the free drift of every satellite is predicted with the linear model over a look-ahead
of one check interval plus a lead; a satellite that would leave a box gets a plan: the L1
fuel-optimal impulses (OSQP, :mod:`policies.qp`) in a window of slots that opens shortly before the
predicted exit, subject to every box at every check over the longest horizon one correction allows
(:meth:`AbsolutePolicy._cycle_horizon`; for a start at the box edge it is the parabolic cycle
``T = sqrt(32 W / (3 n |a_dot|))``). Spending the whole box each cycle is what makes the cadence the
parabolic one and the cost the drag make-up.

The planner's model has the J2 coupling of the impulses' element changes into node, perigee and phase
(:meth:`policies.keeping.model.Grid.response`), so a node window sees that an inclination error keeps moving the
node. The plane outputs (i, RAAN, LTAN, the tube's plane part) have their own, longer horizon
(:meth:`AbsolutePolicy._plane_horizon`): the longest time one correction can hold them against the
curvature of their free drift (the cross-wind's and the Sun's and Moon's inclination rate), up to
:data:`PLANE_HORIZON_MAX_S`. Over it, pushing the node back is not a plan (the node drifts out again), and
the L1 plan removes the inclination error that drives it: a window on the node is held by removing its cause.
Normal burns are planned only when a plane output would leave its window within two along-track horizons (a
plan for an along-track exit alone is tangential), and the model's node rate is calibrated on the observed node
(:meth:`AbsolutePolicy._calibrate_node`), so that one plane correction lasts the plane horizon.

If the plan is infeasible or does not converge, the policy falls back to a logged safe action: a
tangential pair that restores the mean semi-major axis to the reference (the deadband action), at the
first pair of slots the burn windows allow (:mod:`policies.keeping.burn_windows`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from constellations.sso import (
    is_sun_synchronous,
    local_time_of_ascending_node_s,
    ltan_deviation_s,
    sun_right_ascension_in_frame_rad,
    third_body_mean_rates,
)
from policies.base import Param, PolicyBase
from policies.keeping.burn_windows import allowed_slots, check_stations, first_allowed_pair, windows_configured
from policies.keeping.lp_plan import l1_plan
from policies.keeping.model import (
    PLANE_OUTPUTS,
    TUBE_U_RAD,
    Grid,
    J2Coupling,
    along_track_drift,
    deviation_state,
    free_drift,
    ground_track_offset_m,
    j2_rate_differences,
)
from policies.qp import L1ImpulsePlanner, QPSettings
from sim.core.constants import SUN_SYNCHRONOUS_RATE_RADPS
from sim.engine import FleetView, ImpulseTable, Plan
from sim.kernels.mean_elements import secular_rates
from sim.propagation.mean import drag_rates

NS = 1_000_000_000
#: Planners of one shell whose reference radii differ by less than this are the same shell moving (m).
STALE_PLANNER_M = 1000.0
#: Plans aim inside the boxes by this factor (the linear model and the ADMM tolerance are not exact).
SAFETY = 0.97
#: OSQP settings of the keeping plans: polishing makes the (LP-like) optimum exact; ADMM only has to
#: find the active set, so moderate tolerances suffice (measured on 400 plans of the 1,584-satellite shell:
#: median ~220 iterations, 99.75 % polished, ~1 ms per plan; over-relaxation alpha = 1 converged fastest).
PLAN_SETTINGS = QPSettings(eps_abs=1e-3, eps_rel=1e-3, eps_prim_inf=1e-4, eps_dual_inf=1e-4, alpha=1.0)
#: Longest horizon of the plane outputs (i, RAAN, LTAN, the tube's plane part), s: with no curvature of the
#: free node drift the plane is held "for ever", which a year stands for (the linear model's J2 coupling is
#: exact to first order, so the horizon is not limited by the model but by what the plan has to know).
PLANE_HORIZON_MAX_S = 365.25 * 86400.0
#: Averaging time of the node-rate calibration (:meth:`AbsolutePolicy._calibrate_node`), s: long against the noise
#: of the mean node (its differences over a check interval), short against a year.
NODE_CALIBRATION_S = 30 * 86400.0


@dataclass(frozen=True)
class AbsoluteConfig:
    along_track_box_m: float
    sma_window_m: float | None
    ecc_window: float | None
    incl_window_rad: float | None
    raan_window_rad: float | None
    ltan_window_s: float | None
    ground_track_tube_m: float | None
    slots_per_orbit: int
    window_orbits: int
    horizon_factor: float
    lead_orbits: float
    max_dv_per_burn_mps: float
    min_burn_spacing_s: float
    no_burn_in_eclipse: bool
    burn_mask_stations_rad: tuple[tuple[float, float, float], ...] | None

    def __post_init__(self) -> None:
        check_stations(self.burn_mask_stations_rad)


def reference_mean(nominal: np.ndarray, t_s: float, earth) -> np.ndarray:
    """Reference slots at ``t_s`` (n, 6): nominal mean elements moved with the secular rates of the zonal field
    (no drag) of :func:`sim.kernels.mean_elements.secular_rates`.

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


def wrap(angle: np.ndarray) -> np.ndarray:
    return np.mod(angle + np.pi, 2 * np.pi) - np.pi


def _third_bodies(context) -> tuple[str, ...]:
    """The run's third bodies, from the context's extras (``third_body``, else the scenario's force model)."""
    if "third_body" in context.extras:
        return tuple(context.extras["third_body"] or ())
    force_model = getattr(context.extras.get("scenario"), "force_model", None)
    return tuple(getattr(force_model, "third_body", None) or ())


@dataclass(frozen=True)
class LtanReference:
    """The mean-Sun reference of the sun-synchronous slots (arrays (n,) over the fleet).

    ``sso``: which nominal slots are sun-synchronous (:func:`constellations.sso.is_sun_synchronous`);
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
        bodies = _third_bodies(context)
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
            epoch, 0.0, "mean")  # in keepsim's fixed frame, like the local time the window measures
        d = wrap(self.raan0_rad[k] + sun_moved - ref[k, 4])  # |d| < pi for 50 years at 1 % off the Sun's rate
        out = ref.copy()
        out[k, 4] += d
        out[k, 5] -= np.cos(ref[k, 3]) * d
        return out

    def deviation_s(self, raan_rad: np.ndarray, d_raan_rad: np.ndarray, epoch, t_s: float) -> np.ndarray:
        """``ltan_dev_s`` (n,): mean-solar LTAN minus the nominal's at the epoch where sun-synchronous, else the
        RAAN deviation ``d_raan_rad`` from the J2-moved slot in seconds of hour angle."""

        out = np.asarray(d_raan_rad, dtype=float) * 86400.0 / (2 * np.pi)
        if np.any(self.sso):
            out = out.copy()
            out[self.sso] = ltan_deviation_s(raan_rad[self.sso], self.ltan0_s[self.sso], epoch, t_s)
        return out


class AbsolutePolicy(PolicyBase):
    """Hold each satellite in its own slot (see the module docstring).

    ==============  =======================================================================
    Tracks          ``along_track_dev_m`` (+ ``a_dev_m``, ``ex_dev``/``ey_dev``, ``i_dev_rad``,
                    ``raan_dev_rad``, ``ltan_dev_s``, ``ground_track_dev_m`` when configured)
    Plans           tangential (and normal, with i/RAAN/LTAN/tube windows) impulses at reference phases
    ==============  =======================================================================
    """

    name = "absolute"
    Config = AbsoluteConfig
    #: Quadratic regulariser of the L1 plan (small: keeps the optimum sparse, one or two burns per cycle).
    REGULARISATION = 1e-3
    #: Plans aim inside the boxes by this factor (the linear model and the ADMM tolerance are not exact).
    SAFETY = SAFETY
    PARAMS = (
        Param("along_track_box_km", 10.0, "half-width of the along-track (argument-of-latitude) box, as a distance",
              lo=0.0, lo_open=True),
        Param("sma_window_km", None, "half-width of the mean semi-major-axis window (optional), km", lo=0.0,
              lo_open=True),
        Param("ecc_window", None, "half-width of the window on each eccentricity-vector component (optional)",
              lo=0.0, lo_open=True),
        Param("incl_window_deg", None, "half-width of the inclination window (optional), deg", lo=0.0,
              lo_open=True),
        Param("raan_window_deg", None, "half-width of the RAAN window (optional), deg", lo=0.0, lo_open=True),
        Param("ltan_window_s", None, "half-width of the local-time-of-ascending-node window (SSO), s", lo=0.0,
              lo_open=True),
        Param("ground_track_tube_m", None, "half-width of the ground-track tube at the equator (RGT orbits), m",
              lo=0.0, lo_open=True),
        Param("slots_per_orbit", 0, "candidate burn slots per orbit, their spacing being the minimum burn spacing "
              "(0: automatic, 2 for along-track/a keeping, 4 with eccentricity or out-of-plane windows)",
              kind="int", lo=0, hi=64),
        Param("window_orbits", 1, "orbits of slots in one plan", kind="int", lo=1, hi=20),
        Param("horizon_factor", 0.99, "plan horizon as a fraction of the longest cycle one correction allows",
              lo=0.1, hi=1.0),
        Param("lead_orbits", 0.5, "orbits before a predicted box exit at which the slot window opens", lo=0.0,
              hi=50.0),
        Param("max_dv_per_burn_mps", 2.0, "largest impulse per slot and component, m/s", lo=0.0, lo_open=True),
        Param("min_burn_spacing_s", 0.0, "minimum time from a plan's last burn to the next plan, s", lo=0.0),
        Param("no_burn_in_eclipse", False, "forbid slots in the Earth's shadow", kind="bool"),
        Param("burn_mask_stations_deg", None, "ground stations [latitude, longitude, minimum elevation] (geodetic, "
              "deg) over which no burn is allowed (a contact mask; give the plans more slots with window_orbits)",
              kind="float_rows", length=3, lo=-180.0, hi=360.0),
    )

    def __init__(self, config: AbsoluteConfig, context) -> None:
        super().__init__(config, context)
        self._busy_until_ns = np.full(len(context.ids), -1, dtype=np.int64)
        n_sat = len(context.ids)
        self._node_bias_radps = np.zeros(n_sat)  # calibrated node-rate error of the model (_calibrate_node)
        self._node_obs = np.full((n_sat, 3), np.nan)  # (t_s, node deviation, model node rate) at the last check
        self._normal_burn_ns = np.full(n_sat, -1, dtype=np.int64)  # last planned normal burn
        self._planners: dict[tuple, tuple[Grid, L1ImpulsePlanner]] = {}
        self._responses: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # id(planner) -> (response, slot weights)
        self._pending_warm: dict[tuple, dict] = {}
        self._events: list[tuple[str, str, str]] = []
        self.n_plans = 0
        self.n_fallbacks = 0
        c = config
        out_of_plane = any(v is not None for v in (c.incl_window_rad, c.raan_window_rad, c.ltan_window_s,
                                                    c.ground_track_tube_m))
        self.components = ("t", "n") if out_of_plane else ("t",)
        # two slots (u = 0, pi) suffice for a and the phase; e and the plane need four (u = 0, pi/2, pi, 3 pi/2)
        auto = 4 if (out_of_plane or getattr(c, "ecc_window", None) is not None) else 2
        self.slots_per_orbit = c.slots_per_orbit or auto
        self._ltan = LtanReference.build(context) if getattr(c, "ltan_window_s", None) is not None else None
        # the Sun's and Moon's year-mean tilt and turn of a sun-synchronous plane, for the plane windows' drift model
        # (with an LTAN window they are in its reference; otherwise the node is held against the zonal rate)
        self._bodies = None
        if self._ltan is None and out_of_plane and _third_bodies(context):
            self._bodies = LtanReference.build(context)

    # ------------------------------------------------------------------ tracked deviations
    def references(self, view: FleetView) -> np.ndarray:
        """The satellites' references now (n, 6) mean elements (overridden by the relative policy); with an
        LTAN window the sun-synchronous slots' RAAN follows the mean Sun (:class:`LtanReference`)."""
        ref = reference_mean(view.nominal_mean, view.t_s, view.earth)
        return ref if self._ltan is None else self._ltan.apply(ref, view.epoch, view.t_s)

    def tracked(self, view: FleetView) -> dict[str, np.ndarray]:
        ref = self.references(view)
        m = view.mean_nonsingular
        d_alpha, d_raan = wrap(m[:, 5] - ref[:, 5]), wrap(m[:, 4] - ref[:, 4])
        along = ref[:, 0] * (d_alpha + np.cos(ref[:, 3]) * d_raan)
        out = {"along_track_dev_m": along}
        c = self.config
        if c.sma_window_m is not None:
            out["a_dev_m"] = m[:, 0] - ref[:, 0]
        if c.ecc_window is not None:
            out["ex_dev"] = m[:, 1] - ref[:, 1]
            out["ey_dev"] = m[:, 2] - ref[:, 2]
        if c.incl_window_rad is not None:
            out["i_dev_rad"] = m[:, 3] - ref[:, 3]
        if c.raan_window_rad is not None:
            out["raan_dev_rad"] = d_raan
        if c.ltan_window_s is not None:
            out["ltan_dev_s"] = self._ltan.deviation_s(m[:, 4], d_raan, view.epoch, view.t_s)
        if c.ground_track_tube_m is not None:
            n = np.sqrt(view.earth.mu_m3ps2 / ref[:, 0] ** 3)
            u = np.linspace(0.0, np.pi, 36, endpoint=False)  # over half an orbit (the other half mirrors it)
            cross = ground_track_offset_m(along, m[:, 3] - ref[:, 3], d_raan, ref[:, 0], ref[:, 3], n, u, view.earth)
            out["ground_track_dev_m"] = np.max(np.abs(cross), axis=-1)
            out["ground_track_rms_m"] = np.sqrt(np.mean(cross * cross, axis=-1))
        return out

    def boxes(self) -> dict[str, float]:
        c = self.config
        out = {"along_track_dev_m": c.along_track_box_m}
        for key, val in (("a_dev_m", c.sma_window_m), ("ex_dev", c.ecc_window), ("ey_dev", c.ecc_window),
                         ("i_dev_rad", c.incl_window_rad), ("raan_dev_rad", c.raan_window_rad),
                         ("ltan_dev_s", c.ltan_window_s), ("ground_track_dev_m", c.ground_track_tube_m)):
            if val is not None:
                out[key] = val
        return out

    # ------------------------------------------------------------------ planning set-up
    def _outputs(self) -> tuple[int, ...]:
        """Indices into :data:`policies.keeping.model.OUTPUTS` of the outputs the plans constrain."""
        c = self.config
        out = [0]
        if c.sma_window_m is not None:
            out.append(1)
        if c.ecc_window is not None:
            out += [2, 3]
        if c.incl_window_rad is not None or c.ground_track_tube_m is not None:
            out.append(4)
        if c.raan_window_rad is not None or c.ltan_window_s is not None or c.ground_track_tube_m is not None:
            out.append(5)
        return tuple(out)

    def _half_widths(self) -> np.ndarray:
        """Box half-widths of the constrained outputs (inf where an output only feeds the tube)."""
        c = self.config
        raan_w = c.raan_window_rad
        if c.ltan_window_s is not None:
            ltan = c.ltan_window_s * 2 * np.pi / 86400.0
            raan_w = ltan if raan_w is None else min(raan_w, ltan)
        table = {0: c.along_track_box_m, 1: c.sma_window_m, 2: c.ecc_window, 3: c.ecc_window,
                 4: c.incl_window_rad, 5: raan_w}
        return np.array([np.inf if table[o] is None else table[o] for o in self._outputs()])

    def _tube(self, tracked: np.ndarray, a0: float, i0: float, lam0: float, earth) -> np.ndarray:
        """Ground-track tube rows (..., 2 K) from (..., outputs) arrays: the cross-track distance at the
        :data:`policies.keeping.model.TUBE_U_RAD` arguments of latitude with the along-track part (rows ``:K``,
        constrained over the along-track horizon) and without it (rows ``K:``, the plane's part, constrained over
        the plane horizon against the tube less the along-track box's share, :meth:`_tube_plane_bound`)."""
        outs = self._outputs()
        along, di, draan = (tracked[..., outs.index(o)] for o in (0, 4, 5))
        full = ground_track_offset_m(along, di, draan, a0, i0, lam0, TUBE_U_RAD, earth)
        plane = ground_track_offset_m(along, di, draan, a0, i0, lam0, TUBE_U_RAD, earth, with_along=False)
        return np.concatenate([full, plane], axis=-1)

    def _tube_plane_bound(self, a0: float, i0: float, lam0: float, earth) -> float:
        """The tube less the largest along-track part the along-track box allows (at the node), m."""
        c = self.config
        share = float(np.max(np.abs(ground_track_offset_m(c.along_track_box_m, 0.0, 0.0, a0, i0, lam0, TUBE_U_RAD,
                                                          earth))))
        return max(c.ground_track_tube_m - share, 0.05 * c.ground_track_tube_m)

    def _plane_horizon(self, d_idot: np.ndarray, coupling: J2Coupling, along_horizon: np.ndarray, a0: float,
                       i0: float, lam0: float, earth) -> np.ndarray:
        """Horizon (n,) of the plane outputs, model s: the longest time one correction can hold them.

        A plan sets both the node's offset and (through ``di``) its rate, so the node deviation after it is a
        parabola of the free drift's curvature ``c = |d raan_dot / d i| |di/dt|`` (di/dt: the cross-wind's and
        the third bodies' inclination rate) and stays in a window ``+/- W`` for at most ``sqrt(16 W / c)``
        (vertex on one edge, both ends on the other: the local-time cycle of a sun-synchronous orbit); the
        inclination itself drifts linearly, ``2 W_i / |di/dt|``. The horizon is ``horizon_factor`` times the
        shortest of those over the configured plane windows, at most :data:`PLANE_HORIZON_MAX_S` and at least
        the along-track horizon.
        """
        c = self.config
        half = dict(zip(self._outputs(), self._half_widths(), strict=True))
        idot = np.abs(np.asarray(d_idot, dtype=float))
        curv = np.abs(coupling.raan_per_i) * idot
        longest = np.full(idot.shape, np.inf)
        node_w = half.get(5, np.inf)
        if c.ground_track_tube_m is not None:
            node_w = min(node_w, self._tube_plane_bound(a0, i0, lam0, earth) / (earth.re_m * abs(np.sin(i0))))
        with np.errstate(divide="ignore"):
            if np.isfinite(node_w):
                longest = np.minimum(longest, np.sqrt(16.0 * self.SAFETY * node_w / curv))
            if np.isfinite(half.get(4, np.inf)):
                longest = np.minimum(longest, 2.0 * self.SAFETY * half[4] / idot)
        return np.maximum(np.minimum(c.horizon_factor * longest, PLANE_HORIZON_MAX_S), along_horizon)

    def _planner(self, a0: float, i0: float, earth, max_orbits: int, plane_orbits: int = 0
                 ) -> tuple[Grid, L1ImpulsePlanner]:
        key = (round(a0, 0), round(i0, 6), max_orbits) + ((plane_orbits,) if plane_orbits > max_orbits else ())
        if key not in self._planners:
            mu = earth.mu_m3ps2
            lam0 = np.sqrt(mu / a0**3)
            rates = secular_rates(np.array([a0, 0.0, 0.0, i0, 0.0, 0.0]), earth)
            grid = Grid(r0_m=a0, mu_m3ps2=mu, i_ref_rad=i0, period_s=2 * np.pi / lam0,
                        slots_per_orbit=self.slots_per_orbit, window_orbits=self.config.window_orbits,
                        max_orbits=max_orbits, plane_orbits=plane_orbits, earth=earth, node_from_da=False,
                        time_scale=float(lam0 / (rates[5] + np.cos(i0) * rates[4])))
            g = grid.response(self.components, self._outputs())
            if self.config.ground_track_tube_m is not None:
                tube = self._tube(np.moveaxis(g, 1, -1), a0, i0, lam0, earth)  # (m, k, c, 2K)
                g = np.concatenate([g, np.moveaxis(tube, -1, 1)], axis=1)
            k = grid.slot_times_s.size
            tilt = 1.0 + 1e-2 * np.arange(k) / max(k - 1, 1)  # prefer early slots among equal-cost plans
            planner = L1ImpulsePlanner(g, regularisation=self.REGULARISATION, settings=PLAN_SETTINGS,
                                       slot_weights=tilt)
            warm = self._pending_warm.pop(key, None)
            if warm is not None:  # resumed run: continue from the checkpointed warm start (bit-identical plans)
                planner._qp.set_warm_start(np.asarray(warm["x"]), np.asarray(warm["y"]))
                planner._sv = float(warm["sv"])
            self._evict_stale_planners(key)
            self._planners[key] = (grid, planner)
            self._responses[id(planner)] = (g, tilt)
        return self._planners[key]

    def _evict_stale_planners(self, key: tuple) -> None:
        """Forget the planners (and checkpointed warm starts) of the same shell at a reference radius within
        :data:`STALE_PLANNER_M` of ``key``'s: a reference that moves (the relative policy's common a decays
        every check) would otherwise leave one planner per metre behind, in memory and in every checkpoint.
        Shells further apart keep their own. The rule depends only on the keys, so a resumed run evicts
        exactly as the uninterrupted one did (its warm starts are those of the live planners)."""
        def stale(other: tuple) -> bool:
            return other != key and other[1:] == key[1:] and abs(other[0] - key[0]) < STALE_PLANNER_M
        for other in [k for k in self._planners if stale(k)]:
            _grid, planner = self._planners.pop(other)
            self._responses.pop(id(planner), None)
        for other in [k for k in self._pending_warm if stale(k)]:
            del self._pending_warm[other]

    def _exact_plan(self, planner: L1ImpulsePlanner, free: np.ndarray, bound: np.ndarray, dv_max: np.ndarray,
                    slots_ok):
        """The plan as an exact LP (:func:`policies.keeping.lp_plan.l1_plan`), for a problem ADMM did not finish."""
        g, tilt = self._responses[id(planner)]
        return l1_plan(g, free, -self.SAFETY * bound, self.SAFETY * bound, dv_max, slots_ok, tilt)

    def _cycle_horizon(self, along_at_window_m: np.ndarray, drag_t_mps2: np.ndarray, fallback_s: float) -> np.ndarray:
        """Longest time (n,) one correction can keep the along-track deviation in the box (model time).

        With constant decay the deviation is a parabola of curvature ``3 |T|`` (T the along-track drag
        acceleration): starting at ``lambda_w``, the best burn puts the vertex on the back edge ``-W``
        and the next forward exit comes ``sqrt(2 (lambda_w + W) / (3|T|)) + sqrt(4 W / (3|T|))`` later
        (for ``lambda_w = W`` this is the parabolic cycle). The plan's horizon is that times
        ``horizon_factor``: the minimum-fuel plan over it then spends the whole box. Without drag it is
        ``fallback_s``.
        """
        w = self.SAFETY * self.config.along_track_box_m  # the box the plan aims at
        drag = np.asarray(drag_t_mps2, dtype=float)
        curv = 3.0 * np.abs(drag)
        # a push (T > 0: less drag than the configuration) mirrors the parabola: exit at the back edge
        lam_w = np.clip(np.where(drag < 0, along_at_window_m, -np.asarray(along_at_window_m)), -w, w)
        with np.errstate(divide="ignore"):
            cycle = np.sqrt(2 * (lam_w + w) / curv) + np.sqrt(4 * w / curv)
        return np.where(curv > 0, self.config.horizon_factor * cycle, fallback_s)

    # ------------------------------------------------------------------ planning
    def check(self, view: FleetView) -> Plan:
        active = np.flatnonzero(view.active & (view.propellant_kg > 0) & (self._busy_until_ns < view.t_ns))
        if active.size == 0:
            return Plan()
        ref = self.references(view)[active]
        mean = view.mean_nonsingular[active]
        ok = np.all(np.isfinite(mean), axis=1) & np.all(np.isfinite(ref), axis=1)
        active, ref, mean = active[ok], ref[ok], mean[ok]
        # shells of one reference radius and inclination share a planner (in order of first appearance)
        keys = np.stack([np.round(ref[:, 0], 0), np.round(ref[:, 3], 6)], axis=1)
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        rows = []
        for g in np.argsort(first):
            members = np.flatnonzero(inverse.ravel() == g)
            rows += self._plan_group(view, active[members], ref[members], mean[members])
        return Plan(impulses=ImpulseTable.from_rows(rows))

    def _plan_group(self, view: FleetView, idx: np.ndarray, ref: np.ndarray, mean: np.ndarray) -> list[dict]:
        """Plan every satellite of one reference shell that would leave a box before the next check.

        Times: the linear model runs in *model time* (its phase ``phi = lambda0 t``); the reference's
        argument of latitude advances at the J2 rate ``u_dot``, so real time = model time
        ``* lambda0 / u_dot`` keeps the slots and checks at the intended reference phases.
        """
        earth = view.earth
        c = self.config
        mu = earth.mu_m3ps2
        a0, i0 = float(ref[0, 0]), float(ref[0, 3])
        lam0 = float(np.sqrt(mu / a0**3))
        period = 2 * np.pi / lam0
        rates = secular_rates(ref, earth)
        to_real = lam0 / (rates[:, 5] + np.cos(ref[:, 3]) * rates[:, 4])  # real s per model s
        x_now = deviation_state(mean, ref, a0, mu)
        drag_t = self.drag_accel(view, idx, mean)
        d_udot, d_raandot = j2_rate_differences(mean, ref, earth)
        if self._ltan is not None:  # the sun-synchronous references' node moves at n_sun, not at the J2 rate
            d_udot = d_udot + self._ltan.alpha_rate_offset_radps[idx]
            d_raandot = d_raandot + self._ltan.raan_rate_offset_radps[idx]
        outs = list(self._outputs())
        coupling = J2Coupling.at(ref[:, 0], ref[:, 3], earth)
        # the node's J2 coupling to da is left out of the plans (see Grid.response): take the current da's out of
        # the node rate difference too
        d_raandot = d_raandot - coupling.raan_per_da * (mean[:, 0] - ref[:, 0])
        plane = {"coupling": J2Coupling(0.0 * coupling.raan_per_da, coupling.raan_per_i, coupling.phase_per_da,
                                        coupling.phase_per_i, coupling.perigee_radps)}
        has_plane = any(o in outs for o in PLANE_OUTPUTS)
        if has_plane:  # the cross-wind of the rotating atmosphere turns the plane
            d_idot, d_raandot_drag = self.plane_drag_rates(view, idx, mean)
            if self._ltan is not None:  # and the Sun's and Moon's year-mean tilt of a sun-synchronous plane
                d_idot = d_idot + self._ltan.idot_radps[idx]
            if self._bodies is not None:  # (the node: in the LTAN reference's rate offset, otherwise here)
                d_idot = d_idot + self._bodies.idot_radps[idx]
                d_raandot = d_raandot + self._bodies.body_raan_radps[idx]
            d_raandot = d_raandot + d_raandot_drag
            plane["d_idot"] = d_idot
            d_raandot = d_raandot + self._calibrate_node(view.t_s, idx, wrap(mean[:, 4] - ref[:, 4]), d_raandot)
        half = self._half_widths()
        u_now = np.mod(ref[:, 5], 2 * np.pi)
        node = np.mod(-u_now, 2 * np.pi) / lam0  # model time to the reference's next node
        # 1) who would leave a box before the next check (+ lead)? probe every quarter orbit
        lookahead = self.context.check_interval_s + (c.lead_orbits + 2) * period
        n_probe = int(np.ceil(4 * lookahead / period)) + 1
        t_probe = 0.25 * period * np.arange(n_probe)  # shared by the shell's satellites
        probe = self._drift(outs, a0, mu, i0, t_probe, x_now, drag_t, d_udot, d_raandot, u_now, plane)
        outside = np.any(np.abs(probe) > self.SAFETY * half, axis=2)  # act before the aimed-at box is left
        if c.ground_track_tube_m is not None:
            tube_probe = self._tube(probe, a0, i0, lam0, earth)[..., :TUBE_U_RAD.size]
            outside |= np.any(np.abs(tube_probe) > self.SAFETY * c.ground_track_tube_m, axis=2)
        first = np.argmax(outside, axis=1)
        first_exit = np.where(outside.any(axis=1), t_probe[first] * to_real, np.inf)
        due = np.flatnonzero(first_exit <= lookahead)
        if due.size == 0:
            return []
        # whose plane (i, node, the tube's plane part) would leave its window soon: only their plans burn normal;
        # the others' plans (along-track exits) leave the plane to the plane's own plans, each of which holds it
        # over the plane horizon with one correction (re-planning the plane at every along-track plan would
        # restart that horizon each time and pay its first step again and again)
        plane_cols = np.array([o in PLANE_OUTPUTS for o in outs])
        plane_out = np.zeros(outside.shape, dtype=bool)
        if plane_cols.any():
            plane_out |= np.any(np.abs(probe[..., plane_cols]) > self.SAFETY * half[plane_cols], axis=2)
        if c.ground_track_tube_m is not None:
            plane_part = self._tube(probe, a0, i0, lam0, earth)[..., TUBE_U_RAD.size:]
            plane_out |= np.any(np.abs(plane_part) > self.SAFETY * self._tube_plane_bound(a0, i0, lam0, earth), axis=2)
        plane_now = plane_out[due].any(axis=1)
        plane_sub = {k: (v.take(due) if isinstance(v, J2Coupling) else v[due]) for k, v in plane.items()}
        # 2) one plan per due satellite, all with the shell's cached planner
        w = c.along_track_box_m
        curv = np.maximum(3.0 * np.abs(drag_t[due]), 1e-30)
        longest = float(np.max(2.0 * np.sqrt(8.0 * w / curv)))
        max_orbits = int(min(4096, 2 ** np.ceil(np.log2(max(16.0, min(longest, 1e12) / period)))))
        plane_orbits = 0
        if has_plane:  # the plane outputs' horizon (before the window opens: the lead does not change it much)
            h_along = self._cycle_horizon(probe[due, 0, 0], drag_t[due], max_orbits * period)
            h_plane = self._plane_horizon(plane_sub["d_idot"], coupling.take(due), h_along, a0, i0, lam0, earth)
            plane_orbits = int(min(8192, 2 ** np.ceil(np.log2(max(1.0, float(np.max(h_plane)) / period)))))
        grid, planner = self._planner(a0, i0, earth, max_orbits, plane_orbits)
        tc = grid.check_times_s
        start = np.maximum(first_exit[due] / to_real[due] - (c.lead_orbits + 1.0) * period, 60.0 / to_real[due])
        leads = node[due] + np.ceil(np.maximum(start - node[due], 0.0) / period) * period  # windows open at a node
        frees = self._drift(outs, a0, mu, i0, leads[:, None] + tc[None, :], x_now[due], drag_t[due], d_udot[due],
                            d_raandot[due], u_now[due], plane_sub)
        horizons = self._cycle_horizon(frees[:, 0, 0], drag_t[due], max_orbits * period)
        plane_h = (self._plane_horizon(plane_sub["d_idot"], coupling.take(due), horizons, a0, i0, lam0, earth)
                   if has_plane else horizons)
        bounds = np.broadcast_to(half, (due.size, tc.size, half.size)).copy()
        is_plane = np.array([o in PLANE_OUTPUTS for o in outs])
        is_tube = np.zeros(len(outs), dtype=bool)
        if c.ground_track_tube_m is not None:
            k_u = TUBE_U_RAD.size
            frees = np.concatenate([frees, self._tube(frees, a0, i0, lam0, earth)], axis=2)
            tube_b = np.concatenate([np.full(k_u, c.ground_track_tube_m),
                                     np.full(k_u, self._tube_plane_bound(a0, i0, lam0, earth))])
            bounds = np.concatenate([bounds, np.broadcast_to(tube_b, (due.size, tc.size, 2 * k_u))], axis=2)
            is_plane = np.concatenate([is_plane, np.arange(2 * k_u) >= k_u])
            is_tube = np.concatenate([is_tube, np.ones(2 * k_u, dtype=bool)])

        def cut(b: np.ndarray, h_along: np.ndarray, h_plane: np.ndarray) -> None:
            """No rows of ``b`` (B, m, rows) beyond the along-track / plane horizons (B,) of their output kind."""
            b[(tc[None, :] > h_along[:, None])[:, :, None] & ~is_plane[None, None, :]] = np.inf
            b[(tc[None, :] > h_plane[:, None])[:, :, None] & is_plane[None, None, :]] = np.inf

        cut(bounds, horizons, plane_h)
        # a plane output that would leave its window within two along-track horizons (before the plan after next)
        # is planned now, while a correction limited per slot (max_dv_per_burn_mps) can still be completed by the
        # next plan
        soon = (tc[None, :] <= 2.0 * horizons[:, None])[:, :, None] & is_plane[None, None, :]
        plane_now |= np.any(soon & (np.abs(frees) > self.SAFETY * bounds), axis=(1, 2))
        # aim at SAFETY x box, except over the first two orbits: there the deviation the satellite already has
        # cannot be undone at once, so it may stay where it is (but not grow), or within the box itself (a
        # deviation far outside, e.g. an injection error, is then removed at the best slots of the window, not
        # at the first ones)
        early = tc <= 2 * period
        now_dev = np.abs(frees[:, 0]) / np.where(np.isfinite(bounds[:, 0]), bounds[:, 0], np.inf)  # fraction of box
        relief = np.maximum(now_dev, self.SAFETY) / self.SAFETY
        bounds[:, early] = bounds[:, early] * relief[:, None, :]
        dv_max = np.full((due.size, grid.slot_times_s.size, len(self.components)), c.max_dv_per_burn_mps)
        if "n" in self.components:  # plans for an along-track exit alone: tangential, the plane left alone
            dv_max[~plane_now, :, self.components.index("n")] = 0.0
            # (and no tube rows: the tube's along-track share is the along-track box; its plane part, which
            # tangential burns cannot move, is the plane plans')
            bounds[np.ix_(~plane_now, np.arange(tc.size), np.flatnonzero(is_plane | is_tube))] = np.inf
        allowed = None
        if windows_configured(c):
            allowed = np.stack([self._allowed_slots(view, int(idx[j]), leads[jj] * to_real[j], grid, to_real[j])
                                for jj, j in enumerate(due)])
        plans = planner.solve_many(frees, -self.SAFETY * bounds, self.SAFETY * bounds, dv_max, allowed)
        rows: list[dict] = []
        for jj, j in enumerate(due):
            k = int(idx[j])
            lead = float(leads[jj])
            free, bound, plan = frees[jj], bounds[jj], plans[jj]
            t_w_ns = view.t_ns + int(round(lead * to_real[j] * NS))
            slots_ok = None if allowed is None else allowed[jj]
            outside_now = bool(np.any(np.abs(free[0]) > bound[0]))
            bound0 = bound.copy()
            for attempt in range(5):
                if not plan.ok:  # ADMM may stall on a degenerate LP: solve it exactly
                    exact = self._exact_plan(planner, free, bound, dv_max[jj], slots_ok)
                    plan = exact if exact.ok else plan
                if plan.ok:
                    break
                if attempt < 2:  # a shorter horizon (the drift model may overestimate what one burn can hold)
                    f = (0.7, 0.5)[attempt]
                    cut(bound[None], f * horizons[jj:jj + 1], f * plane_h[jj:jj + 1])
                elif outside_now:  # acquisition: the first checks may stay outside (the box is not reachable at once)
                    bound[tc <= (4 ** (attempt - 1)) * period] = np.inf
                else:
                    break
                plan = planner.solve(free, -self.SAFETY * bound, self.SAFETY * bound, dv_max[jj], slots_ok,
                                     validate=False)
            for f in (0.25, 0.1, 0.0) if not plan.ok and plane_now[jj] else ():
                # the plane cannot be held over its whole horizon by one plan (the model lacks e.g. the Sun's and
                # Moon's periodic tilt of the plane): hold it over a shorter one, down to the along-track horizon
                bound = bound0.copy()
                cut(bound[None], horizons[jj:jj + 1], np.maximum(f * plane_h[jj:jj + 1], horizons[jj:jj + 1]))
                if outside_now:
                    bound[tc <= 2 * period] = np.inf
                plan = planner.solve(free, -self.SAFETY * bound, self.SAFETY * bound, dv_max[jj], slots_ok,
                                     validate=False)
                if not plan.ok:
                    exact = self._exact_plan(planner, free, bound, dv_max[jj], slots_ok)
                    plan = exact if exact.ok else plan
                if plan.ok:
                    break
            if not plan.ok and plane_now[jj] and "n" in self.components:
                # the plane cannot be held by one plan (e.g. the Sun's and Moon's periodic tilt of the plane, which
                # the model does not have): keep the along-track box at least, and leave the plane to the next plan
                bound = bound0.copy()
                bound[:, is_plane | is_tube] = np.inf
                tangential = dv_max[jj].copy()
                tangential[:, self.components.index("n")] = 0.0
                plan = planner.solve(free, -self.SAFETY * bound, self.SAFETY * bound, tangential, slots_ok,
                                     validate=False)
                if not plan.ok:
                    exact = self._exact_plan(planner, free, bound, tangential, slots_ok)
                    plan = exact if exact.ok else plan
                if plan.ok:
                    self._events.append(("plane_plan_infeasible", f"{self.name}: no plan holds the plane windows; "
                                                                  "along-track plan only", view.ids[k]))
            self.n_plans += 1
            if plan.ok:
                new = self._rows_from_plan(view.ids[k], plan.dv_mps, grid, t_w_ns, to_real[j])
            else:
                self.n_fallbacks += 1
                self._events.append(("plan_fallback", f"{self.name}: OSQP {plan.status}: {plan.message} (and no "
                                                      "exact LP plan); restoring mean a with a tangential pair",
                                     view.ids[k]))
                dv = 0.25 * lam0 * (ref[j, 0] - mean[j, 0])
                t0 = grid.slot_times_s[first_allowed_pair(slots_ok, grid.slots_per_orbit)]  # inside the windows
                new = [{"sat_id": view.ids[k], "t_ns": t_w_ns + int(round((t0 + dt) * to_real[j] * NS)),
                        "dv_t_mps": dv, "kind": "fallback", "policy": self.name} for dt in (0.0, period / 2)]
            if any(r.get("dv_n_mps", 0.0) for r in new):
                self._normal_burn_ns[k] = max(r["t_ns"] for r in new)
            if new:
                spacing = max(c.min_burn_spacing_s, period * to_real[j])
                self._busy_until_ns[k] = max(r["t_ns"] for r in new) + int(spacing * NS)
            rows += new
        return rows

    def _calibrate_node(self, t_s: float, idx: np.ndarray, d_raan_rad: np.ndarray, model_rate_radps: np.ndarray
                        ) -> np.ndarray:
        """The node-rate error (n,) of the planner's model, rad/s, calibrated on the satellites' own node.

        The secular theory's node rate and that of the flown field differ a little (J2 alone: ~5e-13 rad/s at
        TerraSAR-X's orbit, mean theory against the numerical J2 field); over a plane horizon of months that is
        the width of a tight node window, and a plan that counts on its inclination's drift to turn the node
        back finds the node at the window's edge early and pushes it. Between two checks with no normal burn in
        between, the observed change of the node deviation is compared with the model's rate (trapezoid of the
        two checks' rates) and the error is averaged over :data:`NODE_CALIBRATION_S` (exponentially weighted),
        the usual calibration of a ground-track keeping's drift model from the orbit determination. The estimate
        is added to the model's node rate.
        """
        prev = self._node_obs[idx]
        dt = t_s - prev[:, 0]
        ok = np.isfinite(prev[:, 0]) & (dt > 0) & (self._normal_burn_ns[idx] < np.nan_to_num(prev[:, 0]) * NS)
        with np.errstate(invalid="ignore", divide="ignore"):
            observed = wrap(d_raan_rad - prev[:, 1]) / dt
            error = observed - 0.5 * (prev[:, 2] + model_rate_radps) - self._node_bias_radps[idx]
            gain = dt / (dt + NODE_CALIBRATION_S)
        upd = idx[ok]
        self._node_bias_radps[upd] += gain[ok] * error[ok]
        self._node_obs[idx] = np.stack([np.full(len(idx), t_s), d_raan_rad, model_rate_radps], axis=1)
        return self._node_bias_radps[idx]

    @staticmethod
    def _drift(outs: list[int], a0, mu, i0, t, x_now, drag_t, d_udot, d_raandot, u_now, plane: dict) -> np.ndarray:
        """Free drift (n, m, len(outs)) of the constrained outputs; the along-track output alone in closed form."""
        if outs == [0]:
            return along_track_drift(a0, mu, i0, t, x_now, drag_t, d_udot, d_raandot, plane.get("d_idot"),
                                     plane.get("coupling"))[..., None]
        return free_drift(a0, mu, i0, t, x_now, drag_t, d_udot, d_raandot, u_now, **plane)[..., outs]

    def plane_drag_rates(self, view: FleetView, idx: np.ndarray, mean: np.ndarray):
        """``(di/dt, draan/dt)`` (n,) the rotating atmosphere gives the satellites' planes (relative keeping:
        minus the shell's mean), rad/s."""
        if self.context.atmosphere is None:
            return np.zeros(len(idx)), np.zeros(len(idx))

        rates = drag_rates(mean, view.earth, view.cd_area_m2[idx] / view.mass_kg[idx], self.context.atmosphere,
                           view.t_s)
        return rates[:, 3], rates[:, 4]

    def drag_accel(self, view: FleetView, idx: np.ndarray, mean: np.ndarray) -> np.ndarray:
        """Along-track drag acceleration T (n,) acting on the deviations (relative keeping: the differential).

        The equivalent constant ``T = (n/2) da/dt`` of the mean propagator's orbit-averaged drag decay
        (:func:`sim.propagation.mean.drag_rates`: the density along the flown, osculating radius, the rotating
        atmosphere's wind), so that the plans make up the decay the satellite has: the density at the mean
        semi-major axis alone (:func:`policies.keeping.model.drag_along_track_mps2`) overestimates it where the
        osculating radius is above the mean one (TerraSAR-X: by 7 %, and every cycle's burn overshot the box and
        was taken back by a retrograde one).
        """
        if self.context.atmosphere is None:
            return np.zeros(len(idx))

        ballistic = view.cd_area_m2[idx] / view.mass_kg[idx]
        rates = drag_rates(mean, view.earth, ballistic, self.context.atmosphere, view.t_s)
        return 0.5 * np.sqrt(view.earth.mu_m3ps2 / mean[:, 0] ** 3) * rates[:, 0]

    def _allowed_slots(self, view: FleetView, k: int, lead_s: float, grid: Grid, to_real: float):
        """The slots the configured burn windows allow (:mod:`policies.keeping.burn_windows`), or ``None``."""
        if not windows_configured(self.config):
            return None
        t = view.t_s + lead_s + grid.slot_times_s * to_real
        return allowed_slots(self.config, view.epoch, t, view.mean_nonsingular[k], view.earth, grid.slot_u_rad)

    def _rows_from_plan(self, sat_id: str, dv: np.ndarray, grid: Grid, t_w_ns: int, to_real: float) -> list[dict]:
        """Impulse rows of a plan; slots below 0.1 % of the plan's largest impulse (ADMM residue) are dropped."""
        rows = []
        floor = max(1e-6, 1e-3 * float(np.max(np.abs(dv), initial=0.0)))
        for j, t_rel in enumerate(grid.slot_times_s * to_real):
            comp = dict(zip(self.components, dv[j], strict=True))
            if sum(abs(v) for v in comp.values()) < floor:
                continue
            rows.append({"sat_id": sat_id, "t_ns": t_w_ns + int(round(t_rel * NS)), "dv_r_mps": 0.0,
                         "dv_t_mps": float(comp.get("t", 0.0)), "dv_n_mps": float(comp.get("n", 0.0)),
                         "kind": "keeping", "policy": self.name})
        return rows

    def drain_events(self) -> list[tuple[str, str, str]]:
        out, self._events = self._events, []
        return out

    def get_state(self) -> dict:
        """Busy times, counters and every planner's OSQP warm start (so a resumed run plans identically)."""
        warm = []
        for key, (_grid, planner) in self._planners.items():
            point = planner._qp.warm_start_point
            if point is not None:
                warm.append({"key": list(key), "x": point[0].tolist(), "y": point[1].tolist(), "sv": planner._sv})
        return {"busy_until_ns": self._busy_until_ns.tolist(), "n_plans": self.n_plans,
                "n_fallbacks": self.n_fallbacks, "warm_starts": warm,
                "node_bias_radps": self._node_bias_radps.tolist(), "node_obs": self._node_obs.tolist(),
                "normal_burn_ns": self._normal_burn_ns.tolist()}

    def set_state(self, state: dict) -> None:
        self._busy_until_ns = np.asarray(state["busy_until_ns"], dtype=np.int64)
        self.n_plans = int(state.get("n_plans", 0))
        self.n_fallbacks = int(state.get("n_fallbacks", 0))
        if "node_bias_radps" in state:
            self._node_bias_radps = np.asarray(state["node_bias_radps"], dtype=float)
            self._node_obs = np.asarray(state["node_obs"], dtype=float).reshape(-1, 3)
            self._normal_burn_ns = np.asarray(state["normal_burn_ns"], dtype=np.int64)
        self._planners = {}
        self._responses = {}
        self._pending_warm = {(float(w["key"][0]), float(w["key"][1]), *(int(v) for v in w["key"][2:])): w
                              for w in state.get("warm_starts", [])}
