"""CCSDS CDM in KVN: conjunction data messages (CCSDS 508.0-B-1, 2013) to and from :class:`Cdm` in SI.

Header, relative metadata/data (TCA, miss, relative RTN state, Pc) and two object sections (metadata, OD data,
state in km, km/s, RTN covariance lower triangle in m^2, m^2/s, m^2/s^2). ``COMMENT HBR = 10 [m]`` (CARA's
convention) becomes ``hbr_m``. Re-exported by :mod:`sim.io.ccsds`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from sim.io.ccsds import kvn
from sim.io.ccsds.kvn import KM, CcsdsFormatError, Line, format_ccsds_time

__all__ = ["CDM_COV_KEYS", "Cdm", "CdmObject", "format_cdm", "parse_cdm", "read_cdm", "write_cdm"]

_LABELS = ("R", "T", "N", "RDOT", "TDOT", "NDOT")
#: CDM RTN covariance keywords, lower triangle row by row (CCSDS 508.0-B-1), with their (row, column).
CDM_COV_KEYS = tuple((f"C{_LABELS[i]}_{_LABELS[j]}", i, j) for i in range(6) for j in range(i + 1))

_CDM_REL_UNITS = {"MISS_DISTANCE": "m", "RELATIVE_SPEED": "m/s", **{f"RELATIVE_POSITION_{a}": "m" for a in "RTN"},
                  **{f"RELATIVE_VELOCITY_{a}": "m/s" for a in "RTN"}}
_CDM_META = ("OBJECT", "OBJECT_DESIGNATOR", "CATALOG_NAME", "OBJECT_NAME", "INTERNATIONAL_DESIGNATOR",
             "OBJECT_TYPE", "OPERATOR_CONTACT_POSITION", "OPERATOR_ORGANIZATION", "OPERATOR_PHONE",
             "OPERATOR_EMAIL", "EPHEMERIS_NAME", "COVARIANCE_METHOD", "MANEUVERABLE", "ORBIT_CENTER", "REF_FRAME",
             "GRAVITY_MODEL", "ATMOSPHERIC_MODEL", "N_BODY_PERTURBATIONS", "SOLAR_RAD_PRESSURE", "EARTH_TIDES",
             "INTRACK_THRUST")
#: Keywords of CCSDS 508.0-B-1 (CDM 1.0) and 508.0-B-2 (CDM 2.0) beyond those parsed into fields; any other
#: keyword (except ``USER_DEFINED_*``) is an error, or a warning with ``strict=False`` (``--lenient``).
_CDM_OTHER = frozenset("""
CLASSIFICATION CONJUNCTION_ID MAHALANOBIS_DISTANCE APPROACH_ANGLE START_SCREEN_PERIOD STOP_SCREEN_PERIOD SCREEN_TYPE
SCREEN_VOLUME_FRAME SCREEN_VOLUME_SHAPE SCREEN_VOLUME_RADIUS SCREEN_VOLUME_X SCREEN_VOLUME_Y SCREEN_VOLUME_Z
SCREEN_ENTRY_TIME SCREEN_EXIT_TIME SCREEN_PC_THRESHOLD COLLISION_PERCENTILE COLLISION_MAX_PROBABILITY
COLLISION_MAX_PC_METHOD SEFI_COLLISION_PROBABILITY SEFI_COLLISION_PROBABILITY_METHOD SEFI_FRAGMENTATION_MODEL
PREVIOUS_MESSAGE_ID PREVIOUS_MESSAGE_EPOCH NEXT_MESSAGE_EPOCH
OPS_STATUS ODM_MSG_LINK ADM_MSG_LINK OBS_BEFORE_NEXT_MESSAGE COVARIANCE_SOURCE ALT_COV_TYPE ALT_COV_REF_FRAME
TIME_LASTOB_START TIME_LASTOB_END RECOMMENDED_OD_SPAN ACTUAL_OD_SPAN OBS_AVAILABLE OBS_USED TRACKS_AVAILABLE
TRACKS_USED RESIDUALS_ACCEPTED WEIGHTED_RMS OD_EPOCH
AREA_PC AREA_PC_MIN AREA_PC_MAX AREA_DRG AREA_SRP OEB_PARENT_FRAME OEB_PARENT_FRAME_EPOCH OEB_Q1 OEB_Q2 OEB_Q3
OEB_QC OEB_MAX OEB_INT OEB_MIN AREA_ALONG_OEB_MAX AREA_ALONG_OEB_INT AREA_ALONG_OEB_MIN RCS RCS_MIN RCS_MAX
VM_ABSOLUTE VM_APPARENT_MIN VM_APPARENT VM_APPARENT_MAX REFLECTANCE MASS HBR CD_AREA_OVER_MASS CR_AREA_OVER_MASS
THRUST_ACCELERATION SEDR MIN_DV MAX_DV LEAD_TIME_REQD_BEFORE_TCA APOAPSIS_ALTITUDE PERIAPSIS_ALTITUDE INCLINATION
COV_CONFIDENCE COV_CONFIDENCE_METHOD CSIG3EIGVEC3 DENSITY_FORECAST_UNCERTAINTY CSCALE_FACTOR_MIN CSCALE_FACTOR
CSCALE_FACTOR_MAX SCREENING_DATA_SOURCE DCP_SENSITIVITY_VECTOR_POSITION DCP_SENSITIVITY_VECTOR_VELOCITY
""".split()) | frozenset(
    [f"C{a}_{b}" for a in ("DRG", "SRP", "THR") for b in ("R", "T", "N", "RDOT", "TDOT", "NDOT", "DRG", "SRP", "THR")]
    + [f"C{a}_{b}" for a in ("DRG", "SRP", "THR") for b in ("X", "Y", "Z", "XDOT", "YDOT", "ZDOT")]
    + [f"C{a}_{b}" for i, a in enumerate(("X", "Y", "Z", "XDOT", "YDOT", "ZDOT"))
       for b in ("X", "Y", "Z", "XDOT", "YDOT", "ZDOT")[:i + 1]])


def _unknown(src, ln: Line, where: str, strict: bool, warnings: list) -> None:
    """Check a keyword not parsed into a field against :data:`_CDM_OTHER`."""
    if ln.key in _CDM_OTHER or ln.key.startswith("USER_DEFINED_"):
        return
    kvn.unknown_keyword(src, ln, f"unknown CDM keyword in {where} (not in CCSDS 508.0-B-1/-B-2)", strict, warnings,
                        "--lenient")


_HBR = re.compile(r"^HBR\s*=\s*([-+0-9.eE]+)\s*(?:\[\s*m\s*\])?\s*$", re.IGNORECASE)


def _cov_unit(i: int, j: int) -> str:
    return ("m**2", "m**2/s", "m**2/s**2")[(i >= 3) + (j >= 3)]


@dataclass(frozen=True, eq=False)
class CdmObject:
    """One object of a CDM, SI: ``r_m`` (3,) m and ``v_mps`` (3,) m/s in ``ref_frame``, ``cov_rtn``
    (6, 6) in that object's RTN frame (m^2, m^2/s, m^2/s^2). ``metadata``/``data`` hold the other
    metadata and data keywords verbatim (value text with its ``[unit]``)."""

    object_designator: str
    object_name: str
    r_m: np.ndarray
    v_mps: np.ndarray
    cov_rtn: np.ndarray
    international_designator: str = "UNKNOWN"
    catalog_name: str = "SATCAT"
    ephemeris_name: str = "NONE"
    covariance_method: str = "CALCULATED"
    maneuverable: str = "N/A"
    ref_frame: str = "EME2000"
    metadata: dict = field(default_factory=dict)
    data: dict = field(default_factory=dict)
    comments: tuple = ()


@dataclass(frozen=True, eq=False)
class Cdm:
    """A conjunction data message in SI. ``relative`` holds other relative-section keywords verbatim."""

    tca: np.datetime64
    miss_distance_m: float
    object1: CdmObject
    object2: CdmObject
    originator: str = "KEEPSIM"
    message_id: str = "KEEPSIM-CDM"
    creation_date: np.datetime64 | None = None
    version: str = "1.0"
    message_for: str | None = None
    relative_speed_mps: float | None = None
    relative_position_rtn_m: np.ndarray | None = None
    relative_velocity_rtn_mps: np.ndarray | None = None
    collision_probability: float | None = None
    collision_probability_method: str | None = None
    hbr_m: float | None = None
    relative: dict = field(default_factory=dict)
    comments: tuple = ()
    warnings: tuple = ()


_CDM_OBJ_FIELDS = {"OBJECT_DESIGNATOR": "object_designator", "OBJECT_NAME": "object_name",
                   "INTERNATIONAL_DESIGNATOR": "international_designator", "CATALOG_NAME": "catalog_name",
                   "EPHEMERIS_NAME": "ephemeris_name", "COVARIANCE_METHOD": "covariance_method",
                   "MANEUVERABLE": "maneuverable", "REF_FRAME": "ref_frame"}


def _note(src, ln: Line, got: dict, where: str) -> None:
    """Note the line of keyword ``ln`` in ``got``; a data line, a block keyword or a repeat (``where``) is an error."""
    if ln.key is None or ln.key in kvn.BLOCK:
        raise CcsdsFormatError(src, ln.no, "", f"expected 'KEYWORD = value', got {ln.value or ln.key!r}")
    if ln.key in got:
        raise CcsdsFormatError(src, ln.no, ln.key, f"repeated{where} (first at line {got[ln.key]})")
    got[ln.key] = ln.no


def _cdm_object(src, lines: list[Line], label: str, strict: bool = True, warnings: list | None = None) -> CdmObject:
    got, meta, data, comments = {}, {}, {}, []
    state, cov = np.full(6, np.nan), np.full((6, 6), np.nan)
    cov_idx = {k: (i, j) for k, i, j in CDM_COV_KEYS}
    state_idx = {k: (n, u) for n, (k, u) in enumerate(kvn.STATE)}
    for ln in lines[1:]:
        if ln.key == "COMMENT":
            comments.append(ln.value)
            continue
        _note(src, ln, got, f" in {label}")
        if ln.key in state_idx:
            n, unit = state_idx[ln.key]
            state[n] = kvn.num(src, ln, unit) * KM
        elif ln.key in cov_idx:
            i, j = cov_idx[ln.key]
            cov[i, j] = cov[j, i] = kvn.num(src, ln, _cov_unit(i, j))
        elif ln.key in _CDM_OBJ_FIELDS:
            meta[_CDM_OBJ_FIELDS[ln.key]] = ln.value
        elif ln.key in _CDM_META:
            meta.setdefault("metadata", {})[ln.key] = kvn.raw(ln)
        else:
            _unknown(src, ln, f"the {label} section", strict, warnings if warnings is not None else [])
            data[ln.key] = kvn.raw(ln)
    kvn.need(src, got, ("OBJECT_DESIGNATOR", "OBJECT_NAME", "REF_FRAME") + tuple(k for k, _ in kvn.STATE)
          + tuple(k for k, _, _ in CDM_COV_KEYS), f"the {label} section", lines[0].no)
    return CdmObject(r_m=state[:3], v_mps=state[3:], cov_rtn=cov, data=data, comments=tuple(comments), **meta)


def parse_cdm(text: str, source: str = "<cdm>", *, strict: bool = True) -> Cdm:
    """Parse a KVN or XML CDM (CCSDS 508.0-B-1/-B-2) into :class:`Cdm` (SI). ``source`` names the text in errors.

    A keyword the standard does not define is a :class:`CcsdsFormatError`; with ``strict=False`` it is kept
    verbatim and named in ``Cdm.warnings`` (one ``"file:line: KEYWORD: ..."`` line each).
    """
    warnings: list[str] = []
    lines = kvn.lex(text, source)
    starts = [k for k, ln in enumerate(lines) if ln.key == "OBJECT"]
    if len(starts) != 2 or [lines[k].value for k in starts] != ["OBJECT1", "OBJECT2"]:
        raise CcsdsFormatError(source, lines[starts[0]].no if starts else 0, "OBJECT",
                               "expected exactly two object sections, OBJECT = OBJECT1 then OBJECT = OBJECT2")
    head = lines[:starts[0]]
    if not head or head[0].key != "CCSDS_CDM_VERS":
        raise CcsdsFormatError(source, head[0].no if head else 0, "CCSDS_CDM_VERS",
                               "must be the first keyword of a CDM")
    got, kw, rel, comments = {}, {}, {}, []
    rel_pos, rel_vel = np.full(3, np.nan), np.full(3, np.nan)
    for ln in head:
        if ln.key == "COMMENT":
            m = _HBR.match(ln.value)
            if m:
                kw["hbr_m"] = float(m.group(1))
            else:
                comments.append(ln.value)
            continue
        _note(source, ln, got, "")
        k = ln.key
        if k == "CCSDS_CDM_VERS":
            kw["version"] = ln.value
        elif k in ("CREATION_DATE", "TCA"):
            kw[k.lower()] = kvn.epoch(source, ln)
        elif k in ("ORIGINATOR", "MESSAGE_ID", "MESSAGE_FOR", "COLLISION_PROBABILITY_METHOD"):
            kw[k.lower()] = ln.value
        elif k == "COLLISION_PROBABILITY":
            kw["collision_probability"] = kvn.num(source, ln)
        elif k in ("MISS_DISTANCE", "RELATIVE_SPEED"):
            kw[k.lower() + ("_m" if k == "MISS_DISTANCE" else "_mps")] = kvn.num(source, ln, _CDM_REL_UNITS[k])
        elif k in _CDM_REL_UNITS:
            arr = rel_pos if "POSITION" in k else rel_vel
            arr["RTN".index(k[-1])] = kvn.num(source, ln, _CDM_REL_UNITS[k])
        else:
            _unknown(source, ln, "the header and relative metadata", strict, warnings)
            rel[k] = kvn.raw(ln)
    kvn.need(source, got, ("CREATION_DATE", "ORIGINATOR", "MESSAGE_ID", "TCA", "MISS_DISTANCE"),
          "the header and relative metadata", head[0].no)
    if not np.isnan(rel_pos).all():
        kw["relative_position_rtn_m"] = rel_pos
    if not np.isnan(rel_vel).all():
        kw["relative_velocity_rtn_mps"] = rel_vel
    obj1 = _cdm_object(source, lines[starts[0]:starts[1]], "OBJECT1", strict, warnings)
    obj2 = _cdm_object(source, lines[starts[1]:], "OBJECT2", strict, warnings)
    return Cdm(object1=obj1, object2=obj2, relative=rel, comments=tuple(comments), warnings=tuple(warnings), **kw)


def read_cdm(path, *, strict: bool = True) -> Cdm:
    """Read a KVN or XML CDM file (see :func:`parse_cdm`)."""
    return parse_cdm(kvn.read(path), str(path), strict=strict)


def _cdm_object_lines(label: str, o: CdmObject) -> list[str]:
    out = []
    for key in _CDM_META:  # the order of the CCSDS 508.0-B-1 object metadata
        if key == "OBJECT":
            out.append(kvn.kv(key, label))
        elif key in _CDM_OBJ_FIELDS:
            out.append(kvn.kv(key, getattr(o, _CDM_OBJ_FIELDS[key])))
        elif key in o.metadata:
            out.append(kvn.kv(key, o.metadata[key]))
    out += [f"COMMENT {c}" for c in o.comments]
    late = ("CDRG_", "CSRP_", "CTHR_")
    out += [kvn.kv(k, v) for k, v in o.data.items() if not k.startswith(late)]
    sv = np.concatenate([o.r_m, o.v_mps]) / KM
    out += [kvn.kv(k, repr(float(x)), u) for (k, u), x in zip(kvn.STATE, sv, strict=True)]
    c = np.asarray(o.cov_rtn, dtype=float)
    out += [kvn.kv(k, kvn.float_text(c[i, j]), _cov_unit(i, j)) for k, i, j in CDM_COV_KEYS]
    out += [kvn.kv(k, v) for k, v in o.data.items() if k.startswith(late)]
    return out


def format_cdm(cdm: Cdm) -> str:
    """KVN text of a :class:`Cdm` (km and km/s for the states; everything else SI as the standard says)."""
    created = cdm.creation_date if cdm.creation_date is not None else np.datetime64("now", "ns")
    out = [kvn.kv("CCSDS_CDM_VERS", cdm.version), kvn.kv("CREATION_DATE", format_ccsds_time(created, 3)),
           kvn.kv("ORIGINATOR", cdm.originator)]
    if cdm.message_for is not None:
        out.append(kvn.kv("MESSAGE_FOR", cdm.message_for))
    out.append(kvn.kv("MESSAGE_ID", cdm.message_id))
    out += [f"COMMENT {c}" for c in cdm.comments]
    out += [kvn.kv("TCA", format_ccsds_time(cdm.tca, 6)), kvn.kv("MISS_DISTANCE", f"{cdm.miss_distance_m:.6f}", "m")]
    if cdm.relative_speed_mps is not None:
        out.append(kvn.kv("RELATIVE_SPEED", f"{cdm.relative_speed_mps:.6f}", "m/s"))
    for name, vec, unit in (("POSITION", cdm.relative_position_rtn_m, "m"),
                            ("VELOCITY", cdm.relative_velocity_rtn_mps, "m/s")):
        if vec is not None:
            out += [kvn.kv(f"RELATIVE_{name}_{a}", f"{x:.6f}", unit) for a, x in zip("RTN", vec, strict=True)]
    out += [kvn.kv(k, v) for k, v in cdm.relative.items()]
    if cdm.collision_probability is not None:
        out.append(kvn.kv("COLLISION_PROBABILITY", f"{cdm.collision_probability:.10e}"))
    if cdm.collision_probability_method is not None:
        out.append(kvn.kv("COLLISION_PROBABILITY_METHOD", cdm.collision_probability_method))
    if cdm.hbr_m is not None:
        out.append(f"COMMENT HBR = {cdm.hbr_m!r} [m]")
    out += _cdm_object_lines("OBJECT1", cdm.object1) + _cdm_object_lines("OBJECT2", cdm.object2)
    return "\n".join(out) + "\n"


def write_cdm(path, cdm: Cdm) -> None:
    """Write :func:`format_cdm` text to ``path``."""
    kvn.write(path, format_cdm(cdm))
