"""Formation keeping of a chief/deputy helix on relative orbital elements, with e/i-vector safety.

The chief flies absolute ground-track keeping (:class:`policies.keeping.absolute.AbsolutePolicy` with its
``ground_track_tube_m`` variant, composed here and run on the chief alone); the deputy holds the
helix of the scenario's ``[formation]`` section in ROE (:mod:`sim.kernels.roe`, metres ``y = a_c roe``)::

    y* = (0, along_track, a_de (cos(t + p), sin(t + p)), a_di (cos t, sin t))

with ``t`` the direction of the relative inclination vector at the epoch and ``p = phase_deg`` (the e/i
angle, 0 for the parallel, passively safe helix). What the deputy does at each check:

- it *replicates* every burn the chief's keeping plans (same time, same RTN dv), so the chief's drag
  make-up and ground-track corrections leave the ROE unchanged to first order;
- it predicts the free ROE drift with the J2 STM (:func:`sim.kernels.roe.roe_stm_j2`: de rotates at the
  perigee rate, ~ -3.5 deg/day at 97.4 deg) plus the differential drag, and when a component would leave
  its box (``de_box_m``, ``di_box_m``, ``along_track_box_m``, ``da_box_m``) or the safety bound would be
  crossed before the next check, plans the L1 fuel-optimal impulses (:class:`policies.qp.L1ImpulsePlanner`)
  in one window of slots at fixed phases of the chief's mean argument of latitude: radial and
  along-track impulses hold de against its rotation and da/dlambda, normal ones at the right argument
  of latitude hold di (the Gauss variational equations written for the ROE of a near-circular chief,
  D'Amico, *Autonomous formation flying in low Earth orbit*, PhD thesis, TU Delft, 2010, ch. 2)::

      a (da, dlambda, dex, dey, dix, diy) += (1/n) [[0, 2, 0], [-2, 0, 0], [sin u, 2 cos u, 0],
                                                    [-cos u, 2 sin u, 0], [0, 0, cos u], [0, 0, sin u]] dv_rtn

- safety: at every check row (one between each pair of slots, then half an orbit, one and two orbits
  after the window, then every other orbit to the horizon) ``e . (a de) -/+ a da >= limit + margin``
  with ``e`` the unit vector of the target di: for |de| < |di| the radial-normal minimum is about the
  projection of a de on di, reduced by a radial offset a da (D'Amico & Montenbruck, JGCD 29(3), 2006,
  sec. II). The plan's predicted ROE are then checked with the exact orbit minimum
  (:func:`sim.record.formation.orbit_min_rn_separation_m`) and the margin raised if needed. Burns are
  spaced a slot apart, so the check between two burns sees the state during a manoeuvre pair.

When a plan is infeasible the policy tries, in turn, a shorter horizon, an acquisition (the first orbits
after the window unconstrained), and partial corrections (errors halved, then reduced by a fifth, the
separation no worse than the free drift); if all fail it logs ``plan_fallback`` and waits for the next
check. Slots that would overlap the deputy's committed burns are disallowed (the window moves on by whole
orbits if that leaves fewer than two), and the chief's burns are moved by whole orbits when their copies
would overlap the deputy's.

Finite burns: where ``thrust_n`` is given, every impulse whose burn would last ``finite_burn_min_s`` or
more becomes a constant-thrust RTN burn centred on the impulse time (BurnTable rows), and the largest
impulse per slot is capped at what the thruster delivers in 80 % of a slot. A copied chief burn longer
than ``max_burn_arc_orbits`` has its normal part split over successive orbits (see ``_split_normal``).

Faults: when a ``thruster_outage`` of either spacecraft has begun (health telemetry: the policy reads
the scenario's fault list only up to the current time), the healthy one performs a *break-up*: a
prograde tangential burn at the argument of latitude that moves de along itself (more radial
separation) and starts an along-track drift, and the opposite burn half an orbit more than the drift to
``breakup_along_track_m`` later, which stops the drift and enlarges de again. Formation keeping and
replication then stop; if the chief did the break-up, its keeping reference moves with it.

Tracked (``dev_*`` sample columns; NaN for the other spacecraft): the chief's absolute deviations, and
for the deputy ``formation_de_err_m``, ``formation_di_err_m``, ``formation_along_err_m`` (a dlambda
error) and ``formation_rn_sep_m``. ``boxes()`` is empty (the boxes differ per spacecraft); the
formation's figures are in ``summary_extra``.

The pieces: :mod:`policies.formation.model` (the kernels: the ROE Gauss matrix, the safety rows),
:mod:`policies.formation.keeping` (the deputy's ROE keeping plan), :mod:`policies.formation.burns` (burn
times, replication of the chief's burns, rows -> impulses and finite burns) and
:mod:`policies.formation.summary` (the pair's headline figures); this module holds the config and the
policy the registry names ``formation`` (chief handling, checks, break-up, engine hooks).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from policies.base import PolicyBase, PolicyContext
from policies.formation.burns import FormationBurns
from policies.formation.keeping import DeputyKeeping
from policies.formation.summary import formation_summary
from policies.keeping import AbsolutePolicy
from sim.core.errors import ConfigError
from sim.core.time import NS_PER_S
from sim.engine import FleetView, Plan
from sim.io.schema.types import Field
from sim.kernels.roe import roe_from_mean
from sim.record.formation import orbit_min_rn_separation_m

#: The radial-normal separation the formation policy holds when neither its ``min_rn_separation_m`` key nor the
#: ``[formation]`` section gives one, m: the limit of the bundled TanDEM-X helix (``tandem_x.toml``), kept as the
#: policy's default since the policy was written (the e/i-vector separation of the helix, D'Amico & Montenbruck,
#: JGCD 29(3), 2006, is what keeps the pair above it).
DEFAULT_MIN_RN_SEPARATION_M = 150.0


def separation_limit_m(key_m: float | None, formation) -> float:
    """The radial-normal separation limit the formation policy holds, m: the policy's ``min_rn_separation_m`` key
    if given, else the ``[formation]`` section's if it gives one, else :data:`DEFAULT_MIN_RN_SEPARATION_M`.

    One meaning throughout: a limit is *not given* when the policy key is ``None`` (its default; the key itself
    must be > 0) or the section's ``min_rn_separation_m`` is 0 (its default, which the recorded formation table
    reads the same way: no ``rn_limit_m`` column). A policy keeping a helix always holds a limit, so "not given"
    means the default here, never "no limit".

    >>> separation_limit_m(None, None), separation_limit_m(200.0, None)
    (150.0, 200.0)
    """
    if key_m is not None:
        return float(key_m)
    section_m = getattr(formation, "min_rn_separation_m", 0.0) or 0.0
    return float(section_m) if section_m > 0 else DEFAULT_MIN_RN_SEPARATION_M


@dataclass(frozen=True)
class FormationConfig:
    de_box_m: float
    di_box_m: float
    along_track_box_m: float
    da_box_m: float
    da_hold_m: float
    min_rn_separation_m: float | None
    safety_margin_m: float
    chief_ground_track_tube_m: float
    replicate_chief: bool
    slots_per_orbit: int
    window_orbits: int
    lead_orbits: float
    max_orbits: int
    horizon_factor: float
    max_dv_per_burn_mps: float
    finite_burn_min_s: float
    max_burn_arc_orbits: float
    breakup_dv_mps: float
    breakup_along_track_m: float


class FormationPolicy(DeputyKeeping, FormationBurns, PolicyBase):
    """Chief ground-track keeping plus deputy helix keeping on ROE (module docstring).

    ==============  ========================================================================
    Needs           a ``[formation]`` section (chief, deputy, a_de_m, a_di_m, phase_deg, along_track_m,
                    min_rn_separation_m); the chief's keeping from ``[policy.absolute]`` if present
    Tracks          chief: the absolute deviations; deputy: ``formation_*`` errors and separation
    Plans           chief keeping, its replication on the deputy, deputy ROE keeping, break-up
    ==============  ========================================================================
    """

    name = "formation"
    Config = FormationConfig
    REGULARISATION = 1e-2
    PARAMS = (
        Field("de_box_m", "float", "half-width of the box on each component of a de about its target, m",
              8.0, gt=0.0),
        Field("di_box_m", "float", "half-width of the box on each component of a di about its target, m",
              5.0, gt=0.0),
        Field("along_track_box_m", "float", "half-width of the box on a dlambda about its target, m",
              20.0, gt=0.0),
        Field("da_box_m", "float", "half-width of the box on a da (0 is the target), m", 25.0, gt=0.0),
        Field("da_hold_m", "float", "|a da| allowed after a plan's last burn (a da drifts a dlambda by "
              "-3/2 n a da per second), m",
              0.05, gt=0.0),
        Field("min_rn_separation_m", "float", "radial-normal separation limit, m (default: the [formation] "
              "section's, else 150 m)",
              None, gt=0.0),  # the fallback: separation_limit_m
        Field("safety_margin_m", "float", "plans aim this far above the separation limit, m", 10.0, ge=0.0),
        Field("chief_ground_track_tube_m", "float", "chief's ground-track tube when there is no [policy.absolute]",
              250.0, gt=0.0),
        Field("replicate_chief", "bool", "the deputy repeats every keeping burn of the chief", True),
        Field("slots_per_orbit", "int", "candidate burn slots per orbit", 8, ge=4, le=32),
        Field("window_orbits", "int", "orbits of slots in one plan", 1, ge=1, le=4),
        Field("lead_orbits", "float", "orbits from the check to the earliest slot", 0.1, ge=0.0, le=5.0),
        Field("max_orbits", "int", "longest plan horizon, orbits", 24, ge=4, le=256),
        Field("horizon_factor", "float", "plan horizon as a fraction of the time de takes to cross its box",
              0.9, ge=0.1, le=1.0),
        Field("max_dv_per_burn_mps", "float", "largest impulse per slot and component, m/s", 0.05, gt=0.0),
        Field("finite_burn_min_s", "float", "impulses whose burn would last this long become finite burns, s",
              10.0, ge=0.0),
        Field("max_burn_arc_orbits", "float", "a deputy burn longer than this has its normal part split over "
              "successive orbits, orbits",
              0.1, ge=0.01, le=1.0),
        Field("breakup_dv_mps", "float", "size of each of the two break-up burns, m/s", 0.05, gt=0.0),
        Field("breakup_along_track_m", "float", "along-track separation the break-up drifts to, m",
              5000.0, gt=0.0),
    )

    def __init__(self, config: FormationConfig, context: PolicyContext) -> None:
        super().__init__(config, context)
        form = context.formation
        if form is None:
            raise ConfigError("formation", "policy 'formation' needs a [formation] section (chief, deputy, ...)")
        for role in ("chief", "deputy"):
            if getattr(form, role) not in context.ids:
                raise ConfigError(f"formation.{role}", f"{getattr(form, role)!r} is not a satellite of the run")
        self.chief, self.deputy = form.chief, form.deputy
        self.kc, self.kd = context.ids.index(form.chief), context.ids.index(form.deputy)
        self.limit_m = separation_limit_m(config.min_rn_separation_m, form)
        c0, d0 = context.nominal_mean[self.kc], context.nominal_mean[self.kd]
        roe0 = roe_from_mean(c0, d0)
        theta = float(np.arctan2(roe0[5], roe0[4])) if np.hypot(roe0[4], roe0[5]) > 0 else np.pi / 2
        phase = float(getattr(form, "phase_rad", 0.0) or 0.0)
        self.e_hat = np.array([np.cos(theta), np.sin(theta)])
        self.target_m = np.array([0.0, float(form.along_track_m or 0.0),
                                  form.a_de_m * np.cos(theta + phase), form.a_de_m * np.sin(theta + phase),
                                  form.a_di_m * np.cos(theta), form.a_di_m * np.sin(theta)])
        self.faults = tuple(f for f in context.faults if f.kind == "thruster_outage")
        absolute_cfg = context.policy_configs.get("absolute")
        if absolute_cfg is None:
            absolute_cfg = AbsolutePolicy.make_config({"ground_track_tube_m": config.chief_ground_track_tube_m})
        sl = [self.kc]
        sub = dataclasses.replace(context, ids=(self.chief,), group=context.group[sl], slot=context.slot[sl],
                                  nominal_mean=context.nominal_mean[sl])
        self.chief_policy = AbsolutePolicy(absolute_cfg, sub)
        self._planners: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}  # (check times, response) per grid
        self._events: list[tuple[str, str, str]] = []
        self.busy_until_ns = {self.chief: -1, self.deputy: -1}
        self.reserved: list[tuple[int, int]] = []  # committed burns of the deputy, (start, end) ns
        self.mode = "kept"
        self.breakup: dict = {}
        self.n_plans = 0
        self.n_fallbacks = 0

    # ------------------------------------------------------------------ the pair now
    def target_roe(self, a_m: float) -> np.ndarray:
        """The target ROE (6,), dimensionless, for chief semi-major axis ``a_m``."""
        return self.target_m / a_m

    def _roe_m(self, view: FleetView) -> np.ndarray:
        c, d = view.mean_nonsingular[self.kc], view.mean_nonsingular[self.kd]
        return roe_from_mean(c, d) * c[0]

    def _alpha_shift(self, t_ns: int) -> float:
        return float(self.breakup.get("chief_alpha_shift_rad", 0.0))

    def _chief_view(self, view: FleetView) -> FleetView:
        k = slice(self.kc, self.kc + 1)
        nominal = np.array(view.nominal_mean[k])
        nominal[0, 5] += self._alpha_shift(view.t_ns)
        fields = {f: getattr(view, f)[k] for f in ("group", "slot", "status", "state_eci", "osc_nonsingular",
                                                 "mean_nonsingular",
                                                     "mass_kg", "propellant_kg", "isp_s", "thrust_n", "cd_area_m2")}
        extras = {key: np.asarray(v)[k] for key, v in view.extras.items()}
        return dataclasses.replace(view, ids=(self.chief,), nominal_mean=nominal, extras=extras, **fields)

    def tracked(self, view: FleetView) -> dict[str, np.ndarray]:
        n = len(view.ids)
        out = {}
        for key, v in self.chief_policy.tracked(self._chief_view(view)).items():
            col = np.full(n, np.nan)
            col[self.kc] = v[0]
            out[key] = col
        y = self._roe_m(view)
        err = y - self.target_m
        vals = {"formation_de_err_m": np.hypot(err[2], err[3]), "formation_di_err_m": np.hypot(err[4], err[5]),
                "formation_along_err_m": err[1],
                "formation_rn_sep_m": float(orbit_min_rn_separation_m(y / view.mean_nonsingular[self.kc, 0],
                                                                      view.mean_nonsingular[self.kc, 0], n_grid=36))}
        for key, v in vals.items():
            col = np.full(n, np.nan)
            col[self.kd] = v
            out[key] = col
        return out

    def _thruster_out(self, sat_id: str, t_ns: int) -> bool:
        return any(f.sat_id == sat_id and f.is_outage_at(t_ns) for f in self.faults)

    # ------------------------------------------------------------------ check
    def check(self, view: FleetView) -> Plan:
        now = view.t_ns
        self.reserved = [(a, b) for a, b in self.reserved if b > now]
        ok = bool(view.active[self.kc] and view.active[self.kd]
                  and np.all(np.isfinite(view.mean_nonsingular[[self.kc, self.kd]])))
        if self.mode == "kept" and ok:
            out_c, out_d = self._thruster_out(self.chief, now), self._thruster_out(self.deputy, now)
            if out_c or out_d:
                return self._to_plan(view, self._breakup(view, out_c, out_d))
        rows: list[dict] = []
        replicate = self.mode == "kept" and self.config.replicate_chief and ok
        b = self.breakup
        if b.get("by") == self.chief and "chief_alpha_shift_rad" not in b and now >= b["resume_chief_ns"]:
            # the chief's slot moves to where the break-up left it (it must not drift back to the deputy)
            along = self.chief_policy.tracked(self._chief_view(view))["along_track_m"][0]
            b["chief_alpha_shift_rad"] = float(along / view.nominal_mean[self.kc, 0])
            self._events.append(("formation_chief_slot_moved", f"{self.chief}: keeping reference moved "
                                 f"{along:.0f} m along-track after the break-up", self.chief))
        if view.active[self.kc] and not self._thruster_out(self.chief, now) and now >= self.breakup.get(
                "resume_chief_ns", -1):
            new = [dict(r, policy=self.name) for r in self.chief_policy.check(self._chief_view(view)).impulses.rows()]
            self._events += self.chief_policy.drain_events()
            if replicate and new:
                new = self._clear_of_reserved(view, new)
                new += self._replicas(view, new)
            rows += new
        if (self.mode == "kept" and ok and self.busy_until_ns[self.deputy] < now
                and view.propellant_kg[self.kd] > 0):
            taken = self.reserved + [self._interval(view, r) for r in rows if r["sat_id"] == self.deputy]
            rows += self._formation_rows(view, taken)
        return self._to_plan(view, rows)

    # ------------------------------------------------------------------ break-up
    def _breakup(self, view: FleetView, out_c: bool, out_d: bool) -> list[dict]:
        self.mode = "broken"
        if out_c and out_d:
            self._events.append(("formation_breakup_impossible", "both thrusters out: no safe-separation burn",
                                 self.deputy))
            self.breakup = {"t_ns": view.t_ns, "by": ""}
            return []
        c = self.config
        by, sign = (self.deputy, 1.0) if out_c else (self.chief, -1.0)
        chief, n, u_dot, period = self._grid(view)
        y = self._roe_m(view)
        de = y[2:4] if np.hypot(*y[2:4]) > 1.0 else self.target_m[2:4]
        e = de / max(np.hypot(*de), 1e-9)
        u1 = float(np.arctan2(sign * e[1], sign * e[0]))  # a prograde burn there moves de along e
        u_now = float(np.mod(chief[5], 2 * np.pi))
        dt1 = np.mod(u1 - u_now - 60.0 * u_dot, 2 * np.pi) / u_dot + 60.0
        drift_mps = 3.0 * c.breakup_dv_mps  # |a dlambda'| = 3/2 n |a da|, a da = 2 dv / n
        half_orbits = max(0.0, float(np.ceil(c.breakup_along_track_m / drift_mps / period - 0.5))) + 0.5
        t1 = view.t_ns + int(round(dt1 * NS_PER_S))
        t2 = t1 + int(round(half_orbits * period * NS_PER_S))
        rows = [{"sat_id": by, "t_ns": t, "dv_r_mps": 0.0, "dv_t_mps": dv, "dv_n_mps": 0.0, "kind": "breakup",
                 "policy": self.name} for t, dv in ((t1, c.breakup_dv_mps), (t2, -c.breakup_dv_mps))]
        self.breakup = {"t_ns": int(view.t_ns), "by": by, "t_end_ns": int(t2),
                        "resume_chief_ns": int(t2 + period * NS_PER_S)}
        self._events.append(("formation_breakup", f"thruster outage on {self.deputy if out_d else self.chief}: "
                             f"{by} drifts to {c.breakup_along_track_m:.0f} m along-track with two "
                             f"{c.breakup_dv_mps:.3f} m/s burns {half_orbits:.1f} orbits apart", by))
        return rows

    # ------------------------------------------------------------------ engine hooks
    def drain_events(self) -> list[tuple[str, str, str]]:
        out, self._events = self._events, []
        return out

    def get_state(self) -> dict:
        return {"busy_until_ns": dict(self.busy_until_ns), "mode": self.mode, "breakup": dict(self.breakup),
                "reserved": [list(x) for x in self.reserved],
                "n_plans": self.n_plans, "n_fallbacks": self.n_fallbacks, "chief": self.chief_policy.get_state()}

    def set_state(self, state: dict) -> None:
        self.busy_until_ns = {k: int(v) for k, v in state["busy_until_ns"].items()}
        self.mode = state["mode"]
        self.reserved = [(int(a), int(b)) for a, b in state.get("reserved", [])]
        self.breakup = dict(state.get("breakup", {}))
        self.n_plans = int(state.get("n_plans", 0))
        self.n_fallbacks = int(state.get("n_fallbacks", 0))
        self.chief_policy.set_state(state["chief"])

    def summary_extra(self, samples, manoeuvres, duration_s: float) -> dict:
        """``{"formation": {"pairs": [...]}}`` from the samples' osculating states (see :func:`formation_summary`)."""
        return {"formation": {"pairs": [formation_summary(
            samples, manoeuvres, duration_s, self.chief, self.deputy, self.context.earth, self.limit_m,
            self.target_m / float(self.context.nominal_mean[self.kc, 0]), self.breakup.get("t_ns"))]}}
