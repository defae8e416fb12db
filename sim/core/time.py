"""Time base: UTC epochs, the int64-nanosecond scheduler clock, Earth rotation angle.

The engine and every table use int64 nanoseconds since the scenario epoch (``t_ns``); kernels use
float seconds. Epochs are UTC ISO-8601 strings ending in ``Z`` (``"2026-01-01T00:00:00Z"``).
"""

from __future__ import annotations

import datetime as _dt

import numpy as np

NS_PER_S = 1_000_000_000


def parse_epoch_utc(text: str, *, zone_required: bool = True) -> np.datetime64:
    """Parse an ISO-8601 UTC epoch (``YYYY-MM-DDTHH:MM:SS[.fff]Z``) to ``datetime64[ns]``.

    The time zone must be written (a trailing ``Z`` or ``+00:00``): an epoch read from a file without it could be
    local time, 1 to 14 hours away, so every reader of user input refuses it. ``zone_required=False`` is for
    epochs handed over in code (:func:`as_epoch`), which ``numpy.datetime64`` reads as UTC anyway. Raises
    ``ValueError`` naming the accepted form when the text is not such an epoch.
    """
    example = "2026-01-01T00:00:00Z"
    if not isinstance(text, str):
        raise ValueError(f"epoch_utc: expected an ISO-8601 UTC string like {example}, got {text!r}")
    s = text.strip()
    if s.endswith("Z"):
        s = s[:-1]
    elif s.endswith("+00:00"):
        s = s[:-6]
    elif zone_required and s:
        try:
            naive = _dt.datetime.fromisoformat(s).tzinfo is None
        except ValueError:
            naive = False
        if naive:
            raise ValueError(f"epoch_utc: write the time zone: UTC with a trailing Z, like {example}, got {text!r}")
    try:
        parsed = _dt.datetime.fromisoformat(s)
    except ValueError:
        raise ValueError(f"epoch_utc: expected an ISO-8601 UTC string like {example}, got {text!r}") from None
    if parsed.tzinfo is not None:
        raise ValueError(f"epoch_utc: give the epoch in UTC with a trailing Z, got {text!r}")
    if not 1678 <= parsed.year <= 2261:  # the range of datetime64[ns]; outside it numpy wraps silently
        raise ValueError(f"epoch_utc: must be within 1678-2261 (the nanosecond clock), got {text!r}")
    return np.datetime64(parsed.isoformat(), "ns")


def as_epoch(epoch) -> np.datetime64:
    """A UTC epoch as ``datetime64[ns]``, given as a ``datetime64`` or an ISO-8601 string (:func:`parse_epoch_utc`):
    the one spelling the kernels accept for an epoch argument."""
    return parse_epoch_utc(epoch, zone_required=False) if isinstance(epoch, str) else np.datetime64(epoch, "ns")


def seconds_to_ns(t_s) -> np.ndarray:
    """Float seconds -> int64 nanoseconds (rounded to the nearest ns)."""
    return np.round(np.asarray(t_s, dtype=float) * NS_PER_S).astype(np.int64)


def julian_date_utc(epoch: np.datetime64) -> float:
    """Julian date (UTC) of a ``datetime64`` epoch."""
    j2000 = np.datetime64("2000-01-01T12:00:00", "ns")
    return 2451545.0 + float((np.datetime64(epoch, "ns") - j2000) / np.timedelta64(1, "ns")) / 86400e9


def gmst_rad(epoch: np.datetime64, t_s=0.0) -> np.ndarray:
    """Greenwich mean sidereal angle (IAU-82, UT1 taken as UTC), radians in [0, 2 pi).

    Vallado, *Fundamentals of Astrodynamics*, 4th ed., eq. 3-47. Good to ~1 s of UT1-UTC (0.5 km of
    ground track), which is the fidelity the drag model needs for local solar time.
    """
    jd = julian_date_utc(epoch) + np.asarray(t_s, dtype=float) / 86400.0
    t_ut1 = (jd - 2451545.0) / 36525.0
    sec = (67310.54841 + (876600.0 * 3600.0 + 8640184.812866) * t_ut1
           + 0.093104 * t_ut1**2 - 6.2e-6 * t_ut1**3)
    return np.mod(np.deg2rad(sec / 240.0), 2.0 * np.pi)


#: Leap seconds: (first UTC day in force, TAI - UTC in s), IERS Bulletin C; none announced after 2017
#: (Bulletin C 72, July 2026 — checked when refreshing this table).
_LEAP_SECONDS = (
    ("1972-01-01", 10), ("1972-07-01", 11), ("1973-01-01", 12), ("1974-01-01", 13), ("1975-01-01", 14),
    ("1976-01-01", 15), ("1977-01-01", 16), ("1978-01-01", 17), ("1979-01-01", 18), ("1980-01-01", 19),
    ("1981-07-01", 20), ("1982-07-01", 21), ("1983-07-01", 22), ("1985-07-01", 23), ("1988-01-01", 24),
    ("1990-01-01", 25), ("1991-01-01", 26), ("1992-07-01", 27), ("1993-07-01", 28), ("1994-07-01", 29),
    ("1996-01-01", 30), ("1997-07-01", 31), ("1999-01-01", 32), ("2006-01-01", 33), ("2009-01-01", 34),
    ("2012-07-01", 35), ("2015-07-01", 36), ("2017-01-01", 37),
)
_LEAP_NS = np.array([np.datetime64(d, "ns").astype(np.int64) for d, _ in _LEAP_SECONDS])
_LEAP_S = np.array([s for _, s in _LEAP_SECONDS], dtype=float)
#: TT - TAI, s (exact by definition).
TT_MINUS_TAI_S = 32.184
#: J2000.0 (JD 2451545.0 TT) as a UTC epoch: 2000-01-01T12:00:00 TT = 11:58:55.816 UTC.
J2000_UTC = np.datetime64("2000-01-01T11:58:55.816", "ns")


def tt_minus_utc_s(epoch: np.datetime64) -> float:
    """TT - UTC at a UTC epoch, s (32.184 + TAI - UTC; before 1972 the 1972 value, 42.184 s)."""
    t = np.datetime64(epoch, "ns").astype(np.int64)
    k = int(np.searchsorted(_LEAP_NS, t, side="right")) - 1
    return TT_MINUS_TAI_S + float(_LEAP_S[max(k, 0)])


def j2000_tt_s(epoch: np.datetime64) -> float:
    """Seconds of TT from J2000.0 (JD 2451545.0 TT) to a UTC epoch (the time argument of the ephemerides).

    Leap seconds between J2000 and the epoch are counted (TT runs uniformly, UTC does not); the UTC span of
    a run is treated as uniform (no leap second is scheduled, see :data:`_LEAP_SECONDS`).
    """
    ep = np.datetime64(epoch, "ns")
    utc_span_s = float((ep - J2000_UTC) / np.timedelta64(1, "ns")) / 1e9
    return utc_span_s + tt_minus_utc_s(ep) - tt_minus_utc_s(J2000_UTC)
