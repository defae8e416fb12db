"""Veselovskiy's on-board planner: when to switch a normal thrust on and off to fly over a ground point.

The algorithm of V. V. Veselovskiy, "A simple algorithm for rotating the plane of an orbit in the central
and noncentral gravitational field of the Earth" (1970), sections 5-6 and Appendices 1 and 3, on the model
kernels of :mod:`policies.plane_rotation.model`:

1. From the state at planning time, choose the targeted pass: the crossing of the target latitude (ascending
   or descending) about ``revolutions`` turns on; with ``pass="auto"`` the one of the two crossings of that
   revolution that needs the smaller impulsive velocity change.
2. **First approximation** (section 6): switch on at the impulsive optimum. The report places it a quarter
   turn before the encounter: it writes ``v_on1 = 3 pi / 2`` counting ``v`` from the previous pass over the
   point, so that the encounter is at ``v = 2 pi`` (the OCR's "past -pi until passing the encounter point"
   reads as "pi/2 before"); a normal impulse displaces the track at B by ``sin`` of the angle between them,
   largest a quarter turn ahead, and the report's error estimate (eq. 3.55) takes the prediction arc as
   ``pi / 2``. ``lead_angle_rad`` sets that angle (``3 pi / 2``, the other optimum, is the brief's reading).
   With the Earth turning under the track the true optimum is up to ~50 s away from the quarter-turn point;
   ``first_switch_on="impulsive"`` (default) switches on at the time of the smallest single impulse that
   meets the target in the planner's own model (searched within a quarter turn of the lead point),
   ``"lead"`` at the quarter-turn point itself. Centring the second approximation on a point that is not
   the optimum can cost propellant when burns are short (measured: +0.01 kg on a 29 s burn).
3. Integrate the active trajectory (the plane equations with ``k = k0 / (1 - B tau)``) and cut off at the
   root of the functional ``J`` (eq. 2.18 / App. 3.9 eq. 12), located as an event of the integration
   (Brent on the dense output, to ~1e-10 s): at every instant the functional predicts the free flight after
   a cut-off (analytic, eq. 3.41) and compares where the satellite and the rotating target reach B.
4. **Second approximation** (eqs. 2.20-2.26): distribute the first burn's impulse ``P0`` equally about
   ``t_on1``; switch on earlier by the time that delivers ``P0 / 2`` and cut off again at the root of the
   functional. ``iterations > 1`` repeats the centring with the latest burn's impulse.

``field="central"`` runs Appendix 1 (``eps1 = 0``: no J2 in the plane equations, no node regression in the
prediction); ``field="j2"`` runs Appendix 3. The time relation (:mod:`policies.plane_rotation.time`) is the
report's ``t = t0' v`` with ``t0' = r0^2 / h0`` from the state at planning time (eq. 3.47) for the central
version; the J2 version uses, by default, the mean-element relation that removes the O(eps) error the
report estimates at ~3 km on the ground (eqs. 3.45-3.55), which grows with every revolution of coast
between planning and encounter (measured: 1-2 km after one revolution, 6-10 km after two or three).

Everything here is pure: SI floats and arrays in, a frozen :class:`RevisitPlan` out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

from policies.plane_rotation import model as M
from policies.plane_rotation.time import LinearTime, MeanElementTime
from sim.core.constants import EarthModel
from sim.core.errors import PlanError

G0_MPS2 = 9.80665
#: Largest fraction of the mass a burn may use (beyond it the plan is infeasible).
MAX_MASS_FRACTION = 0.9
#: A root of J is accepted only where |J| is continuous (not the wrap at +-pi), rad.
ROOT_CONTINUITY_RAD = 0.3


@dataclass(frozen=True)
class RevisitProblem:
    """One satellite and one ground point, in SI.

    Attributes
    ----------
    state_eci : (6,) inertial state at ``t0_s``, m and m/s (near-circular orbit).
    t0_s : planning time, s since the epoch (the origin of ``theta0_rad``).
    mass_kg, thrust_n, isp_s : wet mass at ``t0_s`` (kg), thrust (N), specific impulse (s).
    target_lat_rad, target_lon_rad : geocentric latitude and Earth-fixed east longitude of the point, rad.
    revolutions : fly over the point on the pass about this many turns after ``t0_s`` (>= 1).
    mu_m3ps2, re_m, j2, earth_rotation_radps : Earth model.
    theta0_rad : Earth rotation angle at t = 0 (0 when Earth-fixed and inertial frames coincide then).
    pass_kind : ``"auto"``, ``"ascending"`` or ``"descending"`` crossing of the target latitude.
    """

    state_eci: np.ndarray
    t0_s: float
    mass_kg: float
    thrust_n: float
    isp_s: float
    target_lat_rad: float
    target_lon_rad: float
    revolutions: int
    mu_m3ps2: float
    re_m: float
    j2: float
    earth_rotation_radps: float
    theta0_rad: float = 0.0
    pass_kind: str = "auto"

    def __post_init__(self) -> None:
        s = np.asarray(self.state_eci, dtype=float)
        if s.shape != (6,) or not np.all(np.isfinite(s)):
            raise ValueError(f"state_eci: expected 6 finite values (m, m/s), got shape {s.shape}")
        for name in ("mass_kg", "thrust_n", "isp_s", "mu_m3ps2", "re_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")
        if not abs(self.target_lat_rad) <= np.pi / 2:
            raise ValueError(f"target_lat_rad: must be in [-pi/2, pi/2] rad, got {self.target_lat_rad}")
        if int(self.revolutions) != self.revolutions or self.revolutions < 1:
            raise ValueError(f"revolutions: must be an integer >= 1, got {self.revolutions}")
        if self.pass_kind not in ("auto", "ascending", "descending"):
            raise ValueError(f"pass_kind: must be auto, ascending or descending, got {self.pass_kind!r}")


@dataclass(frozen=True)
class PlannerOptions:
    """How to plan: ``field`` ``"central"`` (App. 1) or ``"j2"`` (App. 3); ``approximation`` 1 or 2;
    ``lead_angle_rad`` of the first switch-on before the encounter; ``variable_mass`` (eq. 2.23) or constant
    thrust (eq. 2.26, also ``B = 0`` in the planner's model); ``iterations`` of the centring (1: the report);
    ``first_switch_on`` ``"impulsive"`` (the optimum impulse time in the planner's model) or ``"lead"``
    (exactly ``lead_angle_rad`` before the encounter);
    ``time_model`` ``"osculating"`` (the report's eq. 3.47), ``"mean"`` (mean-element time relation, see
    :mod:`policies.plane_rotation.time`) or ``"auto"`` (mean for the J2 field, osculating for the central
    one); ``rtol`` of the model integration."""

    field: str = "j2"
    approximation: int = 2
    lead_angle_rad: float = 0.5 * np.pi
    variable_mass: bool = True
    iterations: int = 1
    time_model: str = "auto"
    first_switch_on: str = "impulsive"
    rtol: float = 1e-11

    def __post_init__(self) -> None:
        if self.field not in ("central", "j2"):
            raise ValueError(f"field: must be 'central' or 'j2', got {self.field!r}")
        if self.approximation not in (1, 2):
            raise ValueError(f"approximation: must be 1 or 2, got {self.approximation!r}")
        if not 0.0 < self.lead_angle_rad < 2.0 * np.pi:
            raise ValueError(f"lead_angle_rad: must be in (0, 2 pi) rad, got {self.lead_angle_rad}")
        if int(self.iterations) != self.iterations or self.iterations < 1:
            raise ValueError(f"iterations: must be an integer >= 1, got {self.iterations}")
        if self.first_switch_on not in ("impulsive", "lead"):
            raise ValueError(f"first_switch_on: must be impulsive or lead, got {self.first_switch_on!r}")
        if self.time_model not in ("auto", "osculating", "mean"):
            raise ValueError(f"time_model: must be auto, osculating or mean, got {self.time_model!r}")


@dataclass(frozen=True)
class RevisitPlan:
    """A planned burn along ``thrust_sign * (r x v) / |r x v|`` and what the planner's model predicts.

    Times are seconds from the epoch; ``dv_mps`` the rocket-equation velocity change; ``t_encounter_s`` and
    ``miss_rad`` the model's encounter time and miss angle at cut-off; ``t_on1_s``/``t_off1_s`` the first
    approximation's burn (equal to the plan's for approximation 1); ``impulsive_dv_mps`` the smallest
    single normal impulse that meets the target in the planner's model, applied at ``impulsive_t_s``.
    """

    field: str
    approximation: int
    t_on_s: float
    t_off_s: float
    thrust_sign: int
    thrust_n: float
    isp_s: float
    dv_mps: float
    propellant_kg: float
    t_encounter_s: float
    miss_rad: float
    branch: int
    u_target_rad: float
    t_on1_s: float
    t_off1_s: float
    impulsive_dv_mps: float
    impulsive_t_s: float
    time_model: str = "osculating"

    @property
    def burn_s(self) -> float:
        return self.t_off_s - self.t_on_s


class _Planner:
    """The planner's model for one problem: reference orbit, coast solution, functional, burns."""

    def __init__(self, prob: RevisitProblem, opts: PlannerOptions) -> None:
        self.prob, self.opts = prob, opts
        s = np.asarray(prob.state_eci, dtype=float)
        r0 = float(np.linalg.norm(s[:3]))
        h0 = float(np.linalg.norm(np.cross(s[:3], s[3:])))
        self.r0 = r0
        self.nu0 = h0 / r0**2                        # 1 / t0', eq. 3.47
        self.eps1 = M.EPS_PER_J2 * prob.j2 * (prob.re_m / r0) ** 2 if opts.field == "j2" else 0.0
        self.k0 = prob.thrust_n / prob.mass_kg       # eq. 2.4
        self.mdot = prob.thrust_n / (prob.isp_s * G0_MPS2)
        self.b = self.mdot / prob.mass_kg if opts.variable_mass else 0.0
        self.g1z = float(np.sin(prob.target_lat_rad))
        self.ps0 = M.plane_state_from_eci(s)
        if self.ps0[0] ** 2 + self.ps0[1] ** 2 < self.g1z**2:
            inc = np.degrees(np.arccos(self.ps0[2]))
            raise PlanError(f"target_lat: the orbit (i = {inc:.3f} deg) does not reach latitude "
                            f"{np.degrees(prob.target_lat_rad):.3f} deg")
        horizon = (2.0 * np.pi * (prob.revolutions + 1.5)) / self.nu0
        kind = opts.time_model
        if kind == "auto":
            kind = "mean" if opts.field == "j2" else "osculating"
        if kind == "mean":
            earth = EarthModel(mu_m3ps2=prob.mu_m3ps2, re_m=prob.re_m, j2=prob.j2,
                               rotation_radps=prob.earth_rotation_radps)
            self.time = MeanElementTime(s, prob.t0_s, horizon, earth)
        else:
            self.time = LinearTime(prob.t0_s, self.nu0, r0)
        self.coast = solve_ivp(lambda t, y: self.time.rate(t) * M.plane_rhs(y, 0.0, self.eps1),
                               (prob.t0_s, prob.t0_s + horizon), self.ps0, method="DOP853",
                               rtol=opts.rtol, atol=opts.rtol * 1e-2, dense_output=True).sol
        self.t_end = prob.t0_s + horizon
        self.branch, self.u_target = 1, 0.0

    # -- the functional ---------------------------------------------------------------------------------
    def functional(self, ps: np.ndarray, t_s: float) -> tuple[float, float, float, float]:
        p = self.prob
        return M.cutoff_functional(ps, t_s, self.eps1, self.nu0, self.g1z, self.branch, self.u_target,
                                   p.target_lon_rad, p.theta0_rad, p.earth_rotation_radps,
                                   time_of_arc=self.time.arc_time)

    def coast_state(self, t_s: float) -> np.ndarray:
        if not self.prob.t0_s <= t_s <= self.t_end:
            raise PlanError(f"t_on: switch-on at {t_s:.1f} s is outside the planning span "
                            f"[{self.prob.t0_s:.1f}, {self.t_end:.1f}] s")
        return self.coast(t_s)

    # -- impulsive reference ----------------------------------------------------------------------------
    def impulsive_delta_rad(self, t_s: float) -> float:
        """Rotation of the velocity (toward +n_hat) at ``t_s`` that zeroes J; NaN if none within 0.8 rad."""
        ps = self.coast_state(t_s)
        f = lambda d: self.functional(M.rotate_plane(ps, d), t_s)[0]  # noqa: E731
        grid = np.linspace(-0.8, 0.8, 161)
        vals = np.array([f(d) for d in grid])
        best = np.nan
        for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:], strict=True):
            if np.isfinite(fa) and np.isfinite(fb) and fa * fb <= 0 and abs(fa - fb) < ROOT_CONTINUITY_RAD:
                d = brentq(f, a, b, xtol=1e-13) if fa != fb else a
                if not np.isfinite(best) or abs(d) < abs(best):
                    best = d
        return float(best)

    def impulsive_dv_mps(self, t_s: float) -> float:
        """Size of the impulse: the velocity turned by delta at constant speed ``V = h / r``."""
        d = self.impulsive_delta_rad(t_s)
        speed = self.time.rate(t_s) * self.time.radius_m(t_s)
        return 2.0 * speed * abs(np.sin(0.5 * d)) if np.isfinite(d) else np.inf

    # -- pass selection and first switch-on -------------------------------------------------------------
    def set_pass(self, branch: int) -> None:
        p = self.prob
        u0 = float(self.ps0[4])
        base = M.target_pass_u_rad(self.ps0[2], self.g1z, branch, 0)
        centre = u0 + 2.0 * np.pi * p.revolutions
        self.branch = branch
        self.u_target = base + 2.0 * np.pi * np.round((centre - base) / (2.0 * np.pi))

    def lead_time_s(self) -> float:
        """Time at which the prediction arc dv_y equals the lead angle (first switch-on, section 6)."""
        lead = self.opts.lead_angle_rad

        def g(t):
            return self.functional(self.coast_state(t), t)[2] - lead

        dv0 = self.functional(self.ps0, self.prob.t0_s)[2]
        guess = self.prob.t0_s + (dv0 - lead) / self.nu0
        if guess < self.prob.t0_s:
            raise PlanError(f"revolutions: the targeted pass is {dv0:.3f} rad of orbit ahead, less than the "
                            f"lead angle {lead:.3f} rad; target a later revolution")
        lo, hi = max(self.prob.t0_s, guess - 300.0), min(self.t_end, guess + 300.0)
        try:
            return float(brentq(g, lo, hi, xtol=1e-9))
        except ValueError:
            raise PlanError(f"revolutions: no switch-on {lead:.3f} rad before the targeted pass after the "
                            f"planning time {self.prob.t0_s:.1f} s") from None

    # -- burns ------------------------------------------------------------------------------------------
    def burn(self, t_on: float, sign: int) -> tuple[float, float, float] | None:
        """Integrate the active trajectory from ``t_on`` and cut off at the root of J.

        Returns ``(t_off, t_encounter, miss_rad)`` or None when J has no root before B or the tank limit.
        """
        ps_on = self.coast_state(t_on)
        j_on, miss_on, dv_on, dt_on = self.functional(ps_on, t_on)
        if not np.isfinite(j_on):
            return None
        if j_on == 0.0:
            return t_on, t_on + dt_on, miss_on
        b, k0, time = self.b, self.k0, self.time

        def rhs(t, y):
            rate = time.rate(t)
            k = sign * k0 / (1.0 - b * (t - t_on)) / (rate * rate * time.radius_m(t))   # k_z = a_n r^3 / h^2
            return rate * M.plane_rhs(y, k, self.eps1)

        def ev_j(t, y):
            j = self.functional(y, t)[0]
            return j if np.isfinite(j) else np.sign(j_on)

        ev_j.terminal, ev_j.direction = True, -np.sign(j_on)

        def ev_b(t, y):
            dv = self.functional(y, t)[2]
            return dv if np.isfinite(dv) else -1.0

        ev_b.terminal, ev_b.direction = True, -1.0
        t_max = dt_on
        if b > 0:
            t_max = min(t_max, MAX_MASS_FRACTION / b)
        sol = solve_ivp(rhs, (t_on, t_on + t_max), ps_on, method="DOP853", rtol=self.opts.rtol,
                        atol=self.opts.rtol * 1e-2, events=(ev_j, ev_b))
        if sol.t_events[0].size == 0:
            return None
        t_off = float(sol.t_events[0][0])
        y_off = sol.y_events[0][0]
        j_off, miss, _, dt_off = self.functional(y_off, t_off)
        if not (np.isfinite(j_off) and abs(j_off) < ROOT_CONTINUITY_RAD):
            return None
        return t_off, t_off + dt_off, miss

    def burn_either(self, t_on: float, sign: int) -> tuple[int, tuple[float, float, float]]:
        for s in (sign, -sign):
            res = self.burn(t_on, s)
            if res is not None:
                return s, res
        raise PlanError(f"thrust_n: no burn from t = {t_on:.1f} s meets the target before the pass "
                        f"(thrust {self.prob.thrust_n} N too low or tank exhausted)")

@dataclass(frozen=True)
class ImpulsiveReference:
    """The single normal impulse that meets the target in the planner's model, and the pass it targets.

    ``t_s`` time of the smallest impulse (s from the epoch), ``dv_mps`` its size, ``delta_rad`` the rotation
    of the velocity (positive toward ``r x v``), ``branch`` +1/-1 (ascending/descending crossing),
    ``t_lead_s`` the time ``lead_angle_rad`` before the encounter, ``dv_lead_mps`` the impulse there.
    """

    t_s: float
    dv_mps: float
    delta_rad: float
    branch: int
    t_lead_s: float
    dv_lead_mps: float


def _impulsive(pl: _Planner) -> ImpulsiveReference:
    prob = pl.prob
    branches = {"ascending": (1,), "descending": (-1,), "auto": (1, -1)}[prob.pass_kind]
    best = None
    for br in branches:
        pl.set_pass(br)
        try:
            t1 = pl.lead_time_s()
        except PlanError:
            if len(branches) == 1:
                raise
            continue
        dv_imp = pl.impulsive_dv_mps(t1)
        if best is None or dv_imp < best[0]:
            best = (dv_imp, br, t1)
    if best is None or not np.isfinite(best[0]):
        raise PlanError("target: no single rotation of the plane within 0.8 rad meets the target on that "
                        "revolution")
    dv_lead, br, t_lead = best
    pl.set_pass(br)
    half = 0.25 * 2.0 * np.pi / pl.nu0
    opt = minimize_scalar(pl.impulsive_dv_mps, bounds=(max(prob.t0_s, t_lead - half), t_lead + half),
                          method="bounded", options={"xatol": 1e-3})
    t_imp, dv_imp = (float(opt.x), float(opt.fun)) if opt.fun < dv_lead else (t_lead, dv_lead)
    return ImpulsiveReference(t_s=t_imp, dv_mps=dv_imp, delta_rad=pl.impulsive_delta_rad(t_imp), branch=br,
                              t_lead_s=t_lead, dv_lead_mps=float(dv_lead))


def impulsive_optimum(prob: RevisitProblem, opts: PlannerOptions | None = None) -> ImpulsiveReference:
    """The smallest single normal impulse that meets the target, in the planner's model (``opts.field``).

    Searched within a quarter turn of the point ``opts.lead_angle_rad`` before the encounter, on the pass
    :func:`plan_revisit` targets; the impulse turns the velocity by ``delta`` about ``r_hat`` at constant
    speed, ``dv = 2 V sin(|delta| / 2)``. Raises :class:`PlanError` when none within 0.8 rad exists.
    """
    return _impulsive(_Planner(prob, opts or PlannerOptions()))


def plan_revisit(prob: RevisitProblem, opts: PlannerOptions | None = None) -> RevisitPlan:
    """Plan the normal burn that makes the satellite fly over the target on the chosen pass.

    Parameters
    ----------
    prob : the satellite, the thrust and the ground point (SI).
    opts : field model, approximation and details (defaults: J2 model, second approximation).

    Returns
    -------
    RevisitPlan. Raises :class:`PlanError` when no burn meets the target.

    Examples
    --------
    >>> import numpy as np
    >>> from sim.kernels.elements import nonsingular_to_cartesian
    >>> s = nonsingular_to_cartesian(np.array([6578137.0, 0, 0, np.radians(65.0), 0, 0]), 3.986004418e14)
    >>> prob = RevisitProblem(s, 0.0, 2000.0, 20000.0, 320.0, np.radians(40.0), np.radians(-10.0), 1,
    ...                       3.986004418e14, 6378137.0, 1.08262668e-3, 7.292115e-5)
    >>> plan = plan_revisit(prob)
    >>> plan.t_on_s < plan.t_on1_s < plan.t_off_s < plan.t_encounter_s
    True
    """
    opts = opts or PlannerOptions()
    pl = _Planner(prob, opts)
    imp = _impulsive(pl)
    t_on1 = imp.t_s if opts.first_switch_on == "impulsive" else imp.t_lead_s
    sign0 = 1 if pl.impulsive_delta_rad(t_on1) >= 0 else -1
    sign, (t_off1, t_enc, miss) = pl.burn_either(t_on1, sign0)
    t_on, t_off = t_on1, t_off1
    if opts.approximation == 2:
        for _ in range(int(opts.iterations)):
            t_on = M.second_switch_on_s(t_on1, t_on1 + (t_off - t_on), pl.k0, pl.b, opts.variable_mass)
            if t_on < prob.t0_s:
                raise PlanError(f"revolutions: the second approximation would switch on at {t_on:.1f} s, "
                                f"before the planning time {prob.t0_s:.1f} s; target a later revolution")
            sign, (t_off, t_enc, miss) = pl.burn_either(t_on, sign)
    propellant = pl.mdot * (t_off - t_on)
    dv = prob.isp_s * G0_MPS2 * np.log(prob.mass_kg / (prob.mass_kg - propellant))
    return RevisitPlan(field=opts.field, approximation=opts.approximation, t_on_s=t_on, t_off_s=t_off,
                       thrust_sign=int(sign), thrust_n=prob.thrust_n, isp_s=prob.isp_s, dv_mps=float(dv),
                       propellant_kg=float(propellant), t_encounter_s=float(t_enc), miss_rad=float(miss),
                       branch=imp.branch, u_target_rad=float(pl.u_target), t_on1_s=t_on1, t_off1_s=t_off1,
                       impulsive_dv_mps=imp.dv_mps, impulsive_t_s=imp.t_s, time_model=pl.time.kind)
