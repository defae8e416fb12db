"""TLE and CCSDS OMM import through ``sgp4``; TEME states in SI for one object or a whole catalogue.

Formats read
------------
- Two-line element sets, with or without a name line before each pair (3LE; a leading ``"0 "`` on the
  name line, as in Space-Track's 3LE, is dropped). Blank lines and lines starting with ``#`` are skipped.
  Every field is checked (column layout of the NORAD format, Vallado, Crawford, Hujsak & Kelso,
  "Revisiting Spacetrack Report #3", AIAA 2006-6753, appendix) and so is the modulo-10 checksum; a
  malformed line raises :class:`TLEFormatError` naming the file, line number and field.
- CCSDS OMM (CCSDS 502.0-B-2) with SGP4 mean elements, in KVN (one or several messages per file) or
  XML (``ndm``/``omm`` documents, through :func:`sgp4.omm.parse_xml`). Satellites are initialised with
  ``Satrec.sgp4init`` (WGS-72 constants, "improved" operation mode, as ``Satrec.twoline2rv`` does).

Frames: TEME and keepsim's inertial frame
-----------------------------------------
SGP4 outputs True-Equator Mean-Equinox (TEME) coordinates. keepsim's inertial frame has the Earth's
rotation axis (and J2) along +Z and an Earth-fixed frame obtained by rotating about +Z by GMST
(:func:`sim.core.time.gmst_rad`). TEME is exactly such a frame: TEME -> pseudo-Earth-fixed is a rotation by
GMST (IAU-82) about the true pole. keepsim therefore uses TEME states *as its inertial frame* without
rotation. What that implies: (i) TEME is a frame of date; over a scenario of days to weeks its axes
move by precession-nutation (~50 arcsec/yr, < 0.2 arcsec per day), far below the fidelity of TLEs
(~1 km); (ii) it is rotated from GCRF/J2000 by the precession since 2000 (~0.35 deg in 2026), so
ephemerides in GCRF must be rotated before they are mixed with TLE-derived states;
(iii) the x-axis differs from the true equinox of date by the equation of the equinoxes (< 1.2 s of
time, <= 0.6 km at LEO radius). :func:`sim.kernels.rotations.teme_to_tod_matrix` gives that last rotation
(TEME -> true of date) for users who need true-of-date coordinates.

Units: positions m, velocities m/s (sgp4 gives km and km/s).
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sgp4 import omm as _omm
from sgp4.api import WGS72, Satrec, SatrecArray

from sim.core.errors import KeepsimError
from sim.core.time import as_epoch
from sim.io.ccsds import check_omm, parse_ccsds_time

__all__ = [
    "Catalogue",
    "CatalogueStates",
    "SGP4_ERRORS",
    "TLEFormatError",
    "catalogue_subset",
    "parse_omm_kvn",
    "parse_omm_xml",
    "parse_tle",
    "propagate_catalogue",
    "read_catalogue",
    "tle_checksum",
]

KM = 1000.0
#: What each SGP4 error code means (Vallado, Crawford, Hujsak & Kelso 2006; ``sgp4.api`` error codes).
SGP4_ERRORS = {1: "mean eccentricity out of range", 2: "mean motion < 0", 3: "perturbed eccentricity out of range",
               4: "semi-latus rectum < 0", 5: "epoch elements are sub-orbital", 6: "decayed"}
_J2000_NS = np.datetime64("2000-01-01T12:00:00", "ns")
_DAY_NS = 86_400_000_000_000


class TLEFormatError(KeepsimError, ValueError):
    """A malformed TLE/OMM line: ``"<source>:<line>: <field>: <message>"``.

    Attributes ``source``, ``line`` (1-based, 0 when unknown) and ``field`` repeat the parts.
    """

    def __init__(self, source: str, line: int, field: str, message: str) -> None:
        self.source, self.line, self.field = str(source), int(line), str(field)
        super().__init__(f"{self.source}:{self.line}: {self.field}: {message}")


@dataclass(frozen=True)
class Catalogue:
    """Objects read from a TLE or OMM source.

    Attributes
    ----------
    names : object names ("" when the file has none).
    norad_ids : catalogue numbers as text (Alpha-5 allowed), as in the source.
    intl_designators : international designators (COSPAR, TLE short form ``"58002B"``), may be "".
    satrecs : ``sgp4.api.Satrec`` objects, one per object.
    epochs_utc : (n,) ``datetime64[ns]`` element-set epochs (UTC).
    source : file name or ``"<string>"``.
    """

    names: tuple[str, ...]
    norad_ids: tuple[str, ...]
    intl_designators: tuple[str, ...]
    satrecs: tuple[Satrec, ...]
    epochs_utc: np.ndarray
    source: str = "<string>"

    def __len__(self) -> int:
        return len(self.satrecs)

    def states_teme(self, epoch, t_s) -> CatalogueStates:
        """Shorthand for :func:`propagate_catalogue` ``(self, epoch, t_s)``."""
        return propagate_catalogue(self, epoch, t_s)


@dataclass(frozen=True)
class CatalogueStates:
    """TEME states of a catalogue on a time grid.

    Attributes
    ----------
    state_teme_m_mps : (n_obj, n_times, 6) position (m) and velocity (m/s) in TEME; rows where
        ``error_code != 0`` are NaN.
    error_code : (n_obj, n_times) uint8 SGP4 error code (0 ok; 1 mean eccentricity out of range,
        2 mean motion < 0, 3 perturbed eccentricity out of range, 4 semi-latus rectum < 0,
        6 decayed: satellite below the Earth's surface), Vallado et al. 2006.
    t_s : (n_times,) seconds after ``epoch``. epoch : ``datetime64[ns]``.
    """

    state_teme_m_mps: np.ndarray
    error_code: np.ndarray
    t_s: np.ndarray
    epoch: np.datetime64


# ----------------------------------------------------------------------------------------- TLE text

def tle_checksum(line: str) -> int:
    """Modulo-10 checksum of columns 1-68: digits count their value, ``-`` counts 1."""
    return sum(int(ch) if ch.isdigit() else (1 if ch == "-" else 0) for ch in line[:68]) % 10


_FLOAT = re.compile(r"^\s*[+-]?(\d+\.?\d*|\.\d+)\s*$")
_IMPLIED_EXP = re.compile(r"^\s*[+-]?\d{0,5}\s*[+-]\d$")  # e.g. " 28098-4", "-11606-4", " 00000+0"
_SATNUM = re.compile(r"^(\d{5}|[A-HJ-NP-Z]\d{4}| {0,4}\d{1,5})$")

#: The checked fields of TLE line 1 and line 2: (field name, 1-based first column, last column, kind).
_FIELDS = {
    1: (("satellite number", 3, 7, "satnum"), ("epoch year", 19, 20, "int"), ("epoch day", 21, 32, "float"),
        ("first derivative of mean motion", 34, 43, "float"), ("second derivative of mean motion", 45, 52, "exp"),
        ("BSTAR drag term", 54, 61, "exp")),
    2: (("satellite number", 3, 7, "satnum"), ("inclination", 9, 16, "float"),
        ("right ascension of the ascending node", 18, 25, "float"), ("eccentricity", 27, 33, "digits"),
        ("argument of perigee", 35, 42, "float"), ("mean anomaly", 44, 51, "float"),
        ("mean motion", 53, 63, "float")),
}
#: Whether a field's text is well formed, by kind.
_KIND_OK = {
    "satnum": lambda s: bool(_SATNUM.match(s)),
    "int": lambda s: s.strip().isdigit(),
    "float": lambda s: bool(_FLOAT.match(s)),
    "exp": lambda s: bool(_IMPLIED_EXP.match(s)),
    "digits": lambda s: s.strip().isdigit(),
}


def _check_tle_line(line: str, which: int, source: str, lineno: int, check_checksum: bool) -> None:
    text = line.rstrip()
    tag = f"TLE line {which}"
    if not text.startswith(f"{which} "):
        raise TLEFormatError(source, lineno, f"{tag} line number (column 1)",
                             f"expected '{which} ', got {text[:2]!r}")
    if len(text) < 68:
        raise TLEFormatError(source, lineno, f"{tag} length",
                             f"expected 69 columns (68 without checksum), got {len(text)}")
    if len(text) > 69:
        raise TLEFormatError(source, lineno, f"{tag} length", f"expected 69 columns, got {len(text)}")
    for name, c0, c1, kind in _FIELDS[which]:
        raw = text[c0 - 1:c1]
        if not _KIND_OK[kind](raw):
            raise TLEFormatError(source, lineno, f"{tag} {name} (columns {c0}-{c1})", f"cannot parse {raw!r}")
    if check_checksum:
        if len(text) < 69 or not text[68].isdigit():
            raise TLEFormatError(source, lineno, f"{tag} checksum (column 69)", "missing checksum digit")
        expected = tle_checksum(text)
        if int(text[68]) != expected:
            raise TLEFormatError(source, lineno, f"{tag} checksum (column 69)",
                                 f"expected {expected}, got {text[68]}")


def _satrec_epoch_ns(sat: Satrec) -> np.datetime64:
    """Element epoch as datetime64[ns] (UTC) from ``jdsatepoch + jdsatepochF``, to the nanosecond."""
    days = sat.jdsatepoch - 2451545.0
    ns = int(round(days * _DAY_NS)) + int(round(sat.jdsatepochF * _DAY_NS))
    return _J2000_NS + np.timedelta64(ns, "ns")


def parse_tle(text: str, source: str = "<string>", check_checksum: bool = True) -> Catalogue:
    """Parse 2-line or 3-line element sets from text.

    Parameters
    ----------
    text : file contents. source : name used in error messages.
    check_checksum : verify column 69 of each line (default True).

    Raises
    ------
    TLEFormatError naming ``source``, the 1-based line number and the field.

    Examples
    --------
    >>> import pkgutil
    >>> lines = pkgutil.get_data("sgp4", "SGP4-VER.TLE").decode().splitlines()
    >>> cat = parse_tle("VANGUARD 1\\n" + lines[2][:69] + "\\n" + lines[3][:69])
    >>> cat.names, cat.norad_ids
    (('VANGUARD 1',), ('00005',))
    """
    rows = [(k + 1, ln.rstrip("\r\n")) for k, ln in enumerate(text.splitlines())]
    rows = [(k, ln) for k, ln in rows if ln.strip() and not ln.lstrip().startswith("#")]
    names, ids, intl, sats, epochs = [], [], [], [], []
    j = 0
    while j < len(rows):
        name = ""
        k, ln = rows[j]
        if not ln.startswith("1 "):
            if ln.startswith("2 "):
                raise TLEFormatError(source, k, "TLE line 2", "found line 2 without a preceding line 1")
            name = ln.strip()
            if name.startswith("0 "):
                name = name[2:].strip()
            j += 1
            if j >= len(rows) or not rows[j][1].startswith("1 "):
                raise TLEFormatError(source, rows[j][0] if j < len(rows) else k, "TLE line 1",
                                     f"expected line 1 after the name line {name!r}")
        k1, l1 = rows[j]
        if j + 1 >= len(rows):
            raise TLEFormatError(source, k1, "TLE line 2", "line 1 is not followed by line 2")
        k2, l2 = rows[j + 1]
        _check_tle_line(l1, 1, source, k1, check_checksum)
        _check_tle_line(l2, 2, source, k2, check_checksum)
        if l1[2:7] != l2[2:7]:
            raise TLEFormatError(source, k2, "TLE line 2 satellite number (columns 3-7)",
                                 f"{l2[2:7]!r} does not match line 1's {l1[2:7]!r}")
        try:
            sat = Satrec.twoline2rv(l1.rstrip(), l2.rstrip(), WGS72)
        except ValueError as exc:
            raise TLEFormatError(source, k1, "TLE", str(exc).splitlines()[0]) from None
        names.append(name)
        ids.append(l1[2:7].strip())
        intl.append(l1[9:17].strip())
        sats.append(sat)
        epochs.append(_satrec_epoch_ns(sat))
        j += 2
    return Catalogue(tuple(names), tuple(ids), tuple(intl), tuple(sats),
                     np.array(epochs, dtype="datetime64[ns]"), source)


# ---------------------------------------------------------------------------------------------- OMM

_OMM_REQUIRED = ("EPOCH", "MEAN_MOTION", "ECCENTRICITY", "INCLINATION", "RA_OF_ASC_NODE",
                 "ARG_OF_PERICENTER", "MEAN_ANOMALY", "NORAD_CAT_ID", "BSTAR")
_OMM_FLOATS = _OMM_REQUIRED[1:7] + ("BSTAR", "MEAN_MOTION_DOT", "MEAN_MOTION_DDOT")
_EPOCH0 = np.datetime64("1949-12-31T00:00:00", "ns")  # day 0 of sgp4init's epoch count


def _omm_satrec(fields: dict[str, str], source: str, line: int) -> tuple[Satrec, str, str, str]:
    """Satrec from OMM fields (units per CCSDS 502.0-B-2 / sgp4.omm: rev/day, deg, 1/earth radii)."""
    for key in _OMM_REQUIRED:
        if key not in fields or fields[key] is None or not str(fields[key]).strip():
            raise TLEFormatError(source, line, key, "required OMM field is missing")
    theory = str(fields.get("MEAN_ELEMENT_THEORY", "SGP4")).strip().upper()
    if theory not in ("SGP4", "SGP/SGP4"):
        raise TLEFormatError(source, line, "MEAN_ELEMENT_THEORY", f"expected SGP4, got {theory!r}")
    frame = str(fields.get("REF_FRAME", "TEME")).strip().upper()
    if frame != "TEME":
        raise TLEFormatError(source, line, "REF_FRAME", f"SGP4 elements must be in TEME, got {frame!r}")
    vals = {}
    for key in _OMM_FLOATS:
        raw = str(fields.get(key, "0")).strip()
        try:
            vals[key] = float(raw)
        except ValueError:
            raise TLEFormatError(source, line, key, f"cannot parse {raw!r} as a number") from None
    raw_epoch = str(fields["EPOCH"]).strip()
    try:  # the one CCSDS time parser of every message: calendar and day-of-year forms (CCSDS 301.0-B-4)
        ep_ns = parse_ccsds_time(raw_epoch)
    except ValueError as exc:
        raise TLEFormatError(source, line, "EPOCH", f"expected a CCSDS UTC time like 2023-04-25T10:45:30.642912 "
                                                    f"or 2007-064T10:34:41.4264 ({exc})") from None
    try:
        satnum = int(str(fields["NORAD_CAT_ID"]).strip())
    except ValueError:
        raise TLEFormatError(source, line, "NORAD_CAT_ID", f"expected an integer, got {fields['NORAD_CAT_ID']!r}") \
            from None
    if not 0.0 <= vals["ECCENTRICITY"] < 1.0:
        raise TLEFormatError(source, line, "ECCENTRICITY", f"must be in [0, 1), got {vals['ECCENTRICITY']}")
    if not vals["MEAN_MOTION"] > 0:
        raise TLEFormatError(source, line, "MEAN_MOTION", f"must be > 0 rev/day, got {vals['MEAN_MOTION']}")
    deg = np.pi / 180.0
    sat = Satrec()
    sat.sgp4init(WGS72, "i", satnum, float((ep_ns - _EPOCH0) / np.timedelta64(1, "ns")) / _DAY_NS, vals["BSTAR"],
                 vals["MEAN_MOTION_DOT"] / _omm._ndot_units, vals["MEAN_MOTION_DDOT"] / _omm._nddot_units,
                 vals["ECCENTRICITY"], vals["ARG_OF_PERICENTER"] * deg, vals["INCLINATION"] * deg,
                 vals["MEAN_ANOMALY"] * deg, vals["MEAN_MOTION"] * np.pi / 720.0, vals["RA_OF_ASC_NODE"] * deg)
    name = str(fields.get("OBJECT_NAME") or "").strip()
    obj_id = str(fields.get("OBJECT_ID") or "").strip()
    return sat, name, str(satnum), obj_id


def catalogue_subset(cat: Catalogue, rows) -> Catalogue:
    """The objects ``rows`` (indices, in that order) of ``cat``."""
    rows = [int(i) for i in rows]
    return Catalogue(tuple(cat.names[i] for i in rows), tuple(cat.norad_ids[i] for i in rows),
                     tuple(cat.intl_designators[i] for i in rows), tuple(cat.satrecs[i] for i in rows),
                     cat.epochs_utc[rows], cat.source)


def _catalogue(rows, source: str) -> Catalogue:
    sats = [r[0] for r in rows]
    return Catalogue(tuple(r[1] for r in rows), tuple(r[2] for r in rows), tuple(r[3] for r in rows),
                     tuple(sats), np.array([_satrec_epoch_ns(s) for s in sats], dtype="datetime64[ns]"),
                     source)


def parse_omm_kvn(text: str, source: str = "<string>") -> Catalogue:
    """Parse one or several KVN OMMs (each starting with ``CCSDS_OMM_VERS``); units in ``[...]`` and
    ``COMMENT`` lines are ignored. Raises :class:`TLEFormatError` with the line of the bad keyword."""
    check_omm(text, source)  # an unknown keyword names its file and line (CcsdsFormatError), as in a CDM
    messages: list[tuple[int, dict[str, str], dict[str, int]]] = []
    for k, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("COMMENT"):
            continue
        if "=" not in line:
            raise TLEFormatError(source, k, "KVN", f"expected 'KEYWORD = value', got {line!r}")
        key, value = (s.strip() for s in line.split("=", 1))
        value = re.sub(r"\s*\[[^\]]*\]\s*$", "", value)
        if key == "CCSDS_OMM_VERS":
            messages.append((k, {}, {}))
            continue
        if not messages:
            raise TLEFormatError(source, k, key, "keyword before the first CCSDS_OMM_VERS line")
        messages[-1][1][key] = value
        messages[-1][2][key] = k
    rows = []
    for start, fields, where in messages:
        try:
            rows.append(_omm_satrec(fields, source, start))
        except TLEFormatError as exc:
            raise TLEFormatError(source, where.get(exc.field, start), exc.field,
                                 str(exc).split(": ", 2)[-1]) from None
    return _catalogue(rows, source)


def parse_omm_xml(text: str, source: str = "<string>") -> Catalogue:
    """Parse an XML NDM/OMM document (one object per ``segment``) via :func:`sgp4.omm.parse_xml`."""
    try:
        segments = list(_omm.parse_xml(io.StringIO(text)))
    except Exception as exc:  # ElementTree.ParseError or a missing element
        raise TLEFormatError(source, 0, "XML", f"not a readable OMM document ({exc})") from None
    check_omm(text, source)  # an unknown keyword names its file and line (CcsdsFormatError), as in a CDM
    return _catalogue([_omm_satrec(f, source, 0) for f in segments], source)


def read_catalogue(path: str | Path, check_checksum: bool = True) -> Catalogue:
    """Read a TLE/3LE, KVN OMM or XML OMM file, chosen by content (``<`` first: XML;
    ``CCSDS_OMM_VERS``: KVN; otherwise TLE)."""
    p = Path(path)
    text = p.read_text(encoding="ascii", errors="replace")
    head = text.lstrip()
    if head.startswith("<"):
        return parse_omm_xml(text, p.name)
    if head.startswith("CCSDS_OMM_VERS") or re.match(r"^(COMMENT.*\n\s*)*CCSDS_OMM_VERS", head):
        return parse_omm_kvn(text, p.name)
    return parse_tle(text, p.name, check_checksum)


# -------------------------------------------------------------------------------------- propagation

def _jd_fr(epoch, t_s) -> tuple[np.ndarray, np.ndarray]:
    """Split ``epoch + t_s`` into the whole Julian day at the preceding midnight and a day fraction."""
    ep = as_epoch(epoch)
    day = ep.astype("datetime64[D]")
    jd0 = 2440587.5 + float((day - np.datetime64("1970-01-01", "D")) / np.timedelta64(1, "D"))
    fr0 = float((ep - day.astype("datetime64[ns]")) / np.timedelta64(1, "ns")) / _DAY_NS
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    return np.full(t.shape, jd0), fr0 + t / 86400.0


def propagate_catalogue(catalogue: Catalogue, epoch, t_s, chunk: int = 2000) -> CatalogueStates:
    """TEME states of every object at ``epoch + t_s`` (vectorised with ``sgp4.api.SatrecArray``).

    Parameters
    ----------
    catalogue : :class:`Catalogue`.
    epoch : ``datetime64`` or ISO-8601 UTC string. t_s : (n_times,) seconds after ``epoch``.
    chunk : objects per SatrecArray call (bounds memory for large catalogues).

    Returns
    -------
    :class:`CatalogueStates` with ``(n_obj, n_times, 6)`` states in m and m/s. SGP4 failures
    (decay, eccentricity out of range, ...) are reported in ``error_code`` and give NaN rows; they
    never raise.
    """
    jd, fr = _jd_fr(epoch, t_s)
    n, m = len(catalogue), jd.size
    out = np.full((n, m, 6), np.nan)
    err = np.zeros((n, m), dtype=np.uint8)
    for s in range(0, n, chunk):
        arr = SatrecArray(list(catalogue.satrecs[s:s + chunk]))
        e, r, v = arr.sgp4(jd, fr)
        out[s:s + chunk, :, :3] = r * KM
        out[s:s + chunk, :, 3:] = v * KM
        err[s:s + chunk] = e
    bad = err != 0
    out[bad] = np.nan
    return CatalogueStates(out, err, np.atleast_1d(np.asarray(t_s, dtype=float)), as_epoch(epoch))
