"""Cross-field checks of the scenario sections, their prepare/finish hooks, and the limits they enforce.

A check is ``check(v, ctx) -> [(si_key, message)]`` of a section's SI values ``v`` (``None`` where
absent or invalid) and ``ctx`` (``{"force_model": values, ...}``, earlier sections); see
:mod:`sim.io.schema.fields`, whose tables name them.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable

from sim.core.constants import EARTH_MU_M3PS2, EARTH_RE_M
from sim.core.plausible import MAX_ALTITUDE_M, MIN_ALTITUDE_M, PLAUSIBLE
from sim.forces.atmosphere import implausible_density
from sim.kernels.mean_elements import MAX_ECCENTRICITY

#: Most satellites in one run: shells, explicit satellites and imports together. A run's memory and time grow
#: with it (the states, the tables, the screening); 100,000 is beyond every constellation filed.
MAX_FLEET_SATELLITES = 100_000


def propellant_below_mass(v: dict, ctx: dict) -> list:
    m, p = v.get("mass_kg"), v.get("propellant_kg")
    if m is not None and p is not None and not p < m:
        return [("propellant_kg", f"must be < mass_kg ({m:g} kg, the wet mass), got {p!r}")]
    return []


def thrust_acceleration(v: dict, ctx: dict) -> list:
    """Thrust / wet mass within ``PLAUSIBLE["thrust_acceleration_mps2"]`` (finite burns of microseconds stall)."""
    f, m = v.get("thrust_n"), v.get("mass_kg")
    p = PLAUSIBLE["thrust_acceleration_mps2"]
    if f is not None and m and not p.admits(f / m):
        return [("thrust_n", f"thrust / mass_kg must be <= {p.hi:g} m/s^2, got {f / m:.6g} m/s^2 ({p.why})")]
    return []


def zonals_need_j2(v: dict, ctx: dict) -> list:
    if v.get("j2") is False and (v.get("zonals_max_degree") or 2) > 2:
        return [("zonals_max_degree", f"needs j2 = true, got {v['zonals_max_degree']}")]
    return []


def cycle_range(v: dict, ctx: dict) -> list:
    lo, hi = v.get("f107_min_sfu"), v.get("f107_max_sfu")
    if lo is not None and hi is not None and hi < lo:
        return [("f107_max_sfu", f"must be >= f107_min_sfu ({lo:g} sfu), got {hi!r}")]
    return []


def walker_geometry(v: dict, ctx: dict) -> list:
    total, planes, phasing = v.get("total"), v.get("planes"), v.get("phasing")
    out = []
    if total is not None and planes is not None and total % planes:
        out.append(("total", f"must be a multiple of planes ({planes}), got {total}"))
    if phasing is not None and planes is not None and phasing >= planes:
        out.append(("phasing", f"must be in [0, planes - 1] = [0, {planes - 1}], got {phasing}"))
    return out


def nonempty_id(key: str) -> Callable:
    def check(v: dict, ctx: dict) -> list:
        s = v.get(key)
        return [(key, "must be a non-empty string")] if s is not None and not s.strip() else []
    return check


def satellite_orbit(v: dict, ctx: dict) -> list:
    """An explicit satellite's orbit is one keepsim keeps: a bound ellipse, its perigee (or its position) at least
    :data:`MIN_ALTITUDE_M` up, ``a - Re`` (or ``|r| - Re``) at most :data:`MAX_ALTITUDE_M`, a non-zero velocity."""
    re_m = _re_m(ctx)
    floor_km = MIN_ALTITUDE_M / 1e3
    out = []
    ex, ey = v.get("ex"), v.get("ey")
    e = math.hypot(ex, ey) if ex is not None and ey is not None else v.get("e")
    if ex is not None and ey is not None and not e < 1.0:
        out.append(("ex", f"eccentricity hypot(ex, ey) must be < 1, got {e:g}"))
        e = None
    key = "a_m" if v.get("a_m") is not None else "altitude_m"
    a = v["a_m"] if key == "a_m" else (None if v.get("altitude_m") is None else re_m + v["altitude_m"])
    if a is not None and e is not None and a * (1.0 - e) - re_m < MIN_ALTITUDE_M:
        hp_km = (a * (1.0 - e) - re_m) / 1e3
        out.append((key, f"perigee altitude a (1 - e) - Re must be >= {floor_km:g} km, got {hp_km:.6g} km"))
    if key == "a_m" and a is not None and (problem := _too_high("a - Re", a - re_m)):
        out.append((key, problem))
    r = v.get("r_eci_m")
    if r is not None and math.hypot(*r) - re_m < MIN_ALTITUDE_M:
        h_km = (math.hypot(*r) - re_m) / 1e3
        out.append(("r_eci_m", f"altitude |r| - Re must be >= {floor_km:g} km, got {h_km:.6g} km"))
    elif r is not None and (problem := _too_high("altitude |r| - Re", math.hypot(*r) - re_m)):
        out.append(("r_eci_m", problem))
    vel = v.get("v_eci_mps")
    if vel is not None and math.hypot(*vel) == 0.0:
        out.append(("v_eci_mps", "must not be zero"))
    return out


def _too_high(what: str, h_m: float) -> str | None:
    """The message for an altitude ``what`` of ``h_m`` above :data:`MAX_ALTITUDE_M` (the plausible range's top:
    an ``a_km`` or ``r_eci_km`` written in metres), or None."""
    if h_m <= MAX_ALTITUDE_M:
        return None
    return (f"{what} must be <= {MAX_ALTITUDE_M / 1e3:g} km, got {h_m / 1e3:.6g} km "
            f"({PLAUSIBLE['altitude_m'].why})")


def exponential_density(v: dict, ctx: dict) -> list:
    """The base density of an exponential atmosphere against Vallado's table 8-4 at its base altitude (a density in
    g/cm^3 or 1000 times too large is a unit mistake, :func:`sim.forces.atmosphere.implausible_density`)."""
    rho0, h0 = v.get("rho0_kgpm3"), v.get("h0_m")
    if rho0 is None or h0 is None:
        return []
    problem = implausible_density(rho0, h0, f"h0_km = {h0 / 1e3:g}")
    return [] if problem is None else [("rho0_kgpm3", problem)]


def near_circular(v: dict, ctx: dict) -> list:
    """keepsim's mean elements are a near-circular theory: e < MAX_ECCENTRICITY (0.1) at the epoch."""

    key, e = None, None
    if v.get("e") is not None:
        key, e = "e", v["e"]
    elif v.get("ex") is not None and v.get("ey") is not None:
        key, e = "ex", math.hypot(v["ex"], v["ey"])
    elif v.get("r_eci_m") is not None and v.get("v_eci_mps") is not None:
        if math.hypot(*v["r_eci_m"]) - _re_m(ctx) > MAX_ALTITUDE_M:
            return []  # a position in metres under r_eci_km: satellite_orbit reports it
        mu = (ctx.get("force_model") or {}).get("mu_m3ps2") or EARTH_MU_M3PS2
        key, e = "v_eci_mps", osculating_eccentricity(v["r_eci_m"], v["v_eci_mps"], mu)
    if e is not None and e >= MAX_ECCENTRICITY and not (key == "ex" and e >= 1.0):  # that one: satellite_orbit
        return [(key, f"eccentricity {e:.6g} is too large: keepsim's near-circular mean-element theory needs "
                      f"e < {MAX_ECCENTRICITY:g}" + (" (is the orbit bound?)" if e >= 1.0 else ""))]
    return []


def osculating_eccentricity(r_m, v_mps, mu_m3ps2: float) -> float:
    """``|e|`` of ``e = ((v^2 - mu/r) r - (r . v) v) / mu`` (inf for r = 0)."""
    r, w = tuple(map(float, r_m)), tuple(map(float, v_mps))
    rn = math.sqrt(sum(x * x for x in r))
    if rn == 0.0:
        return math.inf
    v2, rv = sum(x * x for x in w), sum(a * b for a, b in zip(r, w, strict=True))
    return math.sqrt(sum(((v2 - mu_m3ps2 / rn) * a - rv * b) ** 2 for a, b in zip(r, w, strict=True))) / mu_m3ps2


def at_most(*limits) -> Callable:
    """A check of upper limits ``(si_key, max_si, factor, unit)`` (the message in ``si / factor`` ``unit``)."""
    def check(v: dict, ctx: dict) -> list:
        out = []
        for key, top, factor, unit in limits:
            x = v.get(key)
            if x is not None and x > top:
                u = f" {unit}" if unit else ""
                shown = f"{x / factor:.6g}" if x < 1e300 else "more than 1e300"
                out.append((key, f"must be <= {top / factor:g}{u}, got {shown}{u}"))
        return out
    return check


def cartesian_osculating(v: dict, ctx: dict) -> list:
    if v.get("element_set") == "cartesian" and v.get("elements") == "mean":
        return [("elements", "Cartesian states are osculating: set elements = 'osculating' (or leave it out)")]
    return []


def run_span(v: dict, ctx: dict) -> list:
    """At least 1 s, and the end inside the int64-nanosecond clock (datetime64[ns] ends 2262-04-11)."""
    d, epoch = v.get("duration_s"), v.get("epoch_utc")
    if d is None:
        return []
    if d < 1.0:
        return [("duration_s", f"must be at least 1 s (keepsim's clock counts nanoseconds), got {d:.6g} s")]
    if epoch is not None:
        import numpy as np

        start_ns = int(np.datetime64(epoch.rstrip("Z"), "ns").astype(np.int64))
        if start_ns + d * 1e9 >= 2.0**63:
            return [("duration_s", "the run would end after 2262-04-11T23:47:16Z, the last epoch of keepsim's "
                                   "int64-nanosecond clock")]
    return []


def satellite_finish(v: dict, ctx: dict) -> None:
    if v.get("altitude_m") is not None:
        re_m = (ctx.get("force_model") or {}).get("re_m") or EARTH_RE_M
        v["a_m"] = re_m + v.pop("altitude_m")
    v.pop("altitude_m", None)


def infer_element_set(raw: dict) -> dict:
    if isinstance(raw, dict) and "element_set" not in raw:
        keys = set(raw)
        if keys & {"r_eci_m", "r_eci_km", "v_eci_mps"}:
            kind = "cartesian"
        elif keys & {"ex", "ey", "u_deg", "u_rad"}:
            kind = "nonsingular"
        else:
            kind = "keplerian"
        raw = {**raw, "element_set": kind}
    return raw


def policy_kind(v: dict, ctx: dict) -> list:
    kind = v.get("kind")
    if kind is None:
        return []
    if ":" in kind and not re.fullmatch(r"[A-Za-z_][\w.]*:[A-Za-z_]\w*", kind):
        return [("kind", f"must be a registered name or 'module:Class', got {kind!r}")]
    if ":" not in kind and not re.fullmatch(r"[A-Za-z][\w-]*", kind):
        return [("kind", f"must be a registered name (letters, digits, - and _) or 'module:Class', got {kind!r}")]
    return []


def outage_order(v: dict, ctx: dict) -> list:
    t0, t1 = v.get("start_s"), v.get("end_s")
    if t0 is not None and t1 is not None and not t1 > t0:
        return [("end_s", f"must be after start_days ({t0 / 86400.0:g} days), got {t1 / 86400.0:g} days")]
    return []


def sphere_replaces_box(v: dict, ctx: dict) -> None:
    if v.get("sphere_radius_m") is not None:
        v["volume_rtn_m"] = None


def distinct_chief_deputy(v: dict, ctx: dict) -> list:
    if v.get("chief") is not None and v.get("chief") == v.get("deputy"):
        return [("deputy", f"must differ from chief, got {v['deputy']!r}")]
    return []


# -- injection biases ------------------------------------------------------------------------------------------
#: The SI keys of the injection biases (declared in :func:`sim.io.schema.fields._bias_fields`).
BIAS_SI_KEYS = ("injection_bias_a_m", "injection_bias_i_rad", "injection_bias_raan_rad", "injection_bias_phase_rad",
                "injection_bias_e", "injection_bias_e_angle_rad")


def _bias_problems(b: dict, a_m: float, ex: float, ey: float, i_rad: float | None, re_m: float) -> list:
    """What the biases ``b`` (SI, ``None`` or 0 where absent) do wrong to mean elements ``(a, ex, ey, i)``.

    With ``(ex, ey) += e_b (cos w, sin w)`` the biased perigee altitude is ``(a + da) (1 - |e|) - Re``; it must stay
    >= :data:`MIN_ALTITUDE_M`, ``|e|`` below the near-circular limit and ``i + di`` in [0, 180] deg. A nominal orbit
    already outside those limits gets no message here (its own keys report it). The semi-major axis bias is blamed
    when it alone brings the perigee down, the eccentricity bias otherwise.
    """

    floor_km = MIN_ALTITUDE_M / 1e3
    da, di = b.get("injection_bias_a_m") or 0.0, b.get("injection_bias_i_rad") or 0.0
    de, w = b.get("injection_bias_e") or 0.0, b.get("injection_bias_e_angle_rad") or 0.0
    out = []
    e0 = math.hypot(ex, ey)
    if e0 < MAX_ECCENTRICITY and a_m * (1.0 - e0) - re_m >= MIN_ALTITUDE_M:
        e1 = math.hypot(ex + de * math.cos(w), ey + de * math.sin(w))
        hp_a_km = ((a_m + da) * (1.0 - e0) - re_m) / 1e3
        hp_km = ((a_m + da) * (1.0 - e1) - re_m) / 1e3
        if da and hp_a_km < floor_km:
            out.append(("injection_bias_a_m", f"with the bias the perigee altitude a (1 - e) - Re must be >= "
                                              f"{floor_km:g} km, got {hp_a_km:.6g} km"))
        if de and e1 >= MAX_ECCENTRICITY:
            out.append(("injection_bias_e", f"with the bias the eccentricity is {e1:.6g}: keepsim's near-circular "
                                            f"mean-element theory needs e < {MAX_ECCENTRICITY:g}"))
        elif de and hp_a_km >= floor_km and hp_km < floor_km:
            out.append(("injection_bias_e", f"with the bias the perigee altitude a (1 - e) - Re must be >= "
                                            f"{floor_km:g} km, got {hp_km:.6g} km"))
    if di and i_rad is not None and 0.0 <= i_rad <= math.pi and not 0.0 <= i_rad + di <= math.pi:
        out.append(("injection_bias_i_rad", f"with the bias the inclination must be in [0, 180] deg, got "
                                            f"{math.degrees(i_rad + di):.6g} deg"))
    return out


def _re_m(ctx: dict) -> float:
    return (ctx.get("force_model") or {}).get("re_m") or EARTH_RE_M


def shell_bias(v: dict, ctx: dict) -> list:
    """A shell's biases against its circular orbits (inclination: Walker shells; sun-synchronous at the build)."""
    if v.get("altitude_m") is None:
        return []
    re_m = _re_m(ctx)
    return _bias_problems(v, re_m + v["altitude_m"], 0.0, 0.0, v.get("inclination_rad"), re_m)


def satellite_bias(v: dict, ctx: dict) -> list:
    """An explicit satellite's biases against its elements as given (Cartesian states: checked at the build)."""
    re_m = _re_m(ctx)
    a = v.get("a_m") if v.get("a_m") is not None else (None if v.get("altitude_m") is None else re_m + v["altitude_m"])
    if v.get("element_set") == "keplerian" and None not in (v.get("e"), v.get("argp_rad")):
        ex, ey = v["e"] * math.cos(v["argp_rad"]), v["e"] * math.sin(v["argp_rad"])
    elif v.get("element_set") == "nonsingular" and None not in (v.get("ex"), v.get("ey")):
        ex, ey = v["ex"], v["ey"]
    else:
        return []
    return [] if a is None else _bias_problems(v, a, ex, ey, v.get("i_rad"), re_m)


def plane_bias(v: dict, ctx: dict) -> list:
    """A [[plane_biases]] entry: its shell, plane and slot exist; its biases, over the shell's, stay in the domain.

    The domain is checked with the shell's values for the keys the entry leaves out (a slot's entry is not combined
    with its plane's here; the fleet builder checks every satellite's final biases).
    """
    shells, k = ctx.get("shells") or [], v.get("shell")
    if k is None:
        return []
    if k > len(shells):
        return [("shell", f"must be <= {len(shells)}, the number of [[shells]] tables, got {k}" if shells
                 else "there is no [[shells]] table to bias")]
    sh, out = shells[k - 1], []
    planes, total, plane, slot = sh.get("planes"), sh.get("total"), v.get("plane"), v.get("slot")
    if planes is not None and plane is not None and plane > planes:
        out.append(("plane", f"must be <= {planes}, the planes of shells[{k - 1}], got {plane}"))
    if planes and total is not None and slot is not None and slot > total // planes:
        out.append(("slot", f"must be <= {total // planes}, the satellites per plane of shells[{k - 1}], got {slot}"))
    given = {key for key in BIAS_SI_KEYS if v.get(key) is not None}
    if given and sh.get("altitude_m") is not None:
        both = {key: v[key] if key in given else sh.get(key) for key in BIAS_SI_KEYS}
        re_m = _re_m(ctx)
        for key, message in _bias_problems(both, re_m + sh["altitude_m"], 0.0, 0.0, sh.get("inclination_rad"), re_m):
            if key in given or (key == "injection_bias_e" and "injection_bias_e_angle_rad" in given):
                out.append((key if key in given else "injection_bias_e_angle_rad", message))
    return out
