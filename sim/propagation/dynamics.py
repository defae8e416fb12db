"""Equations of motion of one satellite, written once as heyoka expressions.

State (per satellite, SI): ``x, y, z`` (m), ``vx, vy, vz`` (m/s) in the inertial frame, ``mass`` (kg)
when thrust is on (otherwise the mass is constant and enters through the parameter
``cd_area_over_mass_m2pkg``: carrying it as a state costs ~25 % of the integration time), and optionally
``drag_dv`` (m/s), the along-track drag impulse accumulated so far,
``d(drag_dv)/dt = |a_drag . t_hat|`` with ``t_hat = n_hat x r_hat`` (the summary's ``drag_dv_mps``; taken
as ``-a_drag . v_hat``, equal to O(e^2)), and with SRP a last state that only steers the step size through
the Earth's shadow edge (:data:`SHADOW_MONITOR_STATE`; started at 0, never read).

Accelerations:

- gravity: point mass + J2 (+ optional J3..J6) about inertial +Z (:mod:`sim.forces.gravity`);
- drag: ``a = -1/2 rho (C_D A / m) |v_rel| v_rel`` with ``v_rel = v - omega_E x r`` and
  ``ln rho = c0 + c1 (h - h_ref) + c2 (h - h_ref)^2`` (per-satellite local fit, see
  :mod:`sim.forces.atmosphere.base`); ``h = |r| - Re`` for a spherical Earth, or ``|r| - R(phi)`` with
  the ellipsoid radius at the geocentric latitude for an ellipsoidal one;
- thrust (finite burns): ``a = F / m`` along a direction fixed in RTN or in the inertial frame, with
  ``dm/dt = -F / (Isp g0)`` — so the acceleration grows as the mass falls (Veselovskiy's variable-mass
  model, ``k = k0 / (1 - B tau)``, is the closed form of this);
- third bodies (Sun, Moon): point-mass perturbation ``mu_b [(s - r)/|s - r|^3 - s/|s|^3]`` with the
  bodies' positions from the analytic series of :mod:`sim.forces.third_body`, evaluated inside the
  integrator at the body time ``t_tt_s + t`` (``t`` the integrator's time);
- solar radiation pressure: cannonball with the smoothed conical shadow (:mod:`sim.forces.srp`), the Sun
  from the same series (also when the Sun's gravity is off); ``C_R A / m`` is a parameter, or ``C_R A``
  over the mass state when thrust is on.

Runtime parameters (per satellite, so one compiled integrator serves the whole fleet) are listed in
:attr:`Dynamics.par_names`; :meth:`Dynamics.par_index` maps a name to its row. With third bodies or SRP the
system is no longer autonomous and gains, after the drag and thrust parameters, ``t_tt_s`` (TT seconds
since J2000 at the lane's local time 0, so every lane keeps its own clock), the nine
:data:`sim.forces.third_body.ROTATION_PARS` (EME2000 -> inertial, row-major) and, with SRP,
``cr_area_over_mass_m2pkg`` (``cr_area_m2`` with thrust). Without them the parameters and the compiled
code are those of the plain J2 + drag system.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

from sim.core.constants import EarthModel
from sim.forces import srp as srp_model
from sim.forces import third_body as tb
from sim.forces.gravity import gravity_expr
from sim.forces.third_body import ROTATION_PARS, check_bodies

BASE_STATE = ("x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps")
DENSITY_PARS = ("h_ref_m", "rho_c0", "rho_c1_per_m", "rho_c2_per_m2")
THRUST_PARS = ("thrust_r_n", "thrust_t_n", "thrust_n_n", "thrust_x_n", "thrust_y_n", "thrust_z_n",
               "mass_flow_kgps")
#: Time origin of the ephemerides of each lane: TT seconds since J2000 at the lane's local time 0.
EPHEMERIS_TIME_PAR = "t_tt_s"
#: With SRP, the last state: the shadow-edge monitor of :func:`sim.forces.srp.edge_monitor_expr` (m^2 s/kg;
#: start it at 0, its value means nothing).
SHADOW_MONITOR_STATE = "shadow_monitor_m2spkg"


@dataclass(frozen=True)
class Dynamics:
    """Which terms the equations of motion contain (one compiled integrator per distinct value).

    Attributes
    ----------
    earth : Earth constants (mu, Re, J2, zonals, rotation rate, shape).
    drag : include atmospheric drag.
    thrust : include finite-burn thrust terms and mass flow.
    drag_dv : integrate the along-track drag impulse as an extra state.
    third_body : bodies whose gravity acts, a sub-tuple of :data:`sim.forces.third_body.BODIES` in that order.
    srp : include solar radiation pressure (cannonball, smoothed conical shadow).
    """

    earth: EarthModel
    drag: bool = True
    thrust: bool = False
    drag_dv: bool = False
    third_body: tuple[str, ...] = ()
    srp: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "third_body", check_bodies(tuple(self.third_body)))

    @property
    def ephemeris(self) -> bool:
        """Whether the right-hand side depends on time (needs the ephemeris parameters)."""
        return bool(self.third_body) or self.srp

    @property
    def state_names(self) -> tuple[str, ...]:
        return (BASE_STATE + (("mass_kg",) if self.thrust else ())
                + (("drag_dv_mps",) if self.drag_dv and self.drag else ())
                + ((SHADOW_MONITOR_STATE,) if self.srp else ()))

    @property
    def par_names(self) -> tuple[str, ...]:
        drag = ((("cd_area_m2",) if self.thrust else ("cd_area_over_mass_m2pkg",)) + DENSITY_PARS
                if self.drag else ())
        return drag + (THRUST_PARS if self.thrust else ()) + self.ephemeris_par_names

    @property
    def ephemeris_par_names(self) -> tuple[str, ...]:
        """The trailing parameters of the time-dependent terms (empty without third bodies and SRP)."""
        if not self.ephemeris:
            return ()

        srp = (("cr_area_m2",) if self.thrust else ("cr_area_over_mass_m2pkg",)) if self.srp else ()
        return (EPHEMERIS_TIME_PAR,) + ROTATION_PARS + srp

    def par_index(self, name: str) -> int:
        return self.par_names.index(name)

    def key(self) -> str:
        """Stable identifier of the compiled code (used for caching)."""
        e = self.earth
        fields = (e.mu_m3ps2, e.re_m, e.j2, sorted(e.zonals.items()), e.rotation_radps, e.flattening,
                  e.earth_shape, self.drag, self.thrust, self.drag_dv)
        if self.ephemeris:  # the series' truncation is read when the expressions are built: part of the code

            fields += (self.third_body, self.srp, tb.VSOP_THRESHOLD, tb.ELP_THRESHOLD, srp_model.SHADOW_WIDTH,
                       srp_model.EDGE_EVENT)
        text = repr(fields)
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    def system(self):
        """The ODE system as a list of ``(variable, expression)`` pairs for heyoka."""
        import heyoka as hy

        e = self.earth
        names = self.state_names
        var = hy.make_vars(*names)
        x, y, z, vx, vy, vz = var[:6]
        m = var[6] if self.thrust else None
        ax, ay, az = gravity_expr(x, y, z, e.mu_m3ps2, e.re_m, e.j2, e.zonals)
        extra = []
        if self.drag:
            p = {n: hy.par[i] for i, n in enumerate(self.par_names)}
            r2 = x * x + y * y + z * z
            r = hy.sqrt(r2)
            if e.earth_shape == "ellipsoid":
                ecc2 = e.flattening * (2.0 - e.flattening)
                b_m = e.re_m * (1.0 - e.flattening)
                cos2 = (x * x + y * y) / r2
                radius = b_m / hy.sqrt(1.0 - ecc2 * cos2)
                h = r - radius
            else:
                h = r - e.re_m
            dh = h - p["h_ref_m"]
            rho = hy.exp(p["rho_c0"] + dh * (p["rho_c1_per_m"] + dh * p["rho_c2_per_m2"]))
            w = e.rotation_radps
            vrx = vx + w * y
            vry = vy - w * x
            vrz = vz
            vrel = hy.sqrt(vrx * vrx + vry * vry + vrz * vrz)
            ballistic = p["cd_area_m2"] / m if self.thrust else p["cd_area_over_mass_m2pkg"]
            k = -0.5 * rho * ballistic * vrel
            ax = ax + k * vrx
            ay = ay + k * vry
            az = az + k * vrz
            if self.drag_dv:
                # |a_drag . t_hat| computed as -a_drag . v_hat: t_hat and v_hat differ by the flight-path angle
                # (~e), and a_drag lies along v_rel, so the two projections differ by O(e^2) (< 1e-5 relative
                # for keeping orbits) while this form costs a third of the exact one.
                speed = hy.sqrt(vx * vx + vy * vy + vz * vz)
                extra.append(-k * (vrx * vx + vry * vy + vrz * vz) / speed)
        if self.thrust:
            p = {n: hy.par[i] for i, n in enumerate(self.par_names)}
            r = hy.sqrt(x * x + y * y + z * z)
            hx = y * vz - z * vy
            hy_ = z * vx - x * vz
            hz = x * vy - y * vx
            hn = hy.sqrt(hx * hx + hy_ * hy_ + hz * hz)
            rx, ry, rz = x / r, y / r, z / r
            nx, ny, nz = hx / hn, hy_ / hn, hz / hn
            tx, ty, tz = ny * rz - nz * ry, nz * rx - nx * rz, nx * ry - ny * rx
            fr, ft, fn = p["thrust_r_n"], p["thrust_t_n"], p["thrust_n_n"]
            ax = ax + (fr * rx + ft * tx + fn * nx + p["thrust_x_n"]) / m
            ay = ay + (fr * ry + ft * ty + fn * ny + p["thrust_y_n"]) / m
            az = az + (fr * rz + ft * tz + fn * nz + p["thrust_z_n"]) / m
            dm = -p["mass_flow_kgps"]
        if self.ephemeris:
            (dax, day, daz), monitor, _ = self._ephemeris_terms(x, y, z, m)
            ax, ay, az = ax + dax, ay + day, az + daz
            if self.srp:
                extra.append(monitor)
        rhs = [vx, vy, vz, ax, ay, az] + ([dm] if self.thrust else []) + extra
        return list(zip(var, rhs, strict=True))

    def step_events(self):
        """Expressions whose zeros must end an integration step (the shadow's edges with SRP; else none).

        The integrator turns them into terminal events whose callback continues the integration, so they
        cut steps without stopping anything (see :func:`sim.forces.srp.edge_monitor_expr`).
        """
        if not self.srp:
            return []
        import heyoka as hy

        var = hy.make_vars(*self.state_names)
        return self._ephemeris_terms(var[0], var[1], var[2], var[6] if self.thrust else None)[2]

    def _ephemeris_terms(self, x, y, z, m):
        """Third-body and SRP accelerations as expressions of the state and the ephemeris parameters, with the
        shadow monitor's right-hand side and the step-cutting event expressions (None and [] without SRP)."""
        import heyoka as hy

        p = {n: hy.par[i] for i, n in enumerate(self.par_names)}
        t_tt = p[EPHEMERIS_TIME_PAR] + hy.time
        rot = [p[n] for n in tb.ROTATION_PARS]
        pos = {b: tb.position_expr(b, t_tt, rot) for b in tb.BODIES
               if b in self.third_body or (b == "sun" and self.srp)}
        terms = []
        monitor, events = None, []
        if self.third_body:
            terms.append(tb.acceleration_expr(x, y, z, [(tb.MU_M3PS2[b], pos[b]) for b in self.third_body]))
        if self.srp:
            coef = p["cr_area_m2"] / m if self.thrust else p["cr_area_over_mass_m2pkg"]
            terms.append(srp_model.acceleration_expr(x, y, z, pos["sun"], coef, self.earth.re_m))
            monitor, events = srp_model.edge_monitor_expr(x, y, z, pos["sun"], coef, self.earth.re_m)
        acc = terms[0] if len(terms) == 1 else tuple(a + b for a, b in zip(*terms, strict=True))
        return acc, monitor, events
