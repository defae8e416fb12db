"""CCSDS OPM in KVN: orbit parameter messages (CCSDS 502.0-B-2, 2009, sec. 3) to and from :class:`Opm` in SI.

A state vector, spacecraft parameters and any number of MANEUVER blocks (``MAN_DV_1..3`` in km/s, m/s inside);
:func:`opm_maneuvers_from_plan` turns a keepsim manoeuvre plan into OPM manoeuvres. A keyword the standard does
not define is an error naming its line. Re-exported by :mod:`sim.io.ccsds`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.io.ccsds import kvn
from sim.io.ccsds.kvn import KM, CcsdsFormatError, format_ccsds_time

__all__ = ["Opm", "OpmManeuver", "format_opm", "opm_maneuvers_from_plan", "parse_opm", "read_opm", "write_opm"]

@dataclass(frozen=True, eq=False)
class OpmManeuver:
    """An OPM manoeuvre: ``dv_mps`` (3,) m/s in ``ref_frame`` (RTN: radial, transverse, normal),
    ignition epoch, ``duration_s`` >= 0 (0: impulsive), ``delta_mass_kg`` <= 0."""

    epoch_ignition: np.datetime64
    dv_mps: np.ndarray
    duration_s: float = 0.0
    delta_mass_kg: float = 0.0
    ref_frame: str = "RTN"
    comments: tuple = ()


@dataclass(frozen=True, eq=False)
class Opm:
    """An orbit parameter message: state at ``epoch`` (``r_eci_m`` m, ``v_eci_mps`` m/s), optional
    spacecraft parameters (``mass_kg`` and others in ``spacecraft``: SOLAR_RAD_AREA/DRAG_AREA m^2,
    SOLAR_RAD_COEFF/DRAG_COEFF), manoeuvres; ``extra`` keeps other keywords (Keplerian, covariance) verbatim."""

    object_name: str
    object_id: str
    epoch: np.datetime64
    r_eci_m: np.ndarray
    v_eci_mps: np.ndarray
    maneuvers: tuple = ()
    mass_kg: float | None = None
    spacecraft: dict = field(default_factory=dict)
    center_name: str = "EARTH"
    ref_frame: str = "EME2000"
    originator: str = "KEEPSIM"
    creation_date: np.datetime64 | None = None
    version: str = "2.0"
    comments: tuple = ()
    extra: dict = field(default_factory=dict)


_SC_UNITS = {"SOLAR_RAD_AREA": "m**2", "SOLAR_RAD_COEFF": None, "DRAG_AREA": "m**2", "DRAG_COEFF": None}
_KEPLER = ("SEMI_MAJOR_AXIS", "ECCENTRICITY", "INCLINATION", "RA_OF_ASC_NODE", "ARG_OF_PERICENTER",
           "TRUE_ANOMALY", "MEAN_ANOMALY", "GM")
#: The OPM keywords (CCSDS 502.0-B-2 tables 3-1..3-3, -B-3 table 3-3) kept verbatim in ``Opm.extra``.
_OPM_OTHER = kvn.ODM_HEADER | kvn.ODM_COVARIANCE | frozenset(_KEPLER + ("REF_FRAME_EPOCH",))
_MAN_KEYS = ("MAN_EPOCH_IGNITION", "MAN_DURATION", "MAN_DELTA_MASS", "MAN_REF_FRAME", "MAN_DV_1", "MAN_DV_2",
             "MAN_DV_3")


def opm_maneuvers_from_plan(epoch, t_ns, dv_rtn_mps, duration_s=0.0, delta_mass_kg=0.0) -> tuple:
    """OPM manoeuvres from a keepsim plan: ignition ``epoch + t_ns`` (n,), ``dv_rtn_mps`` (n, 3)."""
    t = np.datetime64(epoch, "ns") + np.asarray(t_ns, dtype=np.int64).reshape(-1).astype("timedelta64[ns]")
    dv = np.asarray(dv_rtn_mps, dtype=float).reshape(-1, 3)
    dur = np.broadcast_to(np.asarray(duration_s, dtype=float), t.shape)
    dm = np.broadcast_to(np.asarray(delta_mass_kg, dtype=float), t.shape)
    return tuple(OpmManeuver(t[i], dv[i], float(dur[i]), float(dm[i])) for i in range(t.size))


def parse_opm(text: str, source: str = "<opm>") -> Opm:
    """Parse a KVN OPM (CCSDS 502.0-B-2 sec. 3) with any number of MANEUVER blocks into :class:`Opm`."""
    lines = kvn.lex(text, source)
    if not lines or lines[0].key != "CCSDS_OPM_VERS":
        raise CcsdsFormatError(source, lines[0].no if lines else 0, "CCSDS_OPM_VERS", "must be the first keyword")
    got, kw, sc, extra, comments, mans, man, pending = {}, {}, {}, {}, [], [], None, []
    state = np.full(6, np.nan)
    state_idx = {k: (n, u) for n, (k, u) in enumerate(kvn.STATE)}

    def close(no):
        if man is not None:
            kvn.need(source, man, _MAN_KEYS, "a MANEUVER block", man["_line"])
            mans.append(OpmManeuver(man["MAN_EPOCH_IGNITION"], np.array([man[f"MAN_DV_{i}"] for i in (1, 2, 3)]),
                                    man["MAN_DURATION"], man["MAN_DELTA_MASS"], man["MAN_REF_FRAME"],
                                    tuple(man["_comments"])))

    for ln in lines:
        k = ln.key
        if k is None or k in kvn.BLOCK:
            raise CcsdsFormatError(source, ln.no, "", f"expected 'KEYWORD = value', got {ln.value or k!r}")
        if k == "COMMENT":  # a comment belongs to the section that the next keyword opens or continues
            pending.append(ln.value)
            continue
        if k == "MAN_EPOCH_IGNITION":
            close(ln.no)
            man = {"_line": ln.no, "_comments": pending, k: kvn.epoch(source, ln)}
            pending = []
            continue
        (man["_comments"] if man is not None and k.startswith("MAN_") else comments).extend(pending)
        pending = []
        if k.startswith("USER_DEFINED_"):
            extra[k] = kvn.raw(ln)
            continue
        if k.startswith("MAN_"):
            if man is None or k in man:
                raise CcsdsFormatError(source, ln.no, k, "must follow its own MAN_EPOCH_IGNITION")
            if k == "MAN_REF_FRAME":
                man[k] = ln.value
            elif k in _MAN_KEYS:
                man[k] = kvn.num(source, ln, {"MAN_DURATION": "s", "MAN_DELTA_MASS": "kg"}.get(k, "km/s"))
                man[k] *= KM if k.startswith("MAN_DV") else 1.0
                if k == "MAN_DELTA_MASS" and man[k] > 0:
                    raise CcsdsFormatError(source, ln.no, k, f"must be <= 0 kg, got {ln.value}")
                if k == "MAN_DURATION" and man[k] < 0:
                    raise CcsdsFormatError(source, ln.no, k, f"must be >= 0 s, got {ln.value}")
            else:
                raise CcsdsFormatError(source, ln.no, k, "unknown manoeuvre keyword")
            continue
        if man is not None:
            raise CcsdsFormatError(source, ln.no, k, "only MAN_* keywords may follow a MANEUVER block")
        if k in got:
            raise CcsdsFormatError(source, ln.no, k, f"repeated (first at line {got[k]})")
        got[k] = ln.no
        if k in state_idx:
            n, unit = state_idx[k]
            state[n] = kvn.num(source, ln, unit) * KM
        elif k in ("CREATION_DATE", "EPOCH"):
            kw[k.lower()] = kvn.epoch(source, ln)
        elif k in ("CCSDS_OPM_VERS", "ORIGINATOR", "OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME"):
            kw["version" if k == "CCSDS_OPM_VERS" else k.lower()] = ln.value
        elif k == "TIME_SYSTEM":
            kvn.check_utc(source, ln)
        elif k == "MASS":
            kw["mass_kg"] = kvn.num(source, ln, "kg")
        elif k in _SC_UNITS:
            sc[k] = kvn.num(source, ln, _SC_UNITS[k])
        else:
            if k not in _OPM_OTHER:  # no reader of OPMs has a lenient mode
                kvn.unknown_keyword(source, ln, "unknown OPM keyword (not in CCSDS 502.0-B-2/-B-3)", True, [])
            extra[k] = kvn.raw(ln)
    close(0)
    comments.extend(pending)
    kvn.need(source, got, ("CREATION_DATE", "ORIGINATOR", "OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME",
                        "TIME_SYSTEM", "EPOCH") + tuple(k for k, _ in kvn.STATE), "the OPM", lines[0].no)
    return Opm(r_eci_m=state[:3], v_eci_mps=state[3:], maneuvers=tuple(mans), spacecraft=sc, extra=extra,
               comments=tuple(comments), **kw)


def read_opm(path) -> Opm:
    """Read a KVN OPM file (see :func:`parse_opm`)."""
    return parse_opm(kvn.read(path), str(path))


def format_opm(opm: Opm, *, time_decimals: int = 6) -> str:
    """KVN text of an :class:`Opm` (km, km/s for the state and MAN_DV; s, kg otherwise)."""
    created = opm.creation_date if opm.creation_date is not None else np.datetime64("now", "ns")
    out = [kvn.kv("CCSDS_OPM_VERS", opm.version), kvn.kv("CREATION_DATE", format_ccsds_time(created, 3)),
           kvn.kv("ORIGINATOR", opm.originator), *[f"COMMENT {c}" for c in opm.comments],
           kvn.kv("OBJECT_NAME", opm.object_name), kvn.kv("OBJECT_ID", opm.object_id),
           kvn.kv("CENTER_NAME", opm.center_name), kvn.kv("REF_FRAME", opm.ref_frame), kvn.kv("TIME_SYSTEM", "UTC"),
           kvn.kv("EPOCH", format_ccsds_time(opm.epoch, time_decimals))]
    sv = np.concatenate([np.asarray(opm.r_eci_m, float), np.asarray(opm.v_eci_mps, float)]) / KM
    out += [kvn.kv(k, repr(float(x)), u) for (k, u), x in zip(kvn.STATE, sv, strict=True)]
    late = [k for k in opm.extra if k.startswith(("COV_REF_FRAME", "C", "USER_DEFINED_")) and k not in _KEPLER]
    out += [kvn.kv(k, v) for k, v in opm.extra.items() if k not in late]
    if opm.mass_kg is not None:
        out.append(kvn.kv("MASS", repr(float(opm.mass_kg)), "kg"))
    out += [kvn.kv(k, repr(float(v)), _SC_UNITS[k]) for k, v in opm.spacecraft.items()]
    out += [kvn.kv(k, opm.extra[k]) for k in late if not k.startswith("USER_DEFINED_")]
    for m in opm.maneuvers:
        dv = np.asarray(m.dv_mps, dtype=float).reshape(3)
        if not (np.all(np.isfinite(dv)) and m.duration_s >= 0 and m.delta_mass_kg <= 0):
            raise ValueError(f"OpmManeuver at {m.epoch_ignition}: need finite dv_mps, duration_s >= 0 s and "
                             f"delta_mass_kg <= 0 kg, got {dv}, {m.duration_s}, {m.delta_mass_kg}")
        out += ["", *[f"COMMENT {c}" for c in m.comments],
                kvn.kv("MAN_EPOCH_IGNITION", format_ccsds_time(m.epoch_ignition, time_decimals)),
                kvn.kv("MAN_DURATION", repr(float(m.duration_s)), "s"),
                kvn.kv("MAN_DELTA_MASS", repr(float(m.delta_mass_kg)), "kg"), kvn.kv("MAN_REF_FRAME", m.ref_frame)]
        out += [kvn.kv(f"MAN_DV_{i + 1}", f"{dv[i] / KM:.15e}", "km/s") for i in range(3)]
    out += [kvn.kv(k, opm.extra[k]) for k in late if k.startswith("USER_DEFINED_")]
    return "\n".join(out) + "\n"


def write_opm(path, opm: Opm, *, time_decimals: int = 6) -> None:
    """Write :func:`format_opm` text to ``path`` (one OPM; a plan is one OPM with several manoeuvres)."""
    kvn.write(path, format_opm(opm, time_decimals=time_decimals))
