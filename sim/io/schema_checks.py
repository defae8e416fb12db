"""Cross-field checks of the scenario sections, their prepare/finish hooks, and the limits they enforce.

A check is ``check(v, ctx) -> [(si_key, message)]`` of a section's SI values ``v`` (``None`` where
absent or invalid) and ``ctx`` (``{"force_model": values, ...}``, earlier sections); see
:mod:`sim.io.schema`, whose tables name them.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable

from sim.constants import EARTH_MU_M3PS2, EARTH_RE_M

#: Lowest altitude accepted for a shell or an explicit satellite (perigee), m.
MIN_ALTITUDE_M = 150e3
#: Largest altitude / semi-major axis accepted, km (beyond the Moon's distance), and satellites per shell.
MAX_ALTITUDE_KM = 1e6
MAX_SHELL_TOTAL = 100_000


def _propellant_below_mass(v: dict, ctx: dict) -> list:
    m, p = v.get("mass_kg"), v.get("propellant_kg")
    if m is not None and p is not None and not p < m:
        return [("propellant_kg", f"must be < mass_kg ({m:g} kg, the wet mass), got {p!r}")]
    return []


def _zonals_need_j2(v: dict, ctx: dict) -> list:
    if v.get("j2") is False and (v.get("zonals_max_degree") or 2) > 2:
        return [("zonals_max_degree", f"needs j2 = true, got {v['zonals_max_degree']}")]
    return []


def _cycle_range(v: dict, ctx: dict) -> list:
    lo, hi = v.get("f107_min_sfu"), v.get("f107_max_sfu")
    if lo is not None and hi is not None and hi < lo:
        return [("f107_max_sfu", f"must be >= f107_min_sfu ({lo:g} sfu), got {hi!r}")]
    return []


def _walker_geometry(v: dict, ctx: dict) -> list:
    total, planes, phasing = v.get("total"), v.get("planes"), v.get("phasing")
    out = []
    if total is not None and planes is not None and total % planes:
        out.append(("total", f"must be a multiple of planes ({planes}), got {total}"))
    if phasing is not None and planes is not None and phasing >= planes:
        out.append(("phasing", f"must be in [0, planes - 1] = [0, {planes - 1}], got {phasing}"))
    return out


def _nonempty_id(key: str) -> Callable:
    def check(v: dict, ctx: dict) -> list:
        s = v.get(key)
        return [(key, "must be a non-empty string")] if s is not None and not s.strip() else []
    return check


def _satellite_orbit(v: dict, ctx: dict) -> list:
    re_m = (ctx.get("force_model") or {}).get("re_m") or EARTH_RE_M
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
    r = v.get("r_eci_m")
    if r is not None and math.hypot(*r) - re_m < MIN_ALTITUDE_M:
        h_km = (math.hypot(*r) - re_m) / 1e3
        out.append(("r_eci_m", f"altitude |r| - Re must be >= {floor_km:g} km, got {h_km:.6g} km"))
    vel = v.get("v_eci_mps")
    if vel is not None and math.hypot(*vel) == 0.0:
        out.append(("v_eci_mps", "must not be zero"))
    return out


def _near_circular(v: dict, ctx: dict) -> list:
    """keepsim's mean elements are a near-circular theory: e < MAX_ECCENTRICITY (0.1) at the epoch."""
    from sim.mean_elements import MAX_ECCENTRICITY

    key, e = None, None
    if v.get("e") is not None:
        key, e = "e", v["e"]
    elif v.get("ex") is not None and v.get("ey") is not None:
        key, e = "ex", math.hypot(v["ex"], v["ey"])
    elif v.get("r_eci_m") is not None and v.get("v_eci_mps") is not None:
        mu = (ctx.get("force_model") or {}).get("mu_m3ps2") or EARTH_MU_M3PS2
        key, e = "v_eci_mps", osculating_eccentricity(v["r_eci_m"], v["v_eci_mps"], mu)
    if e is not None and e >= MAX_ECCENTRICITY and not (key == "ex" and e >= 1.0):  # that one: _satellite_orbit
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


def _at_most(*limits) -> Callable:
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


def _cartesian_osculating(v: dict, ctx: dict) -> list:
    if v.get("element_set") == "cartesian" and v.get("elements") == "mean":
        return [("elements", "Cartesian states are osculating: set elements = 'osculating' (or leave it out)")]
    return []


def _run_span(v: dict, ctx: dict) -> list:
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


def _satellite_finish(v: dict, ctx: dict) -> None:
    if v.get("altitude_m") is not None:
        re_m = (ctx.get("force_model") or {}).get("re_m") or EARTH_RE_M
        v["a_m"] = re_m + v.pop("altitude_m")
    v.pop("altitude_m", None)


def _infer_element_set(raw: dict) -> dict:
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


def _policy_kind(v: dict, ctx: dict) -> list:
    kind = v.get("kind")
    if kind is None:
        return []
    if ":" in kind and not re.fullmatch(r"[A-Za-z_][\w.]*:[A-Za-z_]\w*", kind):
        return [("kind", f"must be a registered name or 'module:Class', got {kind!r}")]
    if ":" not in kind and not re.fullmatch(r"[A-Za-z][\w-]*", kind):
        return [("kind", f"must be a registered name (letters, digits, - and _) or 'module:Class', got {kind!r}")]
    return []


def _outage_order(v: dict, ctx: dict) -> list:
    t0, t1 = v.get("start_s"), v.get("end_s")
    if t0 is not None and t1 is not None and not t1 > t0:
        return [("end_s", f"must be after start_days ({t0 / 86400.0:g} days), got {t1 / 86400.0:g} days")]
    return []


def _sphere_replaces_box(v: dict, ctx: dict) -> None:
    if v.get("sphere_radius_m") is not None:
        v["volume_rtn_m"] = None


def _distinct_chief_deputy(v: dict, ctx: dict) -> list:
    if v.get("chief") is not None and v.get("chief") == v.get("deputy"):
        return [("deputy", f"must differ from chief, got {v['deputy']!r}")]
    return []
