"""Shared CCSDS KVN machinery: the format error, CCSDS ASCII time codes, the KVN lexer and value helpers.

Every CCSDS message module (:mod:`sim.io.ccsds.cdm`, :mod:`sim.io.ccsds.oem`, :mod:`sim.io.ccsds.opm`) lexes
its text with :func:`lex`, reads numbers through :func:`num` (which checks the ``[unit]`` against the unit the
standard prescribes), epochs through :func:`epoch` (``datetime64[ns]`` UTC) and writes ``KEYWORD = value [unit]``
lines with :func:`kv`; they use these through the module (``kvn.num``), names shared inside the package. The
public API (``__all__``) is re-exported by :mod:`sim.io.ccsds`.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from sim.core.errors import KeepsimError
from sim.io.ccsds.lines import CcsdsFormatError, Line
from sim.io.ccsds.xml import xml_lines
from sim.io.text import ReadMessages, read_text

__all__ = ["KM", "CcsdsFormatError", "format_ccsds_time", "parse_ccsds_time"]

KM = 1000.0
#: Header keywords of every orbit data message (OEM, OMM, OPM; CCSDS 502.0-B-2 and -B-3) after its
#: ``CCSDS_<TYPE>_VERS``.
ODM_HEADER = frozenset(("CLASSIFICATION", "CREATION_DATE", "ORIGINATOR", "MESSAGE_ID"))
_AXES = ("X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT")
#: Covariance keywords of an OMM or OPM: the frame and the lower triangle ``CX_X``, ``CY_X``, ... ``CZ_DOT_Z_DOT``.
ODM_COVARIANCE = frozenset(("COV_REF_FRAME",)) | frozenset(f"C{row}_{col}" for i, row in enumerate(_AXES)
                                                           for col in _AXES[:i + 1])
#: State vector keywords and their units in the text (CDM object data, OPM state vector).
STATE = (("X", "km"), ("Y", "km"), ("Z", "km"), ("X_DOT", "km/s"), ("Y_DOT", "km/s"), ("Z_DOT", "km/s"))


# --------------------------------------------------------------------------- time

_CAL = re.compile(r"^(\d{4})-(\d{2})-(\d{2})T(\d{2}):(\d{2}):(\d{2})(\.\d*)?Z?$")
_DOY = re.compile(r"^(\d{4})-(\d{3})T(\d{2}):(\d{2}):(\d{2})(\.\d*)?Z?$")


def parse_ccsds_time(text: str) -> np.datetime64:
    """CCSDS ASCII time -> ``datetime64[ns]``; raises ValueError.

    Forms ``YYYY-MM-DDThh:mm:ss[.d...][Z]`` and day-of-year ``YYYY-DDDThh:mm:ss[.d...][Z]`` (CCSDS 301.0-B-4,
    ASCII time codes A and B); fractions beyond 1 ns are rounded; leap seconds (ss = 60) are refused.
    """
    s = text.strip()
    m = _CAL.match(s)
    if m:
        y, mo, d, hh, mm, ss, frac = m.groups()
        try:
            day = np.datetime64(f"{y}-{mo}-{d}", "D")
        except ValueError:
            raise ValueError(f"invalid calendar date in {text!r}") from None
    else:
        m = _DOY.match(s)
        if not m:
            raise ValueError(f"expected YYYY-MM-DDThh:mm:ss[.fff] or YYYY-DDDThh:mm:ss[.fff], got {text!r}")
        y, doy, hh, mm, ss, frac = m.groups()
        day = np.datetime64(f"{y}-01-01", "D") + np.timedelta64(int(doy) - 1, "D")
        if not 1 <= int(doy) <= 366 or str(day)[:4] != y:
            raise ValueError(f"day of year out of range in {text!r}")
    if int(hh) > 23 or int(mm) > 59 or int(ss) > 59:
        raise ValueError(f"time of day out of range (leap seconds are not supported) in {text!r}")
    ns = round(float("0" + frac) * 1e9) if frac else 0
    return (day.astype("datetime64[ns]") + np.timedelta64((int(hh) * 60 + int(mm)) * 60 + int(ss), "s")
            + np.timedelta64(ns, "ns"))


def format_ccsds_time(t, decimals: int = 6) -> str:
    """``datetime64`` -> ``YYYY-MM-DDThh:mm:ss.ffffff`` with ``decimals`` (0..9) fractional digits, rounded."""
    if not 0 <= int(decimals) <= 9:
        raise ValueError(f"decimals: must be in 0..9, got {decimals}")
    step = 10 ** (9 - int(decimals))
    ns = int(np.datetime64(t, "ns").astype(np.int64))
    sec, frac = divmod((ns + step // 2) // step * step, 10**9)
    whole = str(np.datetime64(sec, "s"))
    return whole if decimals == 0 else f"{whole}.{frac // step:0{decimals}d}"


# --------------------------------------------------------------------------- KVN lexer

_KV = re.compile(r"^([A-Z0-9_]+)\s*=\s*(.*?)\s*(?:\[([^\]]*)\])?\s*$")
BLOCK = {"META_START", "META_STOP", "COVARIANCE_START", "COVARIANCE_STOP"}


def lex(text: str, src: str, *, several: bool = False) -> list[Line]:
    """The lines of a KVN message, or of an XML one (first character ``<``) through :mod:`sim.io.ccsds.xml`
    (``several``: every message of an ``<ndm>`` document)."""
    if text.lstrip("\ufeff \t\r\n").startswith("<"):
        return xml_lines(text, src, several=several)
    out = []
    for no, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if not s:
            continue
        if s.startswith("COMMENT"):
            body = s[7:]
            if body and not body[0].isspace() and not body.lstrip().startswith("="):
                raise CcsdsFormatError(src, no, "COMMENT", f"expected 'COMMENT text', got {s!r}")
            body = body.strip()
            out.append(Line(no, "COMMENT", body[1:].strip() if body.startswith("=") else body, None))
        elif s in BLOCK:
            out.append(Line(no, s, "", None))
        elif "=" in s:
            m = _KV.match(s)
            if not m:
                raise CcsdsFormatError(src, no, s.split("=")[0].strip(), f"expected 'KEYWORD = value [unit]', "
                                       f"got {s!r}")
            out.append(Line(no, m.group(1), m.group(2), m.group(3)))
        else:
            out.append(Line(no, None, s, None))
    return out


def num(src, ln: Line, unit: str | None = None) -> float:
    """Float value of a line; its ``[unit]`` (if any) must be ``unit`` (case-insensitive)."""
    try:
        x = float(ln.value)
    except ValueError:
        raise CcsdsFormatError(src, ln.no, ln.key, f"expected a number, got {ln.value!r}") from None
    if not np.isfinite(x):
        raise CcsdsFormatError(src, ln.no, ln.key, f"expected a finite number, got {ln.value!r}")
    if ln.unit is not None and unit is not None and ln.unit.strip().lower() != unit.lower():
        raise CcsdsFormatError(src, ln.no, ln.key, f"unit must be [{unit}], got [{ln.unit}]")
    return x


def epoch(src, ln: Line) -> np.datetime64:
    try:
        return parse_ccsds_time(ln.value)
    except ValueError as exc:
        raise CcsdsFormatError(src, ln.no, ln.key, str(exc)) from None


def raw(ln: Line) -> str:
    return ln.value if ln.unit is None else f"{ln.value} [{ln.unit}]"


def kv(key: str, value, unit: str | None = None) -> str:
    """One ``KEYWORD = value [unit]`` line; a value can never start another line (see :func:`kvn_value`)."""
    return f"{key:<36} = {kvn_value(value)}" + (f" [{unit}]" if unit else "")


def kvn_value(value) -> str:
    """``value`` as text for one KVN line: line breaks and other control characters are written as
    ``\\xNN`` / ``\\uNNNN`` escapes (a satellite id must not write header lines of its own)."""
    text = str(value)
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() else (f"\\x{ord(ch):02x}" if ord(ch) < 256 else f"\\u{ord(ch):04x}")
                   for ch in text)


def float_text(x: float) -> str:
    return f"{x:.16e}"


def need(src, found: dict, keys, where: str, line: int):
    for k in keys:
        if k not in found:
            raise CcsdsFormatError(src, line, k, f"missing mandatory keyword in {where}")


def unknown_keyword(src, ln: Line, message: str, strict: bool, warnings: list, lenient: str | None = None) -> None:
    """The one rule of every CCSDS reader for a keyword its standard does not define (``message`` says which
    message, section and standard): a :class:`CcsdsFormatError`, or with ``strict=False`` a
    ``"file:line: KEYWORD: ..."`` line appended to ``warnings`` (not interpreted; a CDM keeps it verbatim). ``lenient``
    names the command-line option that gives ``strict=False``, for the error to mention (None: there is none)."""
    if strict:
        raise CcsdsFormatError(src, ln.no, ln.key, message + (f"; {lenient} reads it with a warning" if lenient
                                                               else ""))
    warnings.append(str(CcsdsFormatError(src, ln.no, ln.key, message + "; not interpreted")))


def check_utc(src, ln: Line):
    if ln.value.strip().upper() != "UTC":
        raise CcsdsFormatError(src, ln.no, ln.key, f"only UTC is supported, got {ln.value!r}")


_READ_MESSAGES = ReadMessages(read="{reason}", encoding="not UTF-8 text (at line {line} column {column})")


def read(path) -> str:
    """The text of a message file (``<file>: cannot read (...)`` or ``<file>: not UTF-8 text (...)``)."""
    return read_text(path, str(path), _READ_MESSAGES, lambda message: CcsdsFormatError(str(path), 0, "", message))


def write(path, text: str) -> None:
    try:
        Path(path).write_text(text)
    except OSError as exc:
        raise KeepsimError(f"{path}: cannot write ({exc.strerror})") from None
