"""``keepsim revisit CASE.toml --out DIR``: plan a plane rotation to fly over a ground point, fly it, measure.

The job reads one case (a near-circular satellite with a thruster, a ground point, the Earth model), runs
Veselovskiy's planner (:mod:`policies.plane_rotation.policy`) in its central-field and J2 versions with the first
and second switch-on approximations, executes each plan in the numerical propagator with full J2 (coast,
constant thrust along ``+-(r x v)/|r x v|`` with mass flow ``F / (Isp g0)``, coast), and measures the miss:
the ground distance (sphere of radius ``re_m``) between the target and the sub-satellite point at closest
approach on the targeted pass, found by Brent's method on short propagations about the closest output of
a 2 s grid. It writes ``DIR/revisit.json``::

    {"cases": [{"field", "approximation", "t_on_s", "t_off_s", "thrust_sign", "burn_s", "propellant_kg",
                "dv_mps", "delta_i_deg", "delta_raan_deg", "miss_km", "t_closest_s",
                "planner_miss_km"}, ...],
     "impulsive_dv_mps", "impulsive_t_s"}

Times are seconds from the case epoch, at which the Earth-fixed and inertial frames coincide. Case file::

    [satellite]            epoch_utc, a_km, e, i_deg, raan_deg, u_deg (argument of latitude),
                           argp_deg (optional, 0), mass_kg, thrust_n, isp_s
    [target]               lat_deg (geocentric), lon_deg (east), revolutions,
                           pass (optional: "auto", "ascending", "descending")
    [model]   (optional)   mu_m3ps2, re_m, j2, earth_rotation_radps
    [planner] (optional)   lead_angle_deg (90), iterations (1)

Bad input raises :class:`sim.core.errors.ScenarioError` with one ``file:line: field: message (unit)`` per problem.
Every number is bounded, so that a unit mistake is refused before any work rather than planned: the Earth model,
mass, thrust and Isp by their plausible ranges (:data:`sim.core.plausible.PLAUSIBLE`; mu in km^3/s^2 or Re in km
is refused, the reason in the message), the orbit from a perigee of
150 km to an altitude of 100,000 km (the scenario's :data:`~sim.core.plausible.MIN_ALTITUDE_M` and
:data:`~sim.core.plausible.MAX_ALTITUDE_M`), the thrust acceleration F / m to 100 m/s^2 (beyond it the burn
shrinks toward the time resolution of the planner's integration: 1e12 N on 2 t burns for a microsecond) and
``revolutions`` to 50. The work of any accepted case is then bounded too: the planner's mean-element time table
holds at most 500 samples a period (:data:`policies.plane_rotation.time.SAMPLES_PER_PERIOD`) over
``revolutions + 1.5`` periods, fewer than 30,000 samples (a few MB); the closest-approach search has at most 902
outputs (:func:`search_grid_s`); every integration (the planner's coast and burns, the flight to switch-on and on
to the encounter) spans at most about ``revolutions + 1.5`` orbits.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

from policies.plane_rotation import PlannerOptions, RevisitProblem, impulsive_optimum, plan_revisit
from sim.core.constants import EARTH_J2, EARTH_MU_M3PS2, EARTH_RE_M, EARTH_ROTATION_RADPS, G0_MPS2, EarthModel
from sim.core.errors import KeepsimError, PlanError, ScenarioError
from sim.core.plausible import MAX_ALTITUDE_M, MIN_ALTITUDE_M, PLAUSIBLE
from sim.core.time import parse_epoch_utc
from sim.io.schema.types import REQUIRED, Field, Section
from sim.io.text import ReadMessages, parse_text, read_text
from sim.io.tomlpos import TomlLocator
from sim.jobs.progress import Progress
from sim.kernels.elements import cartesian_to_keplerian, nonsingular_to_cartesian, wrap_pi
from sim.kernels.frames import eci_to_ecef
from sim.propagation.fleet import ConstantThrust, ForceModel, propagate_states

#: Highest accepted thrust acceleration F / m at switch-on, m/s^2 (:data:`sim.core.plausible.PLAUSIBLE`), and why.
MAX_THRUST_ACCELERATION_MPS2 = PLAUSIBLE["thrust_acceleration_mps2"].hi
THRUST_ACCELERATION_WHY = ("a plane-rotation burn lasts a fraction of an orbit; beyond 10 g, more than any spacecraft "
                           "engine gives its vehicle, it shortens toward the time resolution of the planner's "
                           "integration: 1e12 N on 2 t would burn for a microsecond")
#: Output spacing of the closest-approach search, s, and its half-width about the planned encounter, s.
SEARCH_STEP_S = 2.0
SEARCH_HALF_WIDTH_S = 900.0

F = Field
#: The case file: its sections and keys (units from the key names, bounds inclusive, in the key's unit).
SECTIONS: tuple[Section, ...] = (
    Section("satellite", "The satellite at the epoch and its thruster.", (
        F("epoch_utc", "epoch", "Epoch of the state (ISO-8601 UTC); Earth-fixed and inertial frames coincide then.",
          REQUIRED),
        F("a_km", "float", "Semi-major axis (perigee a (1 - e) - re from 150 km, a - re up to 100,000 km).", REQUIRED),
        F("e", "float", "Eccentricity (near-circular orbits).", REQUIRED, ge=0.0, le=0.05),
        F("i_deg", "float", "Inclination.", REQUIRED, ge=0.0, le=180.0),
        F("raan_deg", "float", "Right ascension of the ascending node.", REQUIRED, ge=-360.0, le=360.0),
        F("u_deg", "float", "Argument of latitude.", REQUIRED, ge=-360.0, le=360.0),
        F("argp_deg", "float", "Argument of perigee.", 0.0, ge=-360.0, le=360.0),
        F("mass_kg", "float", "Wet mass.", REQUIRED, **PLAUSIBLE["mass_kg"].bounds()),
        F("thrust_n", "float", "Thrust (thrust / mass at most 100 m/s^2).", REQUIRED, gt=0.0,
          **PLAUSIBLE["thrust_n"].bounds()),
        F("isp_s", "float", "Specific impulse.", REQUIRED, gt=0.0, **PLAUSIBLE["isp_s"].bounds()),
    ), required=True),
    Section("target", "The ground point and the pass that flies over it.", (
        F("lat_deg", "float", "Geocentric latitude.", REQUIRED, ge=-90.0, le=90.0),
        F("lon_deg", "float", "East longitude.", REQUIRED, ge=-360.0, le=360.0),
        F("revolutions", "int", "Fly over the point about this many turns after the epoch.", REQUIRED, ge=1, le=50),
        F("pass", "str", "Crossing of the target latitude.", "auto", choices=("auto", "ascending", "descending")),
    ), required=True),
    Section("model", "The Earth model.", (
        F("mu_m3ps2", "float", "Gravitational parameter.", EARTH_MU_M3PS2, **PLAUSIBLE["mu_m3ps2"].bounds()),
        F("re_m", "float", "Equatorial radius.", EARTH_RE_M, **PLAUSIBLE["re_m"].bounds()),
        F("j2", "float", "J2 coefficient.", EARTH_J2, **PLAUSIBLE["j2"].bounds()),
        F("earth_rotation_radps", "float", "Rotation rate.", EARTH_ROTATION_RADPS,
          **PLAUSIBLE["earth_rotation_radps"].bounds()),
    )),
    Section("planner", "Options of the planner.", (
        F("lead_angle_deg", "float", "First switch-on before the encounter.", 90.0, ge=1.0, le=359.0),
        F("iterations", "int", "Iterations of the centring.", 1, ge=1, le=20),
    )),
)
_READ_MESSAGES = ReadMessages(read="{source}:1: cannot read the case file: {reason}",
                              encoding="{source}:{line}: TOML syntax: not UTF-8 text (byte {byte})",
                              syntax="{source}:{line}: TOML syntax: {error}")


@dataclass(frozen=True, kw_only=True)
class RevisitCase(RevisitProblem):
    """A validated case in SI: the planner's :class:`RevisitProblem` at the epoch (``t0_s = 0``, Earth-fixed and
    inertial frames coinciding), with where it came from and the planner options it asks for."""

    source: str
    epoch_utc: str
    lead_angle_rad: float
    iterations: int

    @property
    def earth(self) -> EarthModel:
        return EarthModel(mu_m3ps2=self.mu_m3ps2, re_m=self.re_m, j2=self.j2, rotation_radps=self.earth_rotation_radps)


def _num(x: float) -> str:
    """A bound as written (``0.0``, ``0.01``, ``6378137.0``), in exponent form when that is long (``3.9e+14``)."""
    text = repr(x)
    return text if len(text) <= 10 else f"{x:.6g}"


def _bound_text(f: Field) -> str:
    """``"must be in [lo, hi] (unit)"`` (``(`` for an open bound) or ``"must be >= lo (unit)"``, then the reason of
    the range (``f.why``) is added by the caller."""
    return f.bounds_text(number=_num) + (f" ({f.unit.label})" if f.unit.label else "")


def _finite(x) -> bool:
    """A finite float value (TOML integers beyond the float range are not)."""
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


def _value(f: Field, raw) -> tuple[object, str | None]:
    """``(value, None)`` for a good raw value of ``f`` (in its declared unit), ``(None, message)`` otherwise."""
    if f.kind == "epoch":
        try:
            if str(parse_epoch_utc(raw))[:4] != raw.strip()[:4]:  # datetime64[ns] wraps silently
                raise ValueError(f"must be within 1678-2261 (the span of int64 nanoseconds), got {raw!r}")
        except ValueError as exc:
            return None, str(exc).split(": ", 1)[-1]
        return raw, None
    if f.kind == "str":
        return raw, None if raw in f.choices else f"must be one of {', '.join(f.choices)}, got {raw!r}"
    ok_type = isinstance(raw, int) if f.kind == "int" else isinstance(raw, int | float)
    if isinstance(raw, bool) or not ok_type or not _finite(raw):
        unit = f" ({f.unit.label})" if f.unit.label else ""
        return None, f"must be a finite {'integer' if f.kind == 'int' else 'number'}{unit}, got {raw!r}"
    if not f.admits(raw):
        return None, f"{_bound_text(f)}, got {raw}" + (f" ({f.why})" if f.why else "")
    return raw, None


def _number(x) -> bool:
    """A value that passed its field's check (a bad one is None)."""
    return isinstance(x, float | int)


def _altitude_problems(a_km, e, re_m: float) -> list[str]:
    """The orbit against the plausible altitudes: perigee ``a (1 - e) - re`` from :data:`MIN_ALTITUDE_M`, ``a - re``
    up to :data:`MAX_ALTITUDE_M` (the scenario's checks, :mod:`sim.io.schema.checks`)."""
    if not _number(a_km):
        return []
    why, a_m, out = PLAUSIBLE["altitude_m"].why, a_km * 1e3, []
    if _number(e) and a_m * (1.0 - e) - re_m < MIN_ALTITUDE_M:
        hp_km = (a_m * (1.0 - e) - re_m) / 1e3
        out.append(f"perigee altitude a (1 - e) - re must be >= {MIN_ALTITUDE_M / 1e3:g} km, got {hp_km:.6g} km "
                   f"({why})")
    if a_m - re_m > MAX_ALTITUDE_M:
        out.append(f"altitude a - re must be <= {MAX_ALTITUDE_M / 1e3:g} km, got {(a_m - re_m) / 1e3:.6g} km ({why})")
    return out


def _acceleration_problem(thrust_n, mass_kg) -> str | None:
    """The thrust acceleration at switch-on against :data:`MAX_THRUST_ACCELERATION_MPS2`, or None."""
    if not (_number(thrust_n) and _number(mass_kg)) or thrust_n / mass_kg <= MAX_THRUST_ACCELERATION_MPS2:
        return None
    return (f"thrust / mass must be <= {MAX_THRUST_ACCELERATION_MPS2:g} m/s^2, got {thrust_n / mass_kg:.6g} m/s^2 "
            f"({THRUST_ACCELERATION_WHY})")


def load_case(path: str | Path) -> RevisitCase:
    """Read and validate a revisit case file (see the module docstring); raises :class:`ScenarioError`."""
    path = Path(path)
    name = path.name
    text = read_text(path, name, _READ_MESSAGES, ScenarioError)
    data = parse_text(text, tomllib.loads, name, _READ_MESSAGES, ScenarioError)
    loc = TomlLocator(text)
    errors: list[tuple[int, str]] = []

    def bad(keys: tuple, msg: str) -> None:
        errors.append((loc.line(keys), f"{name}:{loc.line(keys)}: {'.'.join(map(str, keys))}: {msg}"))

    names = [sec.name for sec in SECTIONS]
    for sec in data:
        if sec not in names:
            bad((sec,), f"unknown section (expected one of {', '.join(sorted(names))})")
        elif not isinstance(data[sec], dict):
            bad((sec,), "must be a table")
    for sec in SECTIONS:
        if sec.required and not isinstance(data.get(sec.name), dict):
            bad((sec.name,), "missing section")
    v: dict[str, object] = {}
    for sec in SECTIONS:
        table = data.get(sec.name) if isinstance(data.get(sec.name), dict) else {}
        for key in table:
            if sec.field_for(key) is None:
                bad((sec.name, key), f"unknown key (expected one of {', '.join(f.key for f in sec.fields)})")
        for f in sec.fields:
            if f.key not in table:
                if f.default is REQUIRED:
                    bad((sec.name, f.key), f"missing (required{', ' + f.unit.label if f.unit.label else ''})")
                v[f"{sec.name}.{f.key}"] = f.default
                continue
            v[f"{sec.name}.{f.key}"], problem = _value(f, table[f.key])
            if problem is not None:
                bad((sec.name, f.key), problem)
    re_m = v["model.re_m"] if v["model.re_m"] is not None else EARTH_RE_M
    a_km = v["satellite.a_km"]
    for problem in _altitude_problems(a_km, v["satellite.e"], re_m):
        bad(("satellite", "a_km"), problem)
    if (problem := _acceleration_problem(v["satellite.thrust_n"], v["satellite.mass_kg"])) is not None:
        bad(("satellite", "thrust_n"), problem)
    inc, lat = v["satellite.i_deg"], v["target.lat_deg"]
    if _number(inc) and _number(lat):
        if abs(math.sin(math.radians(lat))) > math.sin(math.radians(inc)) + 1e-12:
            bad(("target", "lat_deg"), f"the orbit (i = {inc} deg) never reaches |latitude| {abs(lat)} (deg)")
    if errors:
        raise ScenarioError([m for _, m in sorted(errors, key=lambda x: x[0])])
    mu = float(v["model.mu_m3ps2"])
    e, argp = float(v["satellite.e"]), math.radians(v["satellite.argp_deg"])
    ns = np.array([a_km * 1e3, e * math.cos(argp), e * math.sin(argp), math.radians(inc),
                   math.radians(v["satellite.raan_deg"]), math.radians(v["satellite.u_deg"])])
    sat = {k: float(v["satellite." + k]) for k in ("mass_kg", "thrust_n", "isp_s")}
    return RevisitCase(state_eci=nonsingular_to_cartesian(ns, mu), t0_s=0.0, **sat,
                       target_lat_rad=math.radians(lat), target_lon_rad=math.radians(v["target.lon_deg"]),
                       revolutions=int(v["target.revolutions"]), mu_m3ps2=mu, re_m=float(re_m),
                       j2=float(v["model.j2"]), earth_rotation_radps=float(v["model.earth_rotation_radps"]),
                       theta0_rad=0.0, pass_kind=str(v["target.pass"]), source=name,
                       epoch_utc=str(v["satellite.epoch_utc"]),
                       lead_angle_rad=math.radians(v["planner.lead_angle_deg"]),
                       iterations=int(v["planner.iterations"]))


# -- execution in the numerical propagator --------------------------------------------------------------

def target_unit_ecef(lat_rad: float, lon_rad: float) -> np.ndarray:
    """Unit vector of a geocentric latitude/longitude in the Earth-fixed frame, (3,)."""
    return np.array([math.cos(lat_rad) * math.cos(lon_rad), math.cos(lat_rad) * math.sin(lon_rad),
                     math.sin(lat_rad)])


def central_angle_rad(r_eci_m: np.ndarray, t_s, target_ecef: np.ndarray, rotation_radps: float) -> np.ndarray:
    """Central angle between sub-satellite points ``r_eci_m`` (k, 3) at ``t_s`` (k,) and a fixed target."""
    r = eci_to_ecef(r_eci_m, rotation_radps * np.asarray(t_s, dtype=float))
    c = np.einsum("...i,i->...", r / np.linalg.norm(r, axis=-1, keepdims=True), target_ecef)
    s = np.linalg.norm(np.cross(r / np.linalg.norm(r, axis=-1, keepdims=True), target_ecef), axis=-1)
    return np.arctan2(s, c)


def search_grid_s(t_off_s: float, t_encounter_s: float) -> np.ndarray:
    """Output times of the closest-approach search, s: every ``SEARCH_STEP_S`` within ``SEARCH_HALF_WIDTH_S`` of
    the planned encounter, after cut-off; at most ``2 * 900 / 2 + 2 = 902`` points whatever the case."""
    lo = max(t_off_s, t_encounter_s - SEARCH_HALF_WIDTH_S)
    return np.arange(lo, t_encounter_s + SEARCH_HALF_WIDTH_S + SEARCH_STEP_S, SEARCH_STEP_S)


def fly_plan(case: RevisitCase, t_on_s: float, t_off_s: float, sign: int, t_encounter_s: float) -> dict:
    """Execute one burn in the J2 propagator and measure it (see the module docstring).

    Returns a dict with ``burn_s, propellant_kg, dv_mps, delta_i_deg, delta_raan_deg, miss_km, t_closest_s``.
    """

    force = ForceModel(case.earth, atmosphere=None)
    s0 = np.asarray(case.state_eci, dtype=float)[None, :]
    s_on = propagate_states(force, s0, np.array([0.0, t_on_s])).state_eci[:, -1] if t_on_s > 0 else s0
    burn = max(t_off_s - t_on_s, 0.0)
    thrust = ConstantThrust(case.isp_s, thrust_rtn_n=np.array([[0.0, 0.0, sign * case.thrust_n]]))
    tr = propagate_states(force, s_on, np.array([0.0, burn]), mass_kg=case.mass_kg, thrust=thrust, t0_s=t_on_s)
    if tr.status[0] != 0:
        raise KeepsimError(f"{case.source}: the burn propagation failed numerically (status {tr.status[0]})")
    s_off, m_off = tr.state_eci[:, -1], float(tr.mass_kg[0, -1])
    t_rel = np.concatenate([[0.0], search_grid_s(t_off_s, t_encounter_s) - t_off_s])
    tr2 = propagate_states(force, s_off, np.unique(t_rel), t0_s=t_off_s)
    t_abs = t_off_s + tr2.t_s
    tgt = target_unit_ecef(case.target_lat_rad, case.target_lon_rad)
    ang = central_angle_rad(tr2.state_eci[0, :, :3], t_abs, tgt, case.earth.rotation_radps)
    k = int(np.argmin(ang))
    k0 = max(k - 1, 0)
    base_t, base_s = t_abs[k0], tr2.state_eci[:, k0]

    def angle2_at(t):  # the squared angle is smooth at a zero miss (the angle itself has a kink)
        st = propagate_states(force, base_s, np.array([0.0, t - base_t]), t0_s=base_t).state_eci[0, -1, :3]
        return float(central_angle_rad(st[None, :], np.array([t]), tgt, case.earth.rotation_radps)[0]) ** 2

    hi = t_abs[min(k + 1, t_abs.size - 1)]
    res = minimize_scalar(angle2_at, bounds=(base_t, hi), method="bounded", options={"xatol": 1e-6})
    if res.fun <= ang[k] ** 2:
        miss_rad, t_close = math.sqrt(float(res.fun)), float(res.x)
    else:
        miss_rad, t_close = float(ang[k]), float(t_abs[k])
    kep_on = cartesian_to_keplerian(s_on[0], case.earth.mu_m3ps2)
    kep_off = cartesian_to_keplerian(s_off[0], case.earth.mu_m3ps2)
    return {"burn_s": burn, "propellant_kg": case.mass_kg - m_off,
            "dv_mps": case.isp_s * G0_MPS2 * math.log(case.mass_kg / m_off),
            "delta_i_deg": math.degrees(kep_off[2] - kep_on[2]),
            "delta_raan_deg": math.degrees(float(wrap_pi(kep_off[3] - kep_on[3]))),
            "miss_km": miss_rad * case.earth.re_m / 1e3, "t_closest_s": t_close}


def make_problem(case: RevisitCase) -> RevisitProblem:
    """The planner's :class:`RevisitProblem` of a case (the case without its source and planner options)."""

    return RevisitProblem(**{f.name: getattr(case, f.name) for f in fields(RevisitProblem)})


def plan_case(case: RevisitCase, field: str, approximation: int, time_model: str = "auto"):
    """Run the planner on a case (field ``"central"``/``"j2"``, approximation 1/2); returns a RevisitPlan."""

    opts = PlannerOptions(field=field, approximation=approximation, lead_angle_rad=case.lead_angle_rad,
                          iterations=case.iterations, time_model=time_model)
    return plan_revisit(make_problem(case), opts)


def run_revisit(case_path: str | Path, out_dir: str | Path, progress: bool | None = False) -> dict:
    """Plan, fly and measure the four variants of one case; write ``out_dir/revisit.json``; return it.

    A variant whose planner finds no burn (thrust too low to meet the target before the pass) gets a row
    with ``"status": "infeasible"``, the planner's message and nulls; the others are still flown. Besides the
    four rows, ``"j2_report_time"`` holds the J2 version with the report's own time relation (eq. 3.47)
    instead of the mean-element one, flown the same way. ``progress``: a bar of the seven plans on stderr
    (None: when stderr is a terminal).
    """

    case = load_case(case_path)
    keys = ("t_on_s", "t_off_s", "thrust_sign", "burn_s", "propellant_kg", "dv_mps", "delta_i_deg",
            "delta_raan_deg", "miss_km", "t_closest_s", "planner_miss_km")

    def variant(field: str, approx: int, time_model: str = "auto") -> tuple[dict, object]:
        row = {"field": field, "approximation": approx}
        try:
            plan = plan_case(case, field, approx, time_model)
        except PlanError as exc:
            return {**row, **dict.fromkeys(keys), "time_model": None, "status": "infeasible",
                    "message": str(exc)}, None
        meas = fly_plan(case, plan.t_on_s, plan.t_off_s, plan.thrust_sign, plan.t_encounter_s)
        row.update({"t_on_s": plan.t_on_s, "t_off_s": plan.t_off_s, "thrust_sign": plan.thrust_sign, **meas,
                    "planner_miss_km": plan.miss_rad * case.earth.re_m / 1e3})
        out = {**{k: row[k] for k in ("field", "approximation", *keys)}, "time_model": plan.time_model,
               "status": "ok"}
        bad = [k for k in keys if isinstance(out[k], float) and not math.isfinite(out[k])]
        if bad:  # never a bare NaN in the JSON, never "ok" on numbers that are not
            out.update({k: None for k in bad}, status="failed",
                       message=f"non-finite {', '.join(bad)}: the plan or its flight left the model's range")
        return out, plan

    rows, report_time = [], []
    with Progress(7, "keepsim revisit", unit="plans", enabled=progress) as bar:
        for field, approx, model, into in (("central", 1, "auto", rows), ("central", 2, "auto", rows),
                                           ("j2", 1, "auto", rows), ("j2", 2, "auto", rows),
                                           ("j2", 1, "osculating", report_time),
                                           ("j2", 2, "osculating", report_time)):
            bar.set_postfix(f"{field} approximation {approx}, {model} time")
            into.append(variant(field, approx, model)[0])
            bar.update(1)
        bar.set_postfix("impulsive optimum")
        try:
            opts = PlannerOptions(field="j2", lead_angle_rad=case.lead_angle_rad)
            imp = impulsive_optimum(make_problem(case), opts)
            impulsive = (imp.dv_mps, imp.t_s)
        except PlanError:
            impulsive = (None, None)
        bar.update(1)
    out = {"cases": rows, "impulsive_dv_mps": impulsive[0], "impulsive_t_s": impulsive[1],
           "j2_report_time": report_time}
    out_path = Path(out_dir)
    try:
        out_path.mkdir(parents=True, exist_ok=True)
        (out_path / "revisit.json").write_text(json.dumps(out, indent=2, allow_nan=False) + "\n")
    except OSError as exc:
        raise KeepsimError(f"{out_path}: cannot write revisit.json: {exc.strerror}") from None
    return out


def revisit_main(args) -> int:
    """CLI entry: ``args.case`` (path to the TOML case) and ``args.out`` (output directory).

    Returns 0; a variant the planner found infeasible is noted on stderr (its row says why).
    """
    import sys

    out = run_revisit(args.case, args.out, progress=None)
    for r in out["cases"]:
        if r["status"] != "ok":
            print(f"keepsim revisit: {r['field']} approximation {r['approximation']}: {r['message']}",
                  file=sys.stderr)
    return 0
